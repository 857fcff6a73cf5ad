"""Everything between the mapped step and the agent, in one transform.

:class:`EpisodeStep` does in one pass over the batch what TorchRL's ``StepCounter`` and this
project's :class:`~mapexplore.envs.episode.MapCompletion`,
:class:`~mapexplore.envs.features.Features`, :class:`~mapexplore.rewards.Reward` and
:class:`~mapexplore.envs.episode.EpisodeMetrics` do one after the other: count steps and
truncate, end an episode at ``C``, build the observation, pay the reward, keep the episode
totals. Each key is read from the tensordict once (:class:`~mapexplore.envs.arrays.StepArrays`)
and the step's keys are written in one update. The composition stays in those classes (the
feature parts of ``features.parts``, the terms of ``reward.terms``), and their values are the
same as the transforms' one after the other (tested).
"""

from __future__ import annotations

import time

import numpy as np
import torch
from tensordict import TensorDictBase
from torchrl.data import Bounded, Categorical, Composite
from torchrl.envs.transforms import Compose, Transform

from mapexplore.envs.arrays import StepArrays, as_tensor, batch_n, write
from mapexplore.envs.episode import EpisodeMetrics, MapCompletion
from mapexplore.envs.features import Features
from mapexplore.envs.kernels import episode_rules
from mapexplore.envs.transforms import COMPLETENESS
from mapexplore.rewards.transform import TERMS_KEY, Reward

STEP_COUNT = "step_count"
_NO_FLAGS = np.zeros((0, 1), bool)

#: The stages :attr:`EpisodeStep.profile` times, in the order they run.
#: ``write`` is the episode totals and every tensor and tensordict the step writes.
STAGES = ("episode_rules", "features", "reward", "metrics", "write")


class Chain(Compose):
    """TorchRL's ``Compose``, stepped without ``nn.ModuleList``'s indexing.

    ``Compose`` reaches its transforms through an ``nn.ModuleList``: an attribute lookup
    and, in the inverse pass, an indexing per transform, each a few microseconds at every
    step. ``Chain`` reads the list's entries once per call and runs them in the same order,
    so it is ``Compose`` in every other respect (appending, inserting, popping, specs).
    """

    def _parts(self) -> tuple[Transform, ...]:
        return tuple(self._modules["transforms"]._modules.values())

    def _step(self, tensordict, next_tensordict):
        for t in self._parts():
            next_tensordict = t._step(tensordict, next_tensordict)
        return next_tensordict

    def _call(self, next_tensordict):
        for t in self._parts():
            next_tensordict = t._call(next_tensordict)
        return next_tensordict

    def _inv_call(self, tensordict):
        for t in reversed(self._parts()):
            tensordict = t._inv_call(tensordict)
        return tensordict

    def _post_step_mdp_hooks(self, tensordict, tensordict_):
        for t in self._parts():
            tensordict, tensordict_ = t._post_step_mdp_hooks(tensordict, tensordict_)
        return tensordict, tensordict_

    def transform_env_device(self, device):
        for t in self._parts():
            device = t.transform_env_device(device)
        return device

    def transform_env_batch_size(self, batch_size):
        for t in self._parts():
            batch_size = t.transform_env_batch_size(batch_size)
        return batch_size


class EpisodeStep(Transform):
    """Step count and truncation, episode rules, features, reward and episode totals.

    Writes what the five transforms it replaces write: ``step_count`` and ``truncated``
    (truncated at ``max_steps``), ``success`` and ``crash``, ``done`` and ``terminated``,
    ``observation``, ``reward`` and ``reward_terms``, and ``episode``.

    Args:
        max_steps: The episode's step limit ``T``.
        rules: Success at ``C`` and the crash flag.
        features: The observation's parts.
        reward: The reward's terms.
        metrics: The episode totals (built with the reward's term names).

    Set :attr:`profile` to a dict to have the seconds spent in each of :data:`STAGES`
    added to it at every step (the benchmark's per-stage figures).
    """

    def __init__(
        self,
        max_steps: int,
        rules: MapCompletion,
        features: Features,
        reward: Reward,
        metrics: EpisodeMetrics,
    ) -> None:
        if max_steps < 1:
            raise ValueError(f"episode.max_steps must be >= 1, got {max_steps}")
        out_keys = [STEP_COUNT, "truncated", "crash", "success", *features.out_keys, "reward"]
        super().__init__(in_keys=[], out_keys=[*out_keys, TERMS_KEY, "episode"])
        self.max_steps = int(max_steps)
        self.rules, self.features, self.reward, self.metrics = rules, features, reward, metrics
        self.profile: dict[str, float] | None = None

    @property
    def components(self) -> tuple[Transform, ...]:
        """The transforms whose work this one does (found by ``find_transform``)."""
        return (self.rules, self.features, self.reward, self.metrics)

    # ------------------------------------------------------------------ reset and step
    def _reset(self, tensordict, tensordict_reset):
        b, dev = tensordict_reset.batch_size, tensordict_reset.device
        n = batch_n(b)
        state = StepArrays(tensordict_reset, n)
        reset = None if tensordict is None else tensordict.get("_reset", None)
        count = None if tensordict is None else tensordict.get(STEP_COUNT, None)
        reset = np.ones((n, 1), bool) if reset is None else reset.cpu().numpy().reshape(n, 1)
        if count is None:
            count = np.zeros((n, 1), np.int64)
        else:
            count = np.where(reset, 0, count.cpu().numpy().reshape(n, 1))
        state.put(STEP_COUNT, count)
        truncated = count >= self.max_steps
        if state.has("truncated"):
            truncated = truncated | state.numpy("truncated")
        success, crash = self.rules.flags(state)
        out = {STEP_COUNT: count, "truncated": truncated, "done": truncated}
        out["success"], out["crash"] = success, crash
        out.update(self.features.values(state, None))
        self.reward.start(np.nonzero(reset[:, 0])[0], tensordict_reset, n)
        self.metrics.restart(tensordict, tensordict_reset)
        values = {k: as_tensor(v, b, dev) for k, v in out.items()}
        values[TERMS_KEY] = self.reward.zero_shares(b, dev)
        values["episode"] = self.metrics.totals(b, state.numpy(COMPLETENESS), success, dev)
        return write(tensordict_reset, values)

    def _step(self, tensordict, next_tensordict):
        clock = self.profile is not None
        t0 = time.perf_counter() if clock else 0.0
        b, dev = next_tensordict.batch_size, next_tensordict.device
        n = batch_n(b)
        prev, nxt = StepArrays(tensordict, n), StepArrays(next_tensordict, n)
        out = self._rules(prev, nxt, n)
        success = out["success"]
        t1 = time.perf_counter() if clock else 0.0
        out.update(self.features.step_values(nxt, prev))
        t2 = time.perf_counter() if clock else 0.0
        block = self.reward.pay(prev, nxt, n)
        t3 = time.perf_counter() if clock else 0.0
        self.metrics.add(prev, nxt, block)
        t4 = time.perf_counter() if clock else 0.0
        values = {k: as_tensor(v, b, dev) for k, v in out.items()}
        values["reward"], values[TERMS_KEY] = self.reward.columns(block, b, dev)
        values["episode"] = self.metrics.totals(b, nxt.numpy(COMPLETENESS), success, dev)
        write(next_tensordict, values)
        if clock:
            t5 = time.perf_counter()
            for stage, dt in zip(
                STAGES, (t1 - t0, t2 - t1, t3 - t2, t4 - t3, t5 - t4), strict=True
            ):
                self.profile[stage] = self.profile.get(stage, 0.0) + dt
        return next_tensordict

    def _rules(self, prev: StepArrays, nxt: StepArrays, n: int) -> dict[str, np.ndarray]:
        """The step count, ``truncated``, ``terminated``, ``done``, ``success`` and ``crash``
        of a step, ``(n, 1)`` each, in one compiled call
        (:func:`~mapexplore.envs.kernels.episode_rules`); put in ``nxt`` for the stages
        after, with the scan's nearest range."""
        flags = {k: np.empty((n, 1), bool) for k in ("truncated", "terminated", "done")}
        success, crash = np.empty((n, 1), bool), np.empty((n, 1), bool)
        count, scan_min = np.empty((n, 1), np.int64), np.empty(n, np.float32)
        own = nxt.numpy("truncated") if nxt.has("truncated") else _NO_FLAGS
        episode_rules(
            prev.numpy(STEP_COUNT),
            self.max_steps,
            nxt.numpy(COMPLETENESS),
            np.float32(self.rules.threshold),
            nxt.numpy("scan"),
            np.float32(self.rules.l_min + 1e-6),
            nxt.numpy("terminated"),
            nxt.numpy("done"),
            own,
            count,
            flags["truncated"],
            flags["terminated"],
            flags["done"],
            success,
            crash,
            scan_min,
        )
        nxt.put(STEP_COUNT, count)
        nxt.put("success", success)
        nxt.put("crash", crash)
        nxt.put_scan_min(scan_min)
        return {STEP_COUNT: count, **flags, "success": success, "crash": crash}

    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        raise RuntimeError("EpisodeStep is stateful and only runs inside an environment")

    # ------------------------------------------------------------------ specs
    def transform_observation_spec(self, observation_spec: Composite) -> Composite:
        b = observation_spec.shape
        observation_spec[STEP_COUNT] = Bounded(
            low=0, high=torch.iinfo(torch.int64).max, shape=(*b, 1), dtype=torch.int64,
            device=observation_spec.device,
        )  # fmt: skip
        for part in self.components:
            observation_spec = part.transform_observation_spec(observation_spec)
        return observation_spec

    def transform_output_spec(self, output_spec: Composite) -> Composite:
        done_spec = output_spec["full_done_spec"]
        shape = done_spec["done"].shape
        for key in ("truncated", "done"):
            done_spec[key] = Categorical(
                2, dtype=torch.bool, device=output_spec.device, shape=shape
            )
        return super().transform_output_spec(output_spec)

    def transform_input_spec(self, input_spec: Composite) -> Composite:
        if input_spec["full_state_spec"] is None:
            input_spec["full_state_spec"] = Composite(
                shape=input_spec.shape, device=input_spec.device
            )
        shape = self.parent.output_spec["full_done_spec"]["done"].shape
        input_spec["full_state_spec", STEP_COUNT] = Bounded(
            low=0, high=torch.iinfo(torch.int64).max, shape=shape, dtype=torch.int64,
            device=input_spec.device,
        )  # fmt: skip
        return input_spec
