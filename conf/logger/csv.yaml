# TorchRL's CSV logger: scalars under <run dir>/logs/.
_target_: torchrl.record.loggers.csv.CSVLogger
exp_name: logs
log_dir: null          # null: the run directory
