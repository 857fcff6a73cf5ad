# Apartment2 (thesis §4.6.1): about 68.5 m², more open than Apartment and with fewer enclosed
# rooms: one bedroom, one bathroom, and an open living / kitchen space. Used for testing
# generalisation only.
name: apartment2
wall_thickness: 0.05
walls:
  # outer wall, 10.8 x 6.5 m
  - [0.0, 0.0, 10.8, 0.0]
  - [10.8, 0.0, 10.8, 6.5]
  - [10.8, 6.5, 0.0, 6.5]
  - [0.0, 6.5, 0.0, 0.0]
  # bedroom (north-west), door x 2.4..3.2
  - [0.0, 3.8, 2.4, 3.8]
  - [3.2, 3.8, 3.5, 3.8]
  - [3.5, 3.8, 3.5, 6.5]
  # bathroom (south-east), door y 1.5..2.3
  - [8.3, 0.0, 8.3, 1.5]
  - [8.3, 2.3, 8.3, 2.5]
  - [8.3, 2.5, 10.8, 2.5]
  # partial dividers of the open space
  - [5.5, 6.5, 5.5, 4.8]
  - [4.5, 0.0, 4.5, 1.8]
starts:
  entry: [1.0, 1.0, 0.0]
  bedroom: [1.5, 5.2, 0.0]
  kitchen: [7.5, 5.5, 3.1416]
  bathroom: [9.5, 1.2, 1.5708]
