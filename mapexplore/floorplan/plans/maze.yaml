# Maze (thesis §4.6.1): about 22 m² of free space with few walls, and a narrow 2 x 2.5 m
# start room in the south-west corner whose only exit is a 0.6 m gap at its north-east.
name: maze
wall_thickness: 0.05
walls:
  # outer wall
  - [0.0, 0.0, 6.0, 0.0]
  - [6.0, 0.0, 6.0, 3.85]
  - [6.0, 3.85, 0.0, 3.85]
  - [0.0, 3.85, 0.0, 0.0]
  # start room: 2.0 x 2.5 m, exit between (2.0, 1.9) and (2.0, 2.5)
  - [2.0, 0.0, 2.0, 1.9]
  - [0.0, 2.5, 2.0, 2.5]
  # two partitions
  - [3.6, 3.85, 3.6, 1.5]
  - [4.6, 0.0, 4.6, 2.3]
starts:
  entrance: [1.0, 1.2, 0.0]
  north: [1.0, 3.2, 0.0]
  centre: [3.0, 1.2, 1.5708]
  east: [5.3, 3.0, -1.5708]
