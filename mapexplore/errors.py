"""Every error a user can fix, in one place. The app prints its message as one line and
exits with status 2; anything else is a bug and keeps its traceback."""

from __future__ import annotations


class MapexploreError(Exception):
    """Base of the errors below: the message says what is wrong and what is allowed."""


class ConfigError(MapexploreError, ValueError):
    """A configuration value is unusable; the message names the key and what is allowed."""


class FloorPlanError(MapexploreError, ValueError):
    """A floor plan file cannot be used; the message names the file and the problem."""


class TrainingError(MapexploreError, RuntimeError):
    """Training cannot go on (for example a non-finite loss); the message says why."""


class CheckpointError(TrainingError):
    """A checkpoint is missing, damaged, or of another run; the message names the file."""


class RunDirError(MapexploreError):
    """A run directory holds another run, or cannot be written (a full disk)."""


class NoRunsError(MapexploreError, FileNotFoundError):
    """An analysis path holds no run (no ``episodes.csv`` anywhere below it)."""


class RepeatError(MapexploreError):
    """A recorded run that cannot be repeated and compared, or a job that failed before its
    episodes (``python -m mapexplore.repeat``)."""
