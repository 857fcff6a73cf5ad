# python -m mapexplore: the main job. mode=train (default) trains the agent of algo= (DDPG with
# the curiosity reward on maze) on the budget of budget= (short: 20k frames, a few minutes);
# mode=eval evaluates checkpoint= (or algo=frontier) on env.floorplan / eval.plans from
# eval.starts; mode=rollout drives a scripted wall-avoiding explorer through the plan and
# writes its map, trajectory and a GIF.
defaults:
  - env: default
  - slam: ground_truth
  - reward: curiosity
  - algo: ddpg
  - budget: short
  - logger: csv
  - _self_

mode: train                    # train | eval | rollout
study: null                    # set by conf/experiment/*: names the sweep directory
dry_run: false                 # run none: multirun lists the jobs (and writes sweep_index.csv), one run prints its config
threads: null                  # torch threads per job (null: all cores, shared among parallel jobs)
checkpoint: null               # eval: the latest.pt / best.pt to evaluate
resume: false                  # train: continue from <run dir>/latest.pt if it exists
reuse_training: null           # train: a runs/ tree; a finished run in it trained with this
                               # job's config (all but eval, study, logger, ...) is taken as
                               # this job's training, and only eval.plans are evaluated
seed: 0
device: auto                   # auto | cpu | cuda
train:
  num_envs: 4                  # robots per collector step
eval:
  starts: null                 # null: the run's env.start; all; a start name; a list; uniform; random
  repeats: null                # episodes per start (null: budget.eval_episodes from one start, else 1)
  gif: best                    # none | best | all (a GIF per episode)
  plans: []                    # mode=eval: the plans to evaluate on (default env.floorplan);
                               # mode=train: after the final evaluation, also on these (transfer)
episode:
  max_steps: ${budget.max_steps}  # T: truncation (thesis: 1000)
  completeness_threshold: 0.93 # C: success and termination
  l_min: 0.2                   # crash threshold on the nearest lidar range (m)
features:
  parts: [lidar, pose, prev_action, completeness_remaining, steps_remaining]  # eq. 4.10
  lidar_beams: 80
  local_map_size: 0            # > 0: also a local map crop (cells) around the pose, for CNNs
  local_map_stride: 2
rollout:
  steps: 300          # control steps (0.2 s each)
  gif: true           # write episode.gif
  frame_every: 2      # keep every k-th frame in the GIF
  scale: 40           # pixels per metre in images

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
