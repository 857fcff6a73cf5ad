"""The run core: what every job shares.

``identity`` (the keys that change training, hashed), ``state`` (``RunState``: everything a
killed run needs to go on), ``recorder`` (``RunDir``: the only writer of a run directory) and
``training`` (the phases of a training run: train → final test → transfer tests). The jobs in
``mapexplore.jobs`` are thin entry points over these; nothing here imports a job.
"""
