# The simulated robot, its sensors and the floor plan (mapexplore/sim, mapexplore/sensors).
floorplan: maze        # built-in name (maze, apartment, apartment2) or a path (.yaml / .json)
start: first           # first (the plan's training start), a name, a list, all, uniform, random
num_envs: null         # null: one robot (batch_size []); N: a natively batched env
robot:
  radius: 0.105
  mass: 1.0
  max_linear: 0.22
  max_angular: 2.84
  max_linear_acc: 2.5
  max_angular_acc: 12.0
  allow_reverse: false
controller:
  kp: 12.0
  ki: 0.0
  kd: 0.0
  integral_limit: 0.2
world:
  control_period: 0.2
  physics_dt: 0.05
lidar:
  num_beams: 720
  min_range: 0.2
  max_range: 10.0
  noise_std: 0.0
odometry:
  rot_from_rot: 0.02
  rot_from_trans: 0.02
  trans_from_trans: 0.02
  trans_from_rot: 0.005
