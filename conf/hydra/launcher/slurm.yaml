# @package hydra.launcher
# SLURM through submitit (pip install -e ".[slurm]"):
#   python -m mapexplore +experiment=reward_comparison budget=thesis hydra/launcher=slurm \
#       hydra.launcher.partition=cpu -m
# One job per run; every field can be overridden on the command line.
defaults:
  - submitit_slurm
partition: null          # your cluster's partition (sinfo -s)
timeout_min: 240         # a thesis-budget DDPG run takes well under an hour on 4 cores
cpus_per_task: 4
mem_gb: 16
gpus_per_node: 0         # networks are small; set 1 (and device=cuda) to use a GPU
tasks_per_node: 1
nodes: 1
array_parallelism: 64    # jobs running at once
name: mapexplore
additional_parameters: {}
setup: []                # shell lines before the job, e.g. ["module load python/3.11"]
