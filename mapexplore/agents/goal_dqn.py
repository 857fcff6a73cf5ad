"""A learned explorer that chooses goals on the map: DQN over masked frontier candidates.

The env is a :class:`~mapexplore.envs.decision.DecisionEnv`: one step is one goal decision,
the frontier explorer's planner and pure pursuit drive there. The Q-network scores every
candidate slot from its features and a context pooled over all candidates (a DeepSets
network: a shared embedding per candidate, the masked mean and max of the embeddings, a
shared head), so it sees each goal against the others; ``algo.scorer=attention`` lets each
goal attend to every other instead (:class:`AttentionScorer`). Empty slots are masked
(``action_mask``) in the greedy choice, in epsilon-greedy exploration and in the target's
max (TorchRL's ``QValueActor`` and ``EGreedyModule`` read the mask).

DQN rather than PPO: each decision costs tens of control steps and a path search, so the
samples are dear, and replay reuses each one many times; the run core's replay buffer,
its resume and its periodic tests apply as they are.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
from tensordict.nn import TensorDictSequential
from torchrl.data import Categorical
from torchrl.modules import MLP, EGreedyModule, QValueActor
from torchrl.objectives import DQNLoss, SoftUpdate

from mapexplore.agents.dqn import QLearner


@dataclass(frozen=True)
class GoalDQNParams:
    """Hyper-parameters; field names match ``conf/algo/goal_dqn.yaml``."""

    hidden: int = 128
    #: the Q-network: "deepsets" (each goal against the pooled others) or "attention" (each
    #: goal attends to every other, their relative positions included)
    scorer: str = "deepsets"
    #: attention only: encoder layers and heads
    attention_layers: int = 2
    attention_heads: int = 4
    path_prior: float = 1.0
    lr: float = 3e-4
    tau: float = 0.01
    gamma: float = 0.99
    batch_size: int = 128
    buffer_size: int = 100_000
    eps_init: float = 1.0
    eps_end: float = 0.05
    eps_annealing_steps: int = 5_000
    max_candidates: int = 16
    decide_every: int = 15
    decide_when_seen: bool = True
    reward_path: float = 1.0
    reward_success: float = 5.0
    reward_stall: float = 0.5
    stall_area_m2: float = 0.02
    min_frontier_size: float = 0.3
    progress_timeout: int = 50
    #: tests only: choose the nearest goal when the map grew by less than rescue_area_m2
    #: over the last rescue_steps control steps (0: never)
    rescue_steps: int = 100
    rescue_area_m2: float = 1.0

    def __post_init__(self) -> None:
        if self.max_candidates < 1 or self.decide_every < 1:
            raise ValueError("max_candidates and decide_every must be at least 1")
        if self.scorer not in SCORERS:
            raise ValueError(f"scorer must be one of {', '.join(SCORERS)}, not {self.scorer!r}")
        if self.scorer == "attention" and self.hidden % self.attention_heads:
            raise ValueError(
                f"hidden ({self.hidden}) must be a multiple of attention_heads "
                f"({self.attention_heads})"
            )


class CandidateScorer(torch.nn.Module):
    """Q-values ``(*b, K)`` of a flattened ``(*b, K * F)`` candidate observation; feature 0
    of each slot is 1 for a goal and 0 for an empty slot.

    A slot's value is ``-path_prior`` x its path length (m) plus what the network adds: the
    return of a goal is minus the path to it and minus the path after it, so the network
    learns the second part, and an untrained one chooses the nearest goal."""

    def __init__(self, k: int, f: int, hidden: int, path_prior: float = 1.0, device=None):
        from mapexplore.envs.decision import CANDIDATE_FEATURES, FEATURE_SCALE_M

        super().__init__()
        self.k, self.f, self.path_prior = k, f, float(path_prior)
        self._path = CANDIDATE_FEATURES.index("path_m")
        self._scale = FEATURE_SCALE_M
        self.embed = MLP(in_features=f, out_features=hidden, num_cells=[hidden],
                         activation_class=torch.nn.ReLU, device=device)  # fmt: skip
        self.head = MLP(in_features=3 * hidden, out_features=1, num_cells=[hidden, hidden],
                        activation_class=torch.nn.ReLU, device=device)  # fmt: skip

    def forward(self, observation: torch.Tensor) -> torch.Tensor:
        x = observation.unflatten(-1, (self.k, self.f))
        valid = x[..., :1]
        e = torch.relu(self.embed(x))
        count = valid.sum(-2, keepdim=True).clamp(min=1.0)
        mean = (e * valid).sum(-2, keepdim=True) / count
        top = (e * valid - (1 - valid) * 1e4).amax(-2, keepdim=True).clamp(min=0.0)
        ctx = torch.cat([mean, top], -1).expand(*e.shape[:-1], -1)
        prior = self.path_prior * self._scale * x[..., self._path]
        return self.head(torch.cat([e, ctx], -1)).squeeze(-1) - prior


class AttentionScorer(torch.nn.Module):
    """Q-values as :class:`CandidateScorer`'s, with attention among the goals in place of the
    pooled context: each slot's embedding (its features and its goal's egocentric position)
    passes through a transformer encoder in which it attends to every goal (empty slots
    masked as keys), as ARiADNE's encoder attends among its graph's nodes. A goal's value can
    thus depend on where the other goals lie: whether taking it leaves one behind."""

    def __init__(self, k: int, f: int, hidden: int, path_prior: float = 1.0, layers: int = 2,
                 heads: int = 4, device=None):  # fmt: skip
        from mapexplore.envs.decision import CANDIDATE_FEATURES, FEATURE_SCALE_M

        super().__init__()
        self.k, self.f, self.path_prior = k, f, float(path_prior)
        self._path = CANDIDATE_FEATURES.index("path_m")
        self._turn = CANDIDATE_FEATURES.index("turn")
        self._straight = CANDIDATE_FEATURES.index("straight_m")
        self._scale = FEATURE_SCALE_M
        self.embed = MLP(in_features=f + 2, out_features=hidden, num_cells=[hidden],
                         activation_class=torch.nn.ReLU, device=device)  # fmt: skip
        layer = torch.nn.TransformerEncoderLayer(
            hidden, heads, dim_feedforward=2 * hidden, dropout=0.0, batch_first=True,
            device=device,
        )  # fmt: skip
        self.encoder = torch.nn.TransformerEncoder(layer, layers, enable_nested_tensor=False)
        self.head = MLP(in_features=hidden, out_features=1, num_cells=[hidden],
                        activation_class=torch.nn.ReLU, device=device)  # fmt: skip

    def forward(self, observation: torch.Tensor) -> torch.Tensor:
        x = observation.unflatten(-1, (self.k, self.f))
        batch = x.shape[:-2]
        x = x.reshape(-1, self.k, self.f)
        angle = torch.pi * x[..., self._turn]
        dist = x[..., self._straight]
        xy = torch.stack([dist * torch.cos(angle), dist * torch.sin(angle)], -1)
        empty = x[..., 0] < 0.5
        empty[:, 0] &= ~empty.all(-1)  # a row without goals attends to its first slot
        h = self.encoder(torch.relu(self.embed(torch.cat([x, xy], -1))),
                         src_key_padding_mask=empty)  # fmt: skip
        prior = self.path_prior * self._scale * x[..., self._path]
        return (self.head(h).squeeze(-1) - prior).reshape(*batch, self.k)


#: The Q-networks ``algo.scorer`` names (:class:`CandidateScorer`, :class:`AttentionScorer`).
SCORERS = ("deepsets", "attention")


def make_scorer(params: GoalDQNParams, f: int, device=None) -> torch.nn.Module:
    """The Q-network ``params.scorer`` names, for ``params.max_candidates`` slots of ``f``
    features."""
    k = params.max_candidates
    if params.scorer == "attention":
        return AttentionScorer(k, f, params.hidden, params.path_prior,
                               params.attention_layers, params.attention_heads, device)  # fmt: skip
    return CandidateScorer(k, f, params.hidden, params.path_prior, device)


class GoalDQNAgent(QLearner):
    """Candidate scorer, masked epsilon-greedy exploration, DQN loss and target network."""

    name = "goal_dqn"

    def __init__(self, obs_dim: int, action_spec, params: GoalDQNParams, device) -> None:
        from mapexplore.envs.decision import CANDIDATE_FEATURES

        self.params = params
        k, f = params.max_candidates, len(CANDIDATE_FEATURES)
        if obs_dim != k * f:
            raise ValueError(f"a goal observation has {k} x {f} values, got {obs_dim}")
        self.scorer = net = make_scorer(params, f, device)
        one = Categorical(k, shape=(), dtype=torch.int64, device=device)  # one robot's
        self.qnet = QValueActor(net, in_keys=["observation"], spec=one,
                                action_mask_key="action_mask")  # fmt: skip
        self.egreedy = EGreedyModule(
            spec=action_spec.clone(),
            eps_init=params.eps_init,
            eps_end=params.eps_end,
            annealing_num_steps=params.eps_annealing_steps,
            action_mask_key="action_mask",
            device=device,
        )
        self.explore = TensorDictSequential(self.qnet, self.egreedy)
        self.eval_policy = self.qnet
        self.loss = DQNLoss(self.qnet, delay_value=True, action_space="categorical")
        self.loss.make_value_estimator(gamma=params.gamma)
        self.target_updater = SoftUpdate(self.loss, tau=params.tau)
        self.optim = torch.optim.Adam(self.loss.parameters(), lr=params.lr)

    @staticmethod
    def prepare_env(env, params: GoalDQNParams):
        """Unused: the agent builds its own env (:meth:`build_env`)."""
        return env

    @staticmethod
    def build_env(cfg, params: GoalDQNParams, seed: int, num_envs: int | None, emit_map: bool):
        """A :class:`DecisionEnv` over ``num_envs`` control envs of ``cfg`` (one robot and
        seed each; ``None``: one robot, unbatched)."""
        from omegaconf import OmegaConf

        from mapexplore.agents.frontier import FrontierExplorer
        from mapexplore.envs.decision import DecisionEnv, GoalReward
        from mapexplore.envs.factory import make_env

        single = OmegaConf.merge(cfg, {"env": {"num_envs": None}})
        n = 1 if num_envs is None else int(num_envs)
        envs = [make_env(single, seed=seed + 100_003 * i, emit_map=True) for i in range(n)]
        robot, explore, sensor_range = _explorer_params(cfg, params)
        explorers = [FrontierExplorer(e.base_env.source.frame, *robot, explore) for e in envs]
        reward = GoalReward(params.reward_path, params.reward_success, params.reward_stall,
                            params.stall_area_m2)  # fmt: skip
        return DecisionEnv(
            envs,
            explorers,
            reward,
            max_candidates=params.max_candidates,
            decide_every=params.decide_every,
            decide_when_seen=params.decide_when_seen,
            batched=num_envs is not None,
            emit_map=emit_map,
            sensor_range=sensor_range,
        )

    @staticmethod
    def test_env(cfg, params: GoalDQNParams, agent: GoalDQNAgent, seed: int):
        """The control env of ``cfg`` (one robot, with its map) and the learned choice
        driving it (:class:`GoalExplorer`): how tests run it, like the frontier entrants."""
        from omegaconf import OmegaConf

        from mapexplore.envs.decision import GoalExplorer
        from mapexplore.envs.factory import make_env

        env = make_env(OmegaConf.merge(cfg, {"env": {"num_envs": None}}), seed=seed,
                       emit_map=True)  # fmt: skip
        robot, explore, sensor_range = _explorer_params(cfg, params)
        explorer = GoalExplorer(
            env.base_env.source.frame,
            *robot,
            explore,
            qnet=agent.scorer,
            max_candidates=params.max_candidates,
            sensor_range=sensor_range,
            decide_when_seen=params.decide_when_seen,
            rescue_steps=params.rescue_steps,
            rescue_area_m2=params.rescue_area_m2,
        )
        return env, explorer


def _explorer_params(cfg, params: GoalDQNParams):
    """``((radius, max_linear, max_angular), FrontierParams, lidar range)`` of ``cfg``: the
    planner and pursuit of the nearest-frontier explorer, re-planned every
    ``decide_every`` steps."""
    from omegaconf import OmegaConf

    from mapexplore.agents.frontier import FrontierParams
    from mapexplore.envs.factory import make_sim_params

    sim = make_sim_params(OmegaConf.to_container(cfg.env, resolve=True))
    explore = FrontierParams(
        min_frontier_size=params.min_frontier_size,
        progress_timeout=params.progress_timeout,
        gain_scale=0.0,
        planner_every=params.decide_every,
    )
    robot = (sim.robot.radius, sim.robot.max_linear, sim.robot.max_angular)
    return robot, explore, sim.lidar.max_range
