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


@numba.njit(cache=True, nogil=True)
def episode_row(
    out: np.ndarray,
    completeness: np.ndarray,
    success: np.ndarray,
    totals: np.ndarray,
    n_eff_min: np.ndarray,
) -> None:
    """The ``episode`` tensor's rows ``(n, 8 + terms)`` float32 from the totals
    (:func:`add_step`'s layout): the step's completeness and success, the reward, crash
    steps, length and actions, the mean pose error (the float32 sum over the float32 action
    count, at least 1), the smallest effective sample size and each term's share."""
    for i in range(out.shape[0]):
        out[i, 0] = completeness[i, 0]
        out[i, 1] = success[i, 0]
        for j in range(4):
            out[i, 2 + j] = totals[i, j]
        actions = out[i, 5]
        out[i, 6] = np.float32(totals[i, 4]) / max(actions, np.float32(1.0))
        out[i, 7] = n_eff_min[i]
        for j in range(5, totals.shape[1]):
            out[i, 3 + j] = totals[i, j]


@numba.njit(cache=True, nogil=True)
def observe(
    obs: np.ndarray,
    scan: np.ndarray,
    beams: np.ndarray,
    max_range: np.float32,
    lidar_at: int,
    pose: np.ndarray,
    centre: np.ndarray,
    half: np.ndarray,
    pose_at: int,
    action: np.ndarray,
    low: np.ndarray,
    high: np.ndarray,
    action_at: int,
    completeness: np.ndarray,
    threshold: np.float32,
    left_at: int,
    count: np.ndarray,
    max_steps: np.float32,
    steps_at: int,
) -> None:
    """The thesis's state (eq. 4.10) into ``obs`` ``(n, size)`` float32: each part at its
    column (``*_at``; -1 leaves it out), with the arithmetic of its class in
    :mod:`mapexplore.envs.features` in float32: the kept beams over the range, the pose
    about the plan's centre over its half extent, the previous action scaled to [-1, 1] by
    its bounds, ``C - c_t`` and ``(T - t) / T``."""
    two, one = np.float32(2.0), np.float32(1.0)
    for i in range(obs.shape[0]):
        if lidar_at >= 0:
            for j in range(beams.shape[0]):
                obs[i, lidar_at + j] = scan[i, beams[j]] / max_range
        if pose_at >= 0:
            for j in range(3):
                obs[i, pose_at + j] = (pose[i, j] - centre[j]) / half[j]
        if action_at >= 0:
            for j in range(2):
                obs[i, action_at + j] = two * (action[i, j] - low[j]) / (high[j] - low[j]) - one
        if left_at >= 0:
            obs[i, left_at] = threshold - completeness[i, 0]
        if steps_at >= 0:
            obs[i, steps_at] = (max_steps - np.float32(count[i, 0])) / max_steps


@numba.njit(cache=True, nogil=True)
def episode_rules(
    count_before: np.ndarray,
    max_steps: int,
    completeness: np.ndarray,
    threshold: np.float32,
    scan: np.ndarray,
    l_min: np.float32,
    env_terminated: np.ndarray,
    env_done: np.ndarray,
    env_truncated: np.ndarray,
    count: np.ndarray,
    truncated: np.ndarray,
    terminated: np.ndarray,
    done: np.ndarray,
    success: np.ndarray,
    crash: np.ndarray,
    scan_min: np.ndarray,
) -> None:
    """One step's count and flags, ``(n, 1)`` each: the step count, ``truncated`` at
    ``max_steps`` (or where the env truncated: ``env_truncated`` ``(n, 1)``, or ``(0, 1)``
    when it does not), ``success`` at ``c_t >= C``, ``crash`` when the nearest range
    (``scan_min`` ``(n,)``, written too) is within ``l_min``, ``terminated`` (the env's or
    success) and ``done``; as :class:`~mapexplore.envs.episode.MapCompletion` and
    :class:`~mapexplore.envs.step.EpisodeStep` compute them in numpy."""
    own = env_truncated.shape[0] > 0
    for i in range(count.shape[0]):
        c = count_before[i, 0] + 1
        count[i, 0] = c
        cut = c >= max_steps
        if own:
            cut = cut or env_truncated[i, 0]
        truncated[i, 0] = cut
        m = scan[i, 0]
        for j in range(1, scan.shape[1]):
            if scan[i, j] < m:
                m = scan[i, j]
        scan_min[i] = m
        crash[i, 0] = m <= l_min
        won = completeness[i, 0] >= threshold
        success[i, 0] = won
        ended = env_terminated[i, 0] or won
        terminated[i, 0] = ended
        done[i, 0] = env_done[i, 0] or cut or ended


@numba.njit(cache=True, nogil=True)
def novelty_candidates(
    pose: np.ndarray,
    last: np.ndarray,
    ks: np.ndarray,
    scan_min: np.ndarray,
    wall_margin: float,
    idx: np.ndarray,
) -> int:
    """Curiosity's robots that may be novel this step, into ``idx``; returns how many.

    A robot whose nearest range is below ``wall_margin`` is never novel, and one within
    ``k`` of the position it last added (``last``) is not (the nearest position in its
    memory is no farther). The distance is libm's hypot; the ``1e-9`` margin leaves to the
    exact search every robot whose distance is within rounding of ``k``."""
    m = 0
    for i in range(pose.shape[0]):
        if scan_min[i] < wall_margin:
            continue
        if np.hypot(pose[i, 0] - last[i, 0], pose[i, 1] - last[i, 1]) > ks[i] - 1e-9:
            idx[m] = i
            m += 1
    return m
