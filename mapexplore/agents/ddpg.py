"""DDPG as in the thesis (§4.5.2, Appendix B), on TorchRL's building blocks.

Actor and critic: three dense layers of 512 units with ReLU and batch normalisation after
each (no bias where batch norm follows), weights and biases drawn from U(-1/512, 1/512). The
actor's heads are a sigmoid for the linear speed (tanh with ``reverse``) and a tanh for the
turn rate, scaled to the robot's limits; the critic takes the action at its second layer and
has a linear output. ``DDPGLoss`` with target networks updated by ``SoftUpdate`` (τ = 1e-3),
Ornstein-Uhlenbeck exploration noise (``OrnsteinUhlenbeckProcessModule``), and an exponential
moving average of the actor's parameters (eq. 4.13, ``torch.optim.swa_utils``) that is the
policy evaluated and saved. The agent acts in a normalised action space (``prepare_env``).
Two optional additions (on by default, off with ``algo=ddpg_thesis``): n-step TD targets
and a small penalty on the actor heads' pre-activations.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import torch
from tensordict.nn import TensorDictModule, TensorDictSequential
from torch import nn
from torch.optim.swa_utils import AveragedModel, get_ema_multi_avg_fn
from torchrl.data import Bounded
from torchrl.envs.transforms import ActionScaling
from torchrl.modules import OrnsteinUhlenbeckProcessModule, ValueOperator
from torchrl.objectives import DDPGLoss, SoftUpdate

from mapexplore.agents.replay import uniform_buffer
from mapexplore.errors import ConfigError


@dataclass(frozen=True)
class DDPGParams:
    """Hyper-parameters (thesis Table B.1); field names match ``conf/algo/ddpg.yaml``.

    ``n_steps`` and ``preact_penalty`` are this project's two additions (n-step TD targets and
    a penalty on the heads' pre-activations that keeps them out of saturation); ``n_steps=1``
    and ``preact_penalty=0`` (``algo=ddpg_thesis``) are the thesis's DDPG.
    """

    hidden: int = 512
    actor_lr: float = 1e-3
    critic_lr: float = 1e-4
    tau: float = 1e-3
    gamma: float = 0.99
    batch_size: int = 64
    buffer_size: int = 1_000_000
    ema_decay: float = 0.999
    ou_theta: float = 0.15
    ou_sigma: float = 0.2
    ou_annealing_steps: int = 100_000
    reverse: bool = False
    min_linear: float = 0.1
    n_steps: int = 5  # thesis: 1 (see conf/algo/ddpg.yaml)
    preact_penalty: float = 1e-3  # thesis: 0
    #: side of the local map crop at the end of the observation (features.parts local_map),
    #: read by a CNN encoder; 0: no map input
    map_side: int = 0


def _init_uniform(module: nn.Module, bound: float) -> None:
    """U(-bound, bound) for the dense layers' weights and biases; batch norm keeps its own
    initialisation (scale 1, shift 0), as in the thesis's Keras layers."""
    for layer in module.modules():
        if isinstance(layer, nn.Linear):
            for p in layer.parameters():
                nn.init.uniform_(p, -bound, bound)


def _block(n_in: int, n_out: int) -> list[nn.Module]:
    return [nn.Linear(n_in, n_out, bias=False), nn.BatchNorm1d(n_out), nn.ReLU()]


class MapEncoder(nn.Module):
    """A CNN over a ``side`` x ``side`` map crop (three strided convolutions, then a dense
    layer): ``(n, side * side)`` → ``(n, out)``."""

    def __init__(self, side: int, out: int = 64) -> None:
        super().__init__()
        self.side = side
        self.conv = nn.Sequential(
            nn.Conv2d(1, 16, 5, stride=2, padding=2), nn.ReLU(),
            nn.Conv2d(16, 32, 3, stride=2, padding=1), nn.ReLU(),
            nn.Conv2d(32, 32, 3, stride=2, padding=1), nn.ReLU(),
            nn.Flatten(),
        )  # fmt: skip
        with torch.no_grad():
            n = self.conv(torch.zeros(1, 1, side, side)).shape[-1]
        self.dense = nn.Sequential(nn.Linear(n, out), nn.ReLU())
        self.out = out

    def forward(self, flat: torch.Tensor) -> torch.Tensor:
        return self.dense(self.conv(flat.reshape(-1, 1, self.side, self.side)))


class _Flat(nn.Module):
    """Run a batch-norm network on any leading shape by flattening it; with a map encoder,
    the observation's last ``side²`` values are its map crop, encoded by the CNN."""

    def _with_map(self, obs_dim: int, map_side: int) -> int:
        """Set up the encoder; the width of what the dense layers see."""
        self.encoder = None
        if not map_side:
            return obs_dim
        if obs_dim <= map_side * map_side:
            raise ConfigError(
                f"algo.map_side={map_side} needs a {map_side}x{map_side} map crop at the end "
                f"of the observation (features.parts local_map), got {obs_dim} values"
            )
        self.encoder = MapEncoder(map_side)
        self.map_cells = map_side * map_side
        return obs_dim - self.map_cells + self.encoder.out

    def _flat(self, x: torch.Tensor) -> tuple[torch.Tensor, torch.Size]:
        flat, lead = x.reshape(-1, x.shape[-1]), x.shape[:-1]
        if self.encoder is not None:
            m = self.map_cells
            flat = torch.cat([flat[:, :-m], self.encoder(flat[:, -m:])], dim=-1)
        return flat, lead


class ActorNet(_Flat):
    """observation → (v, ω) within ``[low, high]``."""

    def __init__(
        self,
        obs_dim: int,
        low: torch.Tensor,
        high: torch.Tensor,
        hidden: int = 512,
        reverse: bool = False,
        map_side: int = 0,
    ) -> None:
        super().__init__()
        width = self._with_map(obs_dim, map_side)
        self.body = nn.Sequential(
            *_block(width, hidden), *_block(hidden, hidden), *_block(hidden, hidden)
        )
        self.head = nn.Linear(hidden, 2)
        self.reverse = reverse
        self.last_preactivation: torch.Tensor | None = None
        self.register_buffer("low", torch.as_tensor(low, dtype=torch.float32))
        self.register_buffer("high", torch.as_tensor(high, dtype=torch.float32))
        _init_uniform(self.body, 1.0 / hidden)
        _init_uniform(self.head, 1.0 / hidden)

    def preactivation(self, obs: torch.Tensor) -> torch.Tensor:
        """The heads' inputs, before the sigmoid / tanh."""
        return self.head(self.body(self._flat(obs)[0]))

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        lead = obs.shape[:-1]
        z = self.preactivation(obs)
        if z.requires_grad:  # the loss's pass with the live weights: kept for the penalty
            self.last_preactivation = z
        v01 = (torch.tanh(z[:, 0]) + 1) / 2 if self.reverse else torch.sigmoid(z[:, 0])
        w01 = (torch.tanh(z[:, 1]) + 1) / 2
        unit = torch.stack([v01, w01], dim=-1)
        return (self.low + (self.high - self.low) * unit).reshape(*lead, 2)


class CriticNet(_Flat):
    """(observation, action) → Q; the action joins at the second layer."""

    def __init__(self, obs_dim: int, hidden: int = 512, map_side: int = 0) -> None:
        super().__init__()
        self.first = nn.Sequential(*_block(self._with_map(obs_dim, map_side), hidden))
        self.rest = nn.Sequential(*_block(hidden + 2, hidden), *_block(hidden, hidden))
        self.out = nn.Linear(hidden, 1)
        for part in (self.first, self.rest, self.out):
            _init_uniform(part, 1.0 / hidden)

    def forward(self, obs: torch.Tensor, action: torch.Tensor) -> torch.Tensor:
        x, lead = self._flat(obs)
        a = action.reshape(-1, 2)
        q = self.out(self.rest(torch.cat([self.first(x), a], dim=-1)))
        return q.reshape(*lead, 1)


class UnitActions(ActionScaling):
    """TorchRL's ``ActionScaling`` with explicit bounds, advertising ``[-1, 1]`` as the
    action space (the inner spec, ``[0, v_max]``, would map to more than that when the
    policy's range starts at ``min_linear``), so random actions honour it too."""

    def _transform_leaf(self, spec):
        return Bounded(-1.0, 1.0, spec.shape, device=spec.device, dtype=spec.dtype)


class DDPGAgent:
    """The actor, critic, loss, target updater, optimisers, exploration and EMA policy."""

    name = "ddpg"

    def __init__(self, obs_dim: int, action_spec, params: DDPGParams, device: torch.device) -> None:
        self.params = params
        # the policy's own action space (prepare_env): [-1, 1] on both axes
        unit = Bounded(-1.0, 1.0, (2,), device=device)
        low, high = unit.space.low, unit.space.high
        actor = ActorNet(obs_dim, low, high, params.hidden, params.reverse, params.map_side)
        critic = CriticNet(obs_dim, params.hidden, params.map_side)
        actor, critic = actor.to(device), critic.to(device)
        self.actor = TensorDictModule(actor, in_keys=["observation"], out_keys=["action"])
        self.critic = ValueOperator(critic, in_keys=["observation", "action"])
        self.loss = DDPGLoss(self.actor, self.critic, delay_actor=True, delay_value=True)
        self.loss.make_value_estimator(gamma=params.gamma)
        self.target_updater = SoftUpdate(self.loss, tau=params.tau)
        # fused Adam: one kernel for all parameters, ~4x faster than the default on CPU
        self.actor_optim = torch.optim.Adam(
            self.loss.actor_network_params.parameters(), lr=params.actor_lr, fused=True
        )
        self.critic_optim = torch.optim.Adam(
            self.loss.value_network_params.parameters(), lr=params.critic_lr, fused=True
        )
        self.noise = OrnsteinUhlenbeckProcessModule(
            spec=Bounded(-1.0, 1.0, action_spec.shape, device=device),
            theta=params.ou_theta,
            sigma=params.ou_sigma,
            annealing_num_steps=params.ou_annealing_steps,
            device=device,
        )
        self.explore = TensorDictSequential(self.actor, self.noise)
        self.ema = AveragedModel(
            actor, multi_avg_fn=get_ema_multi_avg_fn(params.ema_decay), use_buffers=True
        )
        self.eval_policy = TensorDictModule(
            self.ema.module, in_keys=["observation"], out_keys=["action"]
        )

    @staticmethod
    def prepare_env(env, params: DDPGParams):
        """DDPG acts in ``[-1, 1]^2``, which TorchRL's ``ActionScaling`` maps onto
        ``[min_linear, max_linear] x [-max_angular, max_angular]`` (thesis: forward only, at
        least 0.1 m/s; with ``reverse`` the full ``[-max_linear, max_linear]``). So the OU
        noise's sigma is the same share of each action's range (as in Lillicrap et al.
        2015), not 0.2 m/s of a 0.22 m/s range and 0.2 rad/s of a 5.7 rad/s one."""
        space = env.action_spec.space
        low, high = space.low.clone(), space.high.clone()
        if not params.reverse:
            low[..., 0] = torch.clamp(low[..., 0], min=params.min_linear)
        env.append_transform(UnitActions(loc=(high + low) / 2, scale=(high - low) / 2))
        return env

    def make_buffer(self, size: int, device: torch.device):
        """Uniform replay of single transitions."""
        return uniform_buffer(size, self.params.batch_size, device)

    def noise_step(self, frames: int) -> None:
        self.noise.step(frames)

    def update(self, batch) -> dict[str, float]:
        """One gradient step of critic and actor, target soft update, EMA update."""
        self.actor.train()
        self.critic.train()
        losses = self.loss(batch)
        # z comes from the actor loss's own forward pass (the target actor's runs without
        # gradient), so the penalty costs no extra pass and batch norm sees each batch once;
        # taken (and cleared) every update, so no graph is kept from one update to the next
        net = self.actor.module
        z, net.last_preactivation = net.last_preactivation, None
        if self.params.preact_penalty > 0:
            # keep the heads out of saturation, where sigmoid / tanh pass no gradient and the
            # policy freezes at its limits (for example turning on the spot at minimum speed)
            if z is None:
                raise RuntimeError("DDPGLoss ran no actor pass with gradient to penalise")
            losses["loss_preact"] = self.params.preact_penalty * z.pow(2).mean()
        values = {k: float(v.detach()) for k, v in losses.items() if k.startswith("loss_")}
        if not all(math.isfinite(v) for v in values.values()):
            # before any step: the weights stay as they were, so the last checkpoint is usable
            raise FloatingPointError(f"non-finite DDPG loss {values}")
        self.critic_optim.zero_grad()
        self.actor_optim.zero_grad()
        # both backward passes before either step: the actor's loss reads the critic's weights
        # (detached), which a critic step would change in place
        sum(v for k, v in losses.items() if k.startswith("loss_")).backward()
        self.critic_optim.step()
        self.actor_optim.step()
        self.target_updater.step()
        self.ema.update_parameters(self.actor.module)
        self.actor.eval()  # batch norm uses its running statistics when acting
        return values

    def state_dict(self) -> dict:
        return {
            "loss": self.loss.state_dict(),
            "actor_optim": self.actor_optim.state_dict(),
            "critic_optim": self.critic_optim.state_dict(),
            "noise": self.noise.state_dict(),
            "ema": self.ema.state_dict(),
        }

    def load_state_dict(self, state: dict) -> None:
        self.loss.load_state_dict(state["loss"])
        self.actor_optim.load_state_dict(state["actor_optim"])
        self.critic_optim.load_state_dict(state["critic_optim"])
        self.noise.load_state_dict(state["noise"])
        self.ema.load_state_dict(state["ema"])
        self.actor.eval()  # as after an update: batch norm acts on its running statistics
