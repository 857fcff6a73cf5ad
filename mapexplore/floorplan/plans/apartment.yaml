# Apartment (thesis §4.6.1): about 65 m², after a real single-floor apartment. A hallway
# (west, 6 x 1.2 m) gives onto two bedrooms, a bathroom and an L-shaped living room (east).
name: apartment
wall_thickness: 0.05
walls:
  # outer wall, 10 x 6.75 m
  - [0.0, 0.0, 10.0, 0.0]
  - [10.0, 0.0, 10.0, 6.75]
  - [10.0, 6.75, 0.0, 6.75]
  - [0.0, 6.75, 0.0, 0.0]
  # hallway south side, doors to bedroom 1 (x 1.8..2.6) and the bathroom (x 4.2..5.0)
  - [0.0, 2.9, 1.8, 2.9]
  - [2.6, 2.9, 4.2, 2.9]
  - [5.0, 2.9, 6.0, 2.9]
  # bedroom 1 | bathroom, bathroom | living room
  - [3.2, 0.0, 3.2, 2.9]
  - [6.0, 0.0, 6.0, 2.9]
  # hallway north side, door to bedroom 2 (x 1.2..2.0)
  - [0.0, 4.1, 1.2, 4.1]
  - [2.0, 4.1, 4.8, 4.1]
  # bedroom 2 | living room
  - [4.0, 4.1, 4.0, 6.75]
  # kitchen nook in the living room
  - [8.0, 6.75, 8.0, 5.2]
  - [6.0, 2.9, 6.0, 3.2]
starts:
  hallway: [0.8, 3.5, 0.0]
  bedroom1: [1.5, 1.4, 1.5708]
  bedroom2: [2.0, 5.5, -1.5708]
  living: [8.0, 2.0, 3.1416]
