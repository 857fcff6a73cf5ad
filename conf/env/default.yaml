# The simulated robot, its sensors and the floor plan. Every key and its default:
# mapexplore/config/schema.py (EnvConfig) and the parameter dataclasses it names
# (RobotParams, ControllerParams, WorldParams, LidarParams, OdometryParams).
# floorplan: a built-in name (maze, apartment, apartment2) or a path (.yaml / .json / ROS .yaml)
# start: first (the plan's training start), a name, a list, all, uniform, random
floorplan: maze
start: first
