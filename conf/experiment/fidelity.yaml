# @package _global_
# Fidelity runs: the headline comparison (curiosity against the oracle on maze at the thesis's
# budget, stopped at convergence) with the thesis's SLAM and sensor noise in the loop: the
# particle filter (slam=rbpf, gmapping's parameters), odometry noise (env.odometry's
# defaults) and lidar range noise σ = 0.01 m (the TurtleBot3 Gazebo model's lidar).
#   python -m mapexplore +experiment=fidelity -m
# The thesis's DDPG without this project's two additions, on the studies' ground-truth map:
#   python -m mapexplore +experiment=fidelity slam=ground_truth env.lidar.noise_std=0 \
#     algo=ddpg_thesis hydra.sweeper.params.method=ddpg_curiosity -m
defaults:
  - /method: ddpg_curiosity
  - override /slam: rbpf
  - override /budget: thesis
study: fidelity
mode: train
resume: true
env:
  floorplan: maze
  lidar:
    noise_std: 0.01
budget:
  stop_after_successes: 10
hydra:
  sweeper:
    params:
      method: ddpg_curiosity,ddpg_oracle
      seed: 0,1,2
