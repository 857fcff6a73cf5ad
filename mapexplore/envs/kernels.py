"""Compiled loops of the training env's step: the reward's composition and the episode totals.

Each does in one call over the batch what a dozen numpy operations did, with the same
arithmetic in the same order and the same dtypes, so the values are the numpy path's bit for
bit (tested against it). A numpy operation on a batch of 1 to 64 robots costs a microsecond
or two whatever its size; one call here costs about as much as one of them.
"""

from __future__ import annotations

import numba
import numpy as np


@numba.njit(cache=True, nogil=True)
def compose_reward(
    values: np.ndarray, fired: np.ndarray, terminal: np.ndarray, exclusive: bool, block: np.ndarray
) -> None:
    """Thesis eq. 4.1 over the terms' weighted values ``(n, k)`` float64.

    With ``exclusive``, the first terminal term (in declaration order) whose ``fired`` is set
    is the only one paid, a dense term is paid only on a step no terminal term took, and a
    terminal term pays only when it fired. Writes ``block`` ``(n, 1 + k)`` float32: the total
    (the sum of the paid shares in declaration order) then each term's share.
    """
    n, k = values.shape
    for i in range(n):
        taken = False
        if exclusive:
            for j in range(k):
                if terminal[j]:
                    take = fired[i, j] and not taken
                    if not take:
                        values[i, j] = 0.0
                    taken = taken or take
        total = 0.0
        for j in range(k):
            v = values[i, j]
            if exclusive and taken and not terminal[j]:
                v = 0.0
            total += v
            block[i, 1 + j] = v
        block[i, 0] = total


@numba.njit(cache=True, nogil=True)
def add_step(
    totals: np.ndarray,
    n_eff_min: np.ndarray,
    paid: np.ndarray,
    crash: np.ndarray,
    true_prev: np.ndarray,
    true_now: np.ndarray,
    slam_now: np.ndarray,
    n_eff: np.ndarray,
) -> None:
    """Add one step to the episode totals ``(n, 5 + terms)`` float64: the reward (``paid``'s
    first column, float32), the crash flag, the distance driven and the pose error (float32,
    as the poses are), one action and each term's share; and lower ``n_eff_min`` to the
    step's effective sample size."""
    n = totals.shape[0]
    k = paid.shape[1] - 1
    for i in range(n):
        totals[i, 0] += paid[i, 0]
        totals[i, 1] += crash[i, 0]
        x, y = true_now[i, 0], true_now[i, 1]
        totals[i, 2] += np.hypot(x - true_prev[i, 0], y - true_prev[i, 1])
        totals[i, 3] += 1.0
        totals[i, 4] += np.hypot(slam_now[i, 0] - x, slam_now[i, 1] - y)
        for j in range(k):
            totals[i, 5 + j] += paid[i, 1 + j]
        if n_eff[i, 0] < n_eff_min[i]:
            n_eff_min[i] = n_eff[i, 0]
