"""One side of an env step (the previous or the next tensordict) read once.

The per-step transforms read the same few keys many times (the scan for the crash flag, the
crash penalty and curiosity's wall margin; the SLAM pose for the features, curiosity, the idle
term and the pose error). :class:`StepArrays` reads each key from the tensordict once and
converts it to numpy once; a reward term takes either it or the tensordict.
"""

from __future__ import annotations

import numpy as np
import torch
from tensordict import TensorDictBase


class StepArrays:
    """Numpy views ``(n, -1)`` of the keys of ``td``, a batch of ``n`` robots, each read and
    converted once.

    Args:
        td: The tensordict (a step's previous or next one, or a reset's).
        n: Robots in the batch (``prod(td.batch_size)``, at least 1).
    """

    __slots__ = ("_f64", "_np", "batch_size", "device", "n", "td")

    def __init__(self, td: TensorDictBase, n: int) -> None:
        self.td, self.n = td, n
        self.batch_size, self.device = td.batch_size, td.device
        self._np: dict = {}
        self._f64: dict = {}

    def get(self, key, default=None):
        """The tensor at ``key`` in the tensordict (what a tensordict's ``get`` gives)."""
        return self.td.get(key, default)

    def numpy(self, key) -> np.ndarray:
        """``key`` in its own dtype, shape ``(n, -1)``; a view of the tensor on the CPU."""
        value = self._np.get(key)
        if value is None:
            t = self.td.get(key)
            if t.requires_grad or t.device.type != "cpu":
                t = t.detach().cpu()
            value = self._np[key] = t.numpy().reshape(self.n, -1)
        return value

    def put(self, key, value: np.ndarray) -> None:
        """Make ``value`` ``(n, k)`` what ``key`` reads: a value of this step not yet written
        to the tensordict."""
        self._np[key] = value
        self._f64.pop(key, None)

    def f64(self, key) -> np.ndarray:
        """``key`` as float64 ``(n, -1)``, converted once."""
        value = self._f64.get(key)
        if value is None:
            value = self._f64[key] = self.numpy(key).astype(np.float64)
        return value


def as_tensor(value: np.ndarray, b, device=None) -> torch.Tensor:
    """``value`` ``(n, k)`` as a ``(*b, k)`` tensor sharing its memory (on ``device`` if it is
    not the CPU): shaped in numpy, so that the step pays one conversion."""
    t = torch.from_numpy(value.reshape(*b, value.shape[-1]))
    return t if device is None or getattr(device, "type", device) == "cpu" else t.to(device)
