"""Episode rules and metrics as TorchRL transforms: when an episode succeeds or crashes
(:class:`MapCompletion`) and the running totals every results table is built from
(:class:`EpisodeMetrics`)."""

from __future__ import annotations

import numpy as np
import torch
from tensordict import TensorDictBase
from torchrl.data import Bounded, Composite, Unbounded
from torchrl.envs.transforms import Transform

from mapexplore.envs.arrays import StepArrays, as_tensor, batch_n
from mapexplore.envs.kernels import add_step, episode_row
from mapexplore.envs.transforms import COMPLETENESS, N_EFF, SLAM_POSE
from mapexplore.rewards.transform import TERMS_KEY


class MapCompletion(Transform):
    """Episode rule: terminate (success) when ``c_t >= C``; flag ``crash`` when a range is
    within ``l_min``. Crashes are counted, not terminal (thesis §4.2)."""

    def __init__(self, threshold: float = 0.93, l_min: float = 0.2) -> None:
        if not 0 < threshold <= 1:
            raise ValueError(f"episode.completeness_threshold must be in (0, 1], got {threshold}")
        super().__init__(in_keys=[], out_keys=["crash", "success"])
        self.threshold, self.l_min = threshold, l_min

    def flags(self, td: StepArrays) -> tuple[np.ndarray, np.ndarray]:
        """``success`` and ``crash`` of the state ``td``, bool ``(n, 1)``."""
        success = td.numpy(COMPLETENESS) >= np.float32(self.threshold)
        crash = td.scan_min()[:, None] <= np.float32(self.l_min + 1e-6)
        return success, crash

    def _flags(self, td: TensorDictBase) -> torch.Tensor:
        n = batch_n(td.batch_size)
        success, crash = (
            as_tensor(f, td.batch_size, td.device) for f in self.flags(StepArrays(td, n))
        )
        td.set("success", success)
        td.set("crash", crash)
        return success

    def _reset(self, tensordict, tensordict_reset):
        self._flags(tensordict_reset)
        return tensordict_reset

    def _step(self, tensordict, next_tensordict):
        success = self._flags(next_tensordict)
        term = next_tensordict.get("terminated") | success
        next_tensordict.set("terminated", term)
        done = next_tensordict.get("done") | term
        if "truncated" in next_tensordict.keys():
            done = done | next_tensordict.get("truncated")
        next_tensordict.set("done", done)
        return next_tensordict

    def transform_observation_spec(self, observation_spec: Composite) -> Composite:
        b = observation_spec.shape
        for key in ("crash", "success"):
            observation_spec[key] = Bounded(0, 1, (*b, 1), dtype=torch.bool)
        return observation_spec


#: The first columns of the ``episode`` tensor; one ``reward_<term>`` column per reward term
#: follows (:func:`episode_columns`).
EPISODE_FIELDS = (
    "map_completeness",
    "success",
    "reward",
    "crash_steps",
    "trajectory_length_m",
    "actions",
    "pose_error_m",
    "n_eff_min",
)


def episode_columns(terms=()) -> tuple[str, ...]:
    """The columns of the ``episode`` tensor of an env whose reward terms are ``terms``."""
    return (*EPISODE_FIELDS, *(f"reward_{t}" for t in terms))


def episode_field(episode: torch.Tensor, name: str, terms=()) -> torch.Tensor:
    """Column ``name`` of an ``episode`` tensor ``(..., K)``, as ``(..., 1)``."""
    j = episode_columns(terms).index(name)
    return episode[..., j : j + 1]


def episode_values(episode: torch.Tensor, terms=()) -> dict[str, float]:
    """One robot's ``episode`` tensor as ``{column: value}``; the ``reward_<term>`` columns
    only when ``terms`` has the width of the tensor (an env that pays other terms leaves
    them out)."""
    row = episode.reshape(-1).tolist()
    names = episode_columns(terms) if len(row) == len(EPISODE_FIELDS) + len(terms) else ()
    return dict(zip(names or EPISODE_FIELDS, row, strict=False))


class EpisodeMetrics(Transform):
    """Running episode totals, one float32 tensor ``episode`` ``(*b, K)`` whose columns are
    :func:`episode_columns` (one tensor rather than a key each: every key of a step costs
    TorchRL's bookkeeping at every step). Read them with :func:`episode_field` or
    :func:`episode_values`.

    Read them on the step where ``done`` is set: ``map_completeness`` (final), ``success``
    (0 or 1), ``reward`` and ``reward_<term>`` (sums of what each term paid),
    ``crash_steps``, ``trajectory_length_m`` (true pose), ``actions`` and ``pose_error_m``
    (mean distance between the SLAM pose estimate and the true pose over the episode's
    steps; 0 with the ground-truth mapper) and ``n_eff_min`` (the smallest effective sample
    size of a particle filter over the episode; 1 for the single-hypothesis mappers). They
    restart at every reset.

    Args:
        term_names: Names of the reward terms (``Reward.terms``).
    """

    def __init__(self, term_names: list[str]) -> None:
        super().__init__(in_keys=[], out_keys=["episode"])
        self.term_names = list(term_names)
        self.columns = episode_columns(self.term_names)
        # (n, 5 + terms): reward, crash steps, length, actions, pose error sum, term shares
        self._totals: np.ndarray | None = None
        self._n_eff: np.ndarray | None = None  # (n,) running minimum

    def totals(self, b, completeness: np.ndarray, success: np.ndarray, device=None):
        """The ``episode`` tensor ``(*b, K)`` of the running totals, the step's completeness
        and success (``(n, 1)`` arrays)."""
        out = np.empty((len(self._totals), len(self.columns)), np.float32)
        episode_row(out, completeness, success, self._totals, self._n_eff)
        return as_tensor(out, b, device)

    def _write(self, td: TensorDictBase) -> TensorDictBase:
        n = batch_n(td.batch_size)
        state = StepArrays(td, n)
        totals = self.totals(
            td.batch_size, state.numpy(COMPLETENESS), state.numpy("success"), td.device
        )
        td.set("episode", totals)
        return td

    def restart(self, tensordict: TensorDictBase | None, tensordict_reset: TensorDictBase) -> None:
        """Zero the totals of the robots being reset (all of them without ``_reset``)."""
        n = batch_n(tensordict_reset.batch_size)
        if self._totals is None or len(self._totals) != n:
            self._totals = np.zeros((n, 5 + len(self.term_names)))
        idx = np.arange(n)
        if tensordict is not None and "_reset" in tensordict.keys():
            idx = np.nonzero(tensordict.get("_reset").reshape(n).cpu().numpy())[0]
        self._totals[idx] = 0.0
        if self._n_eff is None or len(self._n_eff) != n:
            self._n_eff = np.ones(n)
        self._n_eff[idx] = tensordict_reset.get(N_EFF).cpu().numpy().reshape(n)[idx]

    def add(self, prev: StepArrays, nxt: StepArrays, paid: np.ndarray | None = None) -> None:
        """Add one step (its ``reward``, ``crash``, motion, pose error and term shares);
        ``paid`` is the reward's :meth:`~mapexplore.rewards.Reward.pay` block, when the caller
        has it (otherwise ``reward`` and ``reward_terms`` are read from ``nxt``)."""
        if paid is None:
            paid = np.concatenate([nxt.numpy("reward"), nxt.numpy(TERMS_KEY)], axis=1)
            paid = paid.astype(np.float32)
        add_step(
            self._totals,
            self._n_eff,
            paid,
            nxt.numpy("crash"),
            prev.numpy("true_pose"),
            nxt.numpy("true_pose"),
            nxt.numpy(SLAM_POSE),
            nxt.numpy(N_EFF),
        )

    def _reset(self, tensordict, tensordict_reset):
        self.restart(tensordict, tensordict_reset)
        return self._write(tensordict_reset)

    def _step(self, tensordict, next_tensordict):
        n = batch_n(next_tensordict.batch_size)
        self.add(StepArrays(tensordict, n), StepArrays(next_tensordict, n))
        return self._write(next_tensordict)

    def transform_observation_spec(self, observation_spec: Composite) -> Composite:
        b = observation_spec.shape
        observation_spec["episode"] = Unbounded((*b, len(self.columns)), dtype=torch.float32)
        return observation_spec
