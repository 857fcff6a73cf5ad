"""``RunState``: everything about a training run's progress that a resume needs."""

from __future__ import annotations

from dataclasses import asdict, dataclass, field
from typing import Any

#: The phases of a training run, in order; a resumed run goes on from the one it was in.
PHASES = ("train", "test", "done")


@dataclass
class RunState:
    """Progress of a training run, saved in every full checkpoint.

    Args:
        phase: ``train`` (collecting and updating), ``test`` (training has ended: the final
            and transfer tests run) or ``done``.
        frames: Training frames collected so far.
        episodes: Rows of ``episodes.csv`` per phase (``train``, ``eval``) so far.
        best: Best test score so far (``best.pt``, ``train.best_by``); -1 before the first.
        next_eval: Frame count at which the next periodic test runs.
        recent: The last training episodes' rows (convergence check, progress bar).
        converged: The last ``budget.stop_after_successes`` training episodes all reached C.
        train_time_s: Seconds spent training, over every process that worked on this run.
        losses: The last update's losses.
        torch_rng: ``torch.get_rng_state()`` at the checkpoint.
    """

    phase: str = "train"
    frames: int = 0
    episodes: dict[str, int] = field(default_factory=lambda: {"train": 0, "eval": 0})
    best: float = -1.0
    next_eval: int = 0
    recent: list[dict] = field(default_factory=list)
    converged: bool = False
    train_time_s: float = 0.0
    losses: dict[str, float] = field(default_factory=dict)
    torch_rng: Any = None

    def state_dict(self) -> dict:
        return asdict(self)

    def load_state_dict(self, state: dict) -> None:
        for key, value in state.items():
            if key in self.__dataclass_fields__:
                setattr(self, key, value)
