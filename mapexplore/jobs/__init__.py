"""The jobs ``python -m mapexplore mode=...`` runs: thin entry points over :mod:`mapexplore.run`.

``train`` (and the frontier and ``reuse_training`` variants of a training job), ``evaluate``
and ``rollout``; each takes the composed config and its run directory and returns the
summary it wrote.
"""
