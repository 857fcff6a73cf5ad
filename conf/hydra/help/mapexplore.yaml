# python -m mapexplore --help
app_name: mapexplore
header: |
  mapexplore: a lidar robot learns, by reinforcement learning, to explore and map indoor
  floor plans (pymunk physics, TorchRL, Hydra).

  python -m mapexplore [KEY=VALUE ...] [+experiment=STUDY -m]
footer: |
  Examples:
    python -m mapexplore budget=smoke                         # a training pipeline check, seconds
    python -m mapexplore reward=oracle env.floorplan=apartment
    python -m mapexplore mode=eval checkpoint=runs/DATE/TIME/best.pt eval.starts=all
    python -m mapexplore +experiment=reward_comparison -m     # a whole study as a sweep

  env.floorplan= a built-in (maze, apartment, apartment2), a plan file, gen:FAMILY/SPLIT/INDEX,
  or many plans, each robot drawing its own at each reset: [maze,apartment], a directory,
  a glob, gen:rooms/train (a fresh generated plan every episode).
  A killed run goes on with resume=true and the same hydra.run.dir=DIR.
  Every key, its type, default and range: mapexplore/config/schema.py.
  Show the composed config of a command with dry_run=true; Hydra's own help: --hydra-help.
template: |
  ${hydra.help.header}
  Modes (mode=):
    train    train algo= on env.floorplan for budget=, then test it (default)
    eval     test checkpoint=PATH, or algo=frontier, on env.floorplan / eval.plans
    rollout  drive a scripted wall-avoider through the plan: map, trajectory, GIF

  Main groups (GROUP=OPTION; conf/GROUP/*.yaml):
    algo     ddpg (default), ddpg_thesis, dqn, drqn, goal_dqn (chooses frontier goals);
             not trained: frontier, nearest_frontier, wall_follower,
             completion_tour (tours over a fitted map completion)
    reward   curiosity (default), oracle, infogain, baseline
    budget   short (default), smoke, thesis, thesis_176k; explorer_smoke, explorer_short,
             explorer_full (goal_dqn); reactive_short
    slam     ground_truth (default), odometry, rbpf
    logger   csv (default), wandb (offline), none
    +experiment=  reward_comparison, generalization, random_start, ddpg_vs_drqn, k_tuning, smoke,
                  unseen_plans, unseen_plans_smoke, fidelity (the maze comparison with the RBPF and noise),
                  builtin_plans (the built-in plans from all starts, the benchmark's protocol),
                  explorer (goal_dqn on generated plans), reactive (DDPG with a map crop, same plans)
  ${hydra.help.footer}
