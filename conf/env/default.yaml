# The simulated robot, its sensors and the floor plan. Every key, its type and default lives in
# mapexplore/config/schema.py (EnvConfig) and the parameter dataclasses it names
# (RobotParams, ControllerParams, WorldParams, LidarParams, OdometryParams); override any of
# them here or on the command line:
#   env.floorplan: a built-in name (maze, apartment, apartment2) or a path (.yaml / .json /
#                  a ROS map_server .yaml); default maze
#   env.start: first (the plan's training start), a name, a list, all, uniform, random
