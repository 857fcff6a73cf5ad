"""One side of an env step (the previous or the next tensordict) read once.

The per-step transforms read the same few keys many times (the scan for the crash flag, the
crash penalty and curiosity's wall margin; the SLAM pose for the features, curiosity, the idle
term and the pose error). :class:`StepArrays` reads each key from the tensordict once and
converts it to numpy once; a reward term takes either it or the tensordict.
"""

from __future__ import annotations

import math

import numpy as np
import torch
from tensordict import TensorDict, TensorDictBase


def batch_n(batch_size) -> int:
    """Robots in a batch of shape ``batch_size``: its product, at least 1 (``math.prod``,
    since ``np.prod`` of a ``torch.Size`` costs microseconds at every step)."""
    return max(math.prod(batch_size), 1)


class StepArrays:
    """Numpy views ``(n, -1)`` of the keys of ``td``, a batch of ``n`` robots, each read and
    converted once.

    Args:
        td: The tensordict (a step's previous or next one, or a reset's).
        n: Robots in the batch (``prod(td.batch_size)``, at least 1).
    """

    __slots__ = (
        "_f64", "_leaves", "_memo", "_np", "_scan_min", "batch_size", "device", "n", "td"
    )  # fmt: skip

    def __init__(self, td: TensorDictBase, n: int) -> None:
        self.td, self.n = td, n
        self.batch_size, self.device = td.batch_size, td.device
        self._np: dict = {}
        self._f64: dict = {}
        self._scan_min: np.ndarray | None = None
        self._memo: dict = {}
        # A plain TensorDict's own entries, read without ``get``'s generality (a step reads
        # a dozen keys; ``get`` costs about a microsecond each).
        self._leaves = td._tensordict if type(td) is TensorDict else None

    def get(self, key, default=None):
        """The tensor at ``key`` in the tensordict (what a tensordict's ``get`` gives)."""
        return self.td.get(key, default)

    def has(self, key: str) -> bool:
        """Whether the tensordict holds ``key`` (a string key)."""
        if self._leaves is not None:
            return key in self._leaves
        return key in self.td.keys()

    def numpy(self, key) -> np.ndarray:
        """``key`` in its own dtype, shape ``(n, -1)``; a view of the tensor on the CPU."""
        value = self._np.get(key)
        if value is None:
            t = self._leaves.get(key) if self._leaves is not None else None
            if t is None or not isinstance(t, torch.Tensor):
                t = self.td.get(key)
            if t.requires_grad or not t.is_cpu:  # is_cpu: no torch.device built (~0.7 µs)
                t = t.detach().cpu()
            value = self._np[key] = t.numpy().reshape(self.n, -1)
        return value

    def scan_min(self) -> np.ndarray:
        """The nearest range of each robot's ``scan``, float32 ``(n,)``, taken once (the crash
        flag, the crash penalty and curiosity's wall margin all read it)."""
        if self._scan_min is None:
            self._scan_min = self.numpy("scan").min(axis=1)
        return self._scan_min

    def put_scan_min(self, value: np.ndarray) -> None:
        """Make ``value`` ``(n,)`` what :meth:`scan_min` gives (worked out with the flags)."""
        self._scan_min = value

    def once(self, owner, compute):
        """``compute()``, worked out once for this side of the step per ``owner`` (a reward
        term's ``fired``, asked by the term and again by the composition)."""
        value = self._memo.get(owner)
        if value is None:
            value = self._memo[owner] = compute()
        return value

    def put(self, key, value: np.ndarray) -> None:
        """Make ``value`` ``(n, k)`` what ``key`` reads: a value of this step not yet written
        to the tensordict."""
        self._np[key] = value
        self._f64.pop(key, None)
        if key == "scan":
            self._scan_min = None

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


def write(td: TensorDictBase, values: dict) -> TensorDictBase:
    """Set ``values`` (``{str key: tensor of td's batch shape}``) in ``td``, as ``update``
    does. A plain TensorDict takes them without ``update``'s per-key checks of shape and
    device (the step's own values, shaped by :func:`as_tensor`); others take ``update``."""
    if type(td) is not TensorDict or td.is_locked:
        return td.update(values)
    for key, value in values.items():
        td._set_str(
            key, value, inplace=False, validated=True, ignore_lock=False, non_blocking=False
        )
    return td
