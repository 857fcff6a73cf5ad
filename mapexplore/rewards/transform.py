"""The reward as a TorchRL transform: named, weighted terms composed as in thesis eq. 4.1."""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np
import torch
from tensordict import TensorDictBase
from torchrl.data import Composite, Unbounded
from torchrl.envs.transforms import Transform

from mapexplore.envs.arrays import as_tensor, batch_n
from mapexplore.envs.kernels import compose_reward
from mapexplore.rewards.terms import TERMS, RewardTerm

TERMS_KEY = "reward_terms"


def term_share(shares, name: str, terms) -> torch.Tensor:
    """Term ``name``'s column ``(..., 1)`` of a ``reward_terms`` tensor ``(..., K)`` whose
    columns are the terms ``terms`` (``Reward.terms``, or
    :func:`~mapexplore.envs.factory.reward_terms` of the env)."""
    j = list(terms).index(name)
    return shares[..., j : j + 1]


class Reward(Transform):
    """Write ``reward`` from named terms, and each term's paid share under ``reward_terms``:
    one float32 tensor ``(*b, K)``, a column per term in declaration order (read one with
    :func:`term_share`). One tensor rather than a tensordict of a key each: a nested
    tensordict costs TorchRL's bookkeeping tens of microseconds at every step.

    Terminal terms (map completed, crashed) follow thesis eq. 4.1 when ``exclusive``: a step
    that completes the map pays only that term, otherwise a crashed step pays only the crash
    penalty, and every other step pays the weighted sum of the dense terms. With
    ``exclusive=False`` every term is paid every step.

    Args:
        terms: ``{name: RewardTerm}`` (built by Hydra from ``conf/reward/*.yaml``); each pays
            ``term.weight`` times its value.
        exclusive: Piecewise composition as in the thesis.

    >>> from mapexplore.rewards import AreaGain, Crashed, MapCompleted
    >>> r = Reward({"map_completed": MapCompleted(), "crashed": Crashed(), "area": AreaGain()})
    >>> sorted(r.terms)
    ['area', 'crashed', 'map_completed']
    """

    def __init__(self, terms: Mapping[str, RewardTerm], exclusive: bool = True) -> None:
        super().__init__(in_keys=[], out_keys=["reward"])
        self.terms = {name: self._build(name, term) for name, term in dict(terms).items()}
        self.exclusive = bool(exclusive)
        self._list = list(self.terms.values())
        self._terminal = np.array([t.kind == "terminal" for t in self._list], dtype=bool)

    @staticmethod
    def _build(name: str, term: object) -> RewardTerm:
        """A term object as it is, or one built by key from its parameters."""
        if isinstance(term, RewardTerm):
            return term
        if isinstance(term, Mapping):
            if name not in TERMS:
                raise ValueError(
                    f"unknown reward term reward.terms.{name}; known terms: {', '.join(TERMS)} "
                    "(or give a _target_)"
                )
            params = dict(term)
            cls = TERMS[name]
            try:
                return cls(**params)
            except TypeError as exc:
                raise ValueError(f"reward.terms.{name}: {exc}") from exc
        raise ValueError(f"reward.terms.{name} is not a reward term (got {term!r})")

    def _n(self, td: TensorDictBase) -> int:
        return batch_n(td.batch_size)

    def start(self, idx: np.ndarray, tensordict_reset: TensorDictBase, n: int) -> None:
        """Start new episodes for robots ``idx`` in every term."""
        for term in self.terms.values():
            term.reset(idx, tensordict_reset, n)

    def zero_shares(self, b, device=None) -> torch.Tensor:
        """Every term's share at a reset: 0."""
        return torch.zeros((*b, len(self.terms)), device=device)

    def pay(self, prev, nxt, n: int) -> np.ndarray:
        """What a step pays: a float32 block ``(n, 1 + terms)``, the total then each term's
        share in declaration order. ``prev`` and ``nxt`` are the step's tensordicts or their
        :class:`~mapexplore.envs.arrays.StepArrays`."""
        terms = self._list
        values = np.empty((n, len(terms)))
        fired = np.zeros((n, len(terms)), dtype=bool)
        for j, term in enumerate(terms):
            values[:, j] = term.weight * term(prev, nxt, n)
            if self.exclusive and term.kind == "terminal":
                fired[:, j] = term.fired(nxt, n)
        block = np.empty((n, 1 + len(terms)), np.float32)
        compose_reward(values, fired, self._terminal, self.exclusive, block)
        return block

    def columns(self, block: np.ndarray, b, device=None) -> tuple[torch.Tensor, torch.Tensor]:
        """``reward`` ``(*b, 1)`` and ``reward_terms`` ``(*b, K)`` of a :meth:`pay` block,
        sharing the block's memory."""
        return as_tensor(block[:, :1], b, device), as_tensor(block[:, 1:], b, device)

    def _reset(
        self, tensordict: TensorDictBase, tensordict_reset: TensorDictBase
    ) -> TensorDictBase:
        n = self._n(tensordict_reset)
        idx = np.arange(n)
        if tensordict is not None and "_reset" in tensordict.keys():
            idx = np.nonzero(tensordict.get("_reset").reshape(n).cpu().numpy())[0]
        self.start(idx, tensordict_reset, n)
        b, dev = tensordict_reset.batch_size, tensordict_reset.device
        tensordict_reset.set(TERMS_KEY, self.zero_shares(b, dev))
        return tensordict_reset

    def _step(self, tensordict: TensorDictBase, next_tensordict: TensorDictBase) -> TensorDictBase:
        n = self._n(next_tensordict)
        block = self.pay(tensordict, next_tensordict, n)
        reward, shares = self.columns(block, next_tensordict.batch_size, next_tensordict.device)
        next_tensordict.set("reward", reward)
        next_tensordict.set(TERMS_KEY, shares)
        return next_tensordict

    def transform_reward_spec(self, reward_spec: Composite) -> Composite:
        return reward_spec

    def transform_observation_spec(self, observation_spec: Composite) -> Composite:
        b = observation_spec.shape
        observation_spec[TERMS_KEY] = Unbounded((*b, len(self.terms)), dtype=torch.float32)
        return observation_spec

    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        raise RuntimeError("Reward is stateful and only runs inside an environment")
