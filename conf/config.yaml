# python -m mapexplore: the main job. Every key, its type, default and range is declared in
# mapexplore/config/schema.py (config_schema); this file only chooses the groups.
# mode=train (default) trains the agent of algo= (DDPG with the curiosity reward on maze) on
# the budget of budget= (short: 20k frames, a few minutes); mode=eval tests checkpoint= (or
# algo=frontier) on env.floorplan / eval.plans from eval.starts; mode=rollout drives a
# scripted wall-avoiding explorer through the plan and writes its map, trajectory and a GIF.
defaults:
  - config_schema
  - env: default
  - slam: ground_truth
  - reward: curiosity
  - algo: ddpg
  - budget: short
  - logger: csv
  - override hydra/help: mapexplore
  - _self_

hydra:
  run:
    dir: runs/${now:%Y-%m-%d}/${now:%H-%M-%S}
  sweep:
    dir: ${sweep_dir:${study},${budget.name}}
    subdir: ${sweep_subdir:${study},${hydra.job.num},${hydra.job.override_dirname}}
  job:
    chdir: false
    config:
      override_dirname:
        exclude_keys: [experiment, budget, dry_run, threads, resume, reuse_training]
  callbacks:
    sweep_index:
      _target_: mapexplore.sweeps.SweepIndex
