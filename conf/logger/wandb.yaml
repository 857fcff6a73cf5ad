# TorchRL's Weights & Biases logger, offline by default: it never needs a network or a key
# (sync later with `wandb sync <run dir>/wandb/...`).
_target_: torchrl.record.loggers.wandb.WandbLogger
exp_name: mapexplore
project: mapexplore
offline: true
save_dir: null         # null: the run directory
log_env_packages: false
