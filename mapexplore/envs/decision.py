"""Exploration as a sequence of goal decisions: a TorchRL env whose action is a frontier goal.

Each step of :class:`DecisionEnv` is one macro-action. The policy picks one of up to
``max_candidates`` goals on the SLAM map (each reachable frontier region's closest cell,
nearest first: :meth:`FrontierExplorer.candidates`); the frontier explorer's planner and
pure pursuit drive the robot there in the control env underneath (the full env of
:func:`~mapexplore.envs.factory.make_env`, its own robot and seed per robot of the batch).
The decision ends when the goal is reached, a newly seen wall blocks its path,
``decide_every`` control steps have passed, or it made no progress for ``progress_timeout``
steps (then it is blacklisted); or when the control episode ends (at C, or at T). Every
decision takes at least one control step.

Observation: for each candidate slot :data:`CANDIDATE_FEATURES` (zeros for an empty slot),
flattened, and ``action_mask`` (the slots that hold a goal). Reward (:class:`GoalReward`):
minus the path driven, a bonus at C, a penalty for a decision that mapped almost nothing.
The step's other keys are the control env's (true pose, completeness, plan, the episode
totals with ``reward`` replaced by the decision reward), so the collectors, the episode
rows, the evaluation and the GIFs read it as they read the control env.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np
import torch
from scipy import ndimage
from tensordict import TensorDict, TensorDictBase
from torchrl.data import Binary, Categorical, Composite, Unbounded
from torchrl.envs import EnvBase

from mapexplore.agents.frontier import Candidates, FrontierExplorer
from mapexplore.envs.episode import EPISODE_FIELDS, episode_columns, episode_field
from mapexplore.slam.grid import UNKNOWN

#: Per-candidate features, in order.
CANDIDATE_FEATURES = (
    "valid",  # 1 for a goal, 0 for an empty slot
    "path_m",  # path length to the goal / 10 m
    "extra_path_m",  # path length minus the nearest candidate's / 10 m
    "rank",  # place in the distance order / max_candidates
    "frontier_m",  # size of the goal's frontier region / 5 m
    "unknown_near",  # share of unknown cells within the lidar's range of the goal
    "turn",  # heading change to face the goal / π
    "straight_m",  # straight-line distance / 10 m
    "candidates",  # how many goals there are / max_candidates
    "known",  # share of the map's cells known
    "from_last_goal",  # distance to the goal of the last decision / 10 m, at most 1
)
#: Metres per unit of the distance features (``path_m``, ``extra_path_m``, ``straight_m``).
FEATURE_SCALE_M = 10.0
#: What each decision step passes through from the control env.
PASSED = ("true_pose", "slam_pose", "map_completeness", "plan_id", "start_id", "success", "crash")


@dataclass(frozen=True)
class GoalReward:
    """The reward of one decision: ``-path * length_m + success (at C) - stall`` (when the
    decision mapped less than ``stall_area_m2``). Weights are ``algo.reward_*`` and
    ``algo.stall_area_m2`` (:class:`~mapexplore.agents.goal_dqn.GoalDQNParams`)."""

    path: float
    success: float
    stall: float
    stall_area_m2: float

    TERMS = ("path", "success", "stall")

    def terms(self, length_m: float, reached_c: bool, new_area_m2: float) -> dict[str, float]:
        return {
            "path": -self.path * length_m,
            "success": self.success * float(reached_c),
            "stall": -self.stall * float(new_area_m2 < self.stall_area_m2),
        }


def candidate_features(
    explorer: FrontierExplorer,
    cands: Candidates | None,
    ternary: np.ndarray,
    pose: np.ndarray,
    k: int,
    sensor_range: float,
) -> tuple[torch.Tensor, torch.Tensor]:
    """The flattened ``(k * F)`` :data:`CANDIDATE_FEATURES` of ``cands`` and the mask of
    the slots that hold a goal (with no goal left, slot 0: the robot stops)."""
    feats = np.zeros((k, len(CANDIDATE_FEATURES)), dtype=np.float32)
    mask = np.zeros(k, dtype=bool)
    if cands is None:
        mask[0] = True
        return torch.from_numpy(feats.reshape(-1)), torch.from_numpy(mask)
    n = min(len(cands.goals), k)
    rows = np.array([g[0] for g in cands.goals[:n]])
    cols = np.array([g[1] for g in cands.goals[:n]])
    xy = explorer._xy(rows, cols)
    unknown = ternary == UNKNOWN
    width = 2 * int(sensor_range / explorer.grid.resolution) + 1
    near = ndimage.uniform_filter(unknown.astype(np.float32), size=width, mode="constant")
    heading = np.arctan2(xy[:, 1] - pose[1], xy[:, 0] - pose[0]) - pose[2]
    turn = np.abs((heading + math.pi) % (2 * math.pi) - math.pi) / math.pi
    lengths = cands.lengths[:n]
    last = explorer._plan  # the goal being driven to, chosen by the last decision
    if last is None:
        from_last = np.ones(n)
    else:
        gx, gy = explorer._xy(*last.goal)
        from_last = np.minimum(np.hypot(xy[:, 0] - gx, xy[:, 1] - gy) / FEATURE_SCALE_M, 1.0)
    feats[:n] = np.stack(
        [
            np.ones(n),
            lengths / FEATURE_SCALE_M,
            (lengths - lengths[0]) / FEATURE_SCALE_M,
            np.arange(n) / k,
            cands.sizes[:n] / 5.0,
            near[rows, cols],
            turn,
            np.hypot(xy[:, 0] - pose[0], xy[:, 1] - pose[1]) / FEATURE_SCALE_M,
            np.full(n, len(cands.goals) / k),
            np.full(n, 1.0 - unknown.mean()),
            from_last,
        ],
        axis=-1,
    )
    mask[:n] = True
    return torch.from_numpy(feats.reshape(-1)), torch.from_numpy(mask)


class GoalExplorer(FrontierExplorer):
    """The decision env's policy at the control level, for tests: the frontier explorer
    whose goal is the learned choice (``qnet``: Q-values of the candidate observation, the
    mask applied), chosen when the decision env would choose (none yet, reached, blocked,
    ``planner_every`` steps, blacklisted). It runs in the control env like any explorer, so
    its tests, rows, poses and GIFs are those of the frontier entrants.

    A rescuer, as Chen et al. (2019) pair with their learned explorer: when the map has grown
    by less than ``rescue_area_m2`` over the last ``rescue_steps`` control steps, the nearest
    goal is chosen instead of the learned one until it grows again (``rescues`` counts those
    decisions, ``decisions`` all of them). ``rescue_steps=0`` turns it off.

    Args:
        qnet: Module from the candidate observation ``(k * F)`` to ``k`` Q-values.
        max_candidates: Goal slots k.
        sensor_range: The lidar's range (m).
        rescue_steps, rescue_area_m2: The rescuer's window and the growth it expects.
        *args, **kwargs: :class:`FrontierExplorer`'s.
    """

    def __init__(self, *args, qnet, max_candidates: int, sensor_range: float,
                 decide_when_seen: bool = False, rescue_steps: int = 0,
                 rescue_area_m2: float = 1.0, **kwargs) -> None:  # fmt: skip
        self.qnet, self.k, self.sensor_range = qnet, int(max_candidates), float(sensor_range)
        self.decide_when_seen = bool(decide_when_seen)
        self.rescue_steps, self.rescue_area_m2 = int(rescue_steps), float(rescue_area_m2)
        super().__init__(*args, **kwargs)

    def reset(self) -> None:
        super().reset()
        self.known: list[int] = []
        self.rescues = self.decisions = 0

    def control(self, ternary: np.ndarray, pose: np.ndarray) -> np.ndarray:
        if self.rescue_steps:
            self.known.append(int(np.count_nonzero(ternary != UNKNOWN)))
            del self.known[: -self.rescue_steps - 1]
        return super().control(ternary, pose)

    def stalled(self) -> bool:
        """Whether the map grew by less than ``rescue_area_m2`` over ``rescue_steps``."""
        if not self.rescue_steps or len(self.known) <= self.rescue_steps:
            return False
        grown = (self.known[-1] - self.known[0]) * self.grid.resolution**2
        return grown < self.rescue_area_m2

    def plan(self, ternary: np.ndarray, pose: np.ndarray):
        self._seen = (ternary, pose)
        return super().plan(ternary, pose)

    def choose(self, cands: Candidates) -> int:
        self.decisions += 1
        if self.stalled():
            self.rescues += 1
            return 0
        obs, mask = candidate_features(self, cands, *self._seen, self.k, self.sensor_range)
        with torch.no_grad():
            q = self.qnet(obs.unsqueeze(0)).squeeze(0)
        q = torch.where(mask, q, torch.finfo(q.dtype).min)
        return int(q.argmax()) % len(cands.goals)

    def due(self, ternary: np.ndarray, pose: np.ndarray, seen: bool = True) -> bool:
        return super().due(ternary, pose, seen=self.decide_when_seen)


class _Robot:
    """One robot's control env, its explorer and the state of its decision."""

    def __init__(self, env, explorer: FrontierExplorer) -> None:
        self.env, self.explorer = env, explorer
        self.td: TensorDictBase | None = None
        self.out: TensorDict | None = None  # the output of its last reset or step
        self.cands: Candidates | None = None
        self.mask = torch.ones(1, dtype=torch.bool)
        self.returns = dict.fromkeys(GoalReward.TERMS, 0.0)


class DecisionEnv(EnvBase):
    """Goal decisions over control envs (module docstring).

    Args:
        envs: Single-robot control envs that emit ``slam_map`` (one per robot).
        explorers: A :class:`FrontierExplorer` per env (its planner, pursuit, blacklist).
        reward: The decision reward.
        max_candidates: Goal slots K.
        decide_every: Most control steps per decision.
        decide_when_seen: Also decide again when the goal cell stops being a frontier (as
            the nearest-frontier explorer re-plans).
        batched: A batch of ``len(envs)`` robots; else one robot, batch ``[]``.
        emit_map: Pass ``slam_map`` through (the tests' GIFs).
        sensor_range: The lidar's range (m), for ``unknown_near``.
    """

    def __init__(
        self,
        envs: list,
        explorers: list[FrontierExplorer],
        reward: GoalReward,
        max_candidates: int = 16,
        decide_every: int = 25,
        decide_when_seen: bool = False,
        batched: bool = True,
        emit_map: bool = False,
        sensor_range: float = 3.5,
    ) -> None:
        if not batched and len(envs) != 1:
            raise ValueError("an unbatched DecisionEnv has one robot")
        super().__init__(batch_size=torch.Size([len(envs)] if batched else []), device="cpu")
        self.robots = [_Robot(e, x) for e, x in zip(envs, explorers, strict=True)]
        self.reward, self.k, self.decide_every = reward, int(max_candidates), int(decide_every)
        self.batched, self.emit_map, self.sensor_range = batched, emit_map, float(sensor_range)
        self.decide_when_seen = bool(decide_when_seen)
        for x in explorers:  # the planner's cadence is the decision's
            x.params = dataclasses.replace(x.params, planner_every=self.decide_every)
        self._make_specs(envs[0])

    # ------------------------------------------------------------------ the control env
    @property
    def base_env(self):
        """The first robot's simulator (its plan source names every episode's plan)."""
        return self.robots[0].env.base_env

    @property
    def control_env(self):
        """The first robot's control env (its episode rules and reward transforms)."""
        return self.robots[0].env

    @property
    def reward_terms(self) -> list[str]:
        """The decision reward's terms (the ``reward_<term>`` columns of the rows)."""
        return list(GoalReward.TERMS)

    @property
    def max_steps(self) -> int:
        """T of the control episode, in control steps (a bound on the decisions)."""
        from mapexplore.envs.factory import find_transform
        from mapexplore.envs.step import EpisodeStep

        return find_transform(self.control_env, EpisodeStep).max_steps

    def _make_specs(self, env) -> None:
        inner = env.full_observation_spec
        keep = [*PASSED, "episode"] + (["slam_map"] if self.emit_map else [])
        obs = Composite({k: inner[k].clone() for k in keep}, shape=())
        obs["episode"] = Unbounded((len(episode_columns(GoalReward.TERMS)),), dtype=torch.float32)
        obs["observation"] = Unbounded((self.k * len(CANDIDATE_FEATURES),), dtype=torch.float32)
        obs["action_mask"] = Binary(n=self.k, shape=(self.k,), dtype=torch.bool)
        b = self.batch_size
        self.observation_spec = obs.expand(*b) if len(b) else obs
        act = Categorical(self.k, shape=(), dtype=torch.int64)
        self.action_spec = act.expand(*b) if len(b) else act
        rew = Unbounded((1,), dtype=torch.float32)
        self.reward_spec = rew.expand(*b, 1) if len(b) else rew
        done = env.full_done_spec.clone()
        self.done_spec = done.expand(*b) if len(b) else done

    # ------------------------------------------------------------------ features
    def _observe(self, robot: _Robot) -> tuple[torch.Tensor, torch.Tensor]:
        ternary, pose = robot.td.get("slam_map").numpy(), _pose(robot.td)
        robot.cands = robot.explorer.candidates(ternary, pose)
        return candidate_features(
            robot.explorer, robot.cands, ternary, pose, self.k, self.sensor_range
        )

    def _out(self, robot: _Robot, td: TensorDictBase) -> TensorDict:
        keys = [*PASSED, "episode"] + (["slam_map"] if self.emit_map else [])
        out = td.select(*keys).clone()
        # the control env's totals with the decision reward's in place of its reward's
        episode = out.get("episode")[: len(EPISODE_FIELDS)].clone()
        episode[EPISODE_FIELDS.index("reward")] = sum(robot.returns.values())
        returns = torch.tensor([robot.returns[t] for t in GoalReward.TERMS], dtype=torch.float32)
        out.set("episode", torch.cat([episode, returns]))
        obs, mask = self._observe(robot)
        out.set("observation", obs)
        out.set("action_mask", mask)
        robot.mask = mask
        return out

    # ------------------------------------------------------------------ reset and step
    def _reset(self, tensordict: TensorDictBase | None = None, **kwargs) -> TensorDictBase:
        mask = None
        if tensordict is not None and "_reset" in tensordict.keys():
            mask = tensordict.get("_reset").reshape(-1)
        outs = []
        for i, robot in enumerate(self.robots):
            if mask is None or bool(mask[i]) or robot.out is None:
                robot.td = robot.env.reset()
                robot.explorer.reset()
                robot.returns = dict.fromkeys(GoalReward.TERMS, 0.0)
                robot.out = self._out(robot, robot.td)
                for key in ("done", "terminated", "truncated"):
                    robot.out.set(key, torch.zeros(1, dtype=torch.bool))
            outs.append(robot.out.exclude("reward"))
        return torch.stack(outs) if self.batched else outs[0]

    def _step(self, tensordict: TensorDictBase) -> TensorDictBase:
        action = tensordict.get("action")
        flat = action.reshape(-1)
        chosen = [self._valid(r, int(a)) for r, a in zip(self.robots, flat, strict=True)]
        # an empty slot (a random policy that ignores the mask) wraps round to a goal; the
        # step records the goal driven to, so that replay learns the value of what was done
        tensordict.set_("action", torch.tensor(chosen, dtype=action.dtype).reshape(action.shape))
        outs = [self._decide(robot, k) for robot, k in zip(self.robots, chosen, strict=True)]
        return torch.stack(outs) if self.batched else outs[0]

    @staticmethod
    def _valid(robot: _Robot, k: int) -> int:
        return 0 if robot.cands is None else k % min(len(robot.cands.goals), len(robot.mask))

    def _decide(self, robot: _Robot, k: int) -> TensorDict:
        """Drive robot to candidate ``k`` until the next decision; its step's output."""
        x, td = robot.explorer, robot.td
        start_len = float(episode_field(td.get("episode"), "trajectory_length_m"))
        known0 = int(np.count_nonzero(td.get("slam_map").numpy() != UNKNOWN))
        stop = robot.cands is None
        if not stop:
            if robot.cands.mcp is None:  # unpickled: the same search again
                robot.cands = x.candidates(td.get("slam_map").numpy(), _pose(td))
            x.commit(robot.cands, k)
        first = True
        while True:
            ternary, pose = td.get("slam_map").numpy(), _pose(td)
            action = None if stop else x.drive(ternary, pose, self.decide_when_seen, first)
            if action is None and not first:
                break  # a choice is due
            first = False
            td.set("action", torch.as_tensor(action if action is not None else np.zeros(2),
                                             dtype=torch.float32))  # fmt: skip
            td = robot.env.step(td)
            nxt = td.get("next")
            if bool(nxt.get("done").any()) or stop:
                break
            td = robot.env.step_mdp(td)
        nxt = td.get("next") if "next" in td.keys() else td
        done = bool(nxt.get("done").any()) or stop
        length = float(episode_field(nxt.get("episode"), "trajectory_length_m")) - start_len
        new_area = (
            int(np.count_nonzero(nxt.get("slam_map").numpy() != UNKNOWN)) - known0
        ) * x.grid.resolution**2
        terms = self.reward.terms(length, bool(nxt.get("success").any()), new_area)
        for term, value in terms.items():
            robot.returns[term] += value
        robot.td = robot.env.step_mdp(td) if "next" in td.keys() else td
        out = self._out(robot, nxt)
        out.set("reward", torch.tensor([sum(terms.values())], dtype=torch.float32))
        out.set("done", torch.tensor([done]))
        out.set("terminated", nxt.get("terminated").clone())
        out.set("truncated", torch.tensor([done and not bool(nxt.get("terminated").any())]))
        robot.out = out
        return out

    def _set_seed(self, seed: int | None) -> None:
        for i, robot in enumerate(self.robots):
            robot.env.set_seed(None if seed is None else seed + i)


def _pose(td: TensorDictBase) -> np.ndarray:
    return td.get("slam_pose").numpy().astype(np.float64).reshape(3)
