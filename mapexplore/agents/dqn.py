"""DQN on a discretised action set (thesis §4.6.4, after Botteghi et al. 2020).

Actions are the product of linear {0, k_v} and angular {-k_w, 0, k_w} setpoints: six
actions, mapped to (v, ω) by :class:`DiscreteActions`, a TorchRL inverse transform, so the
env itself stays continuous. Q-network: an MLP (TorchRL ``MLP``) behind ``QValueActor``,
epsilon-greedy exploration (``EGreedyModule``), ``DQNLoss`` with a target network updated by
``SoftUpdate``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import torch
from tensordict.nn import TensorDictSequential
from torchrl.data import Composite, OneHot
from torchrl.envs.transforms import Transform
from torchrl.modules import MLP, EGreedyModule, QValueActor
from torchrl.objectives import DQNLoss, SoftUpdate

from mapexplore.agents.replay import uniform_buffer


def action_table(linear_k: float, angular_k: float) -> torch.Tensor:
    """``(6, 2)`` setpoints: linear {0, k_v} x angular {-k_w, 0, k_w}."""
    return torch.tensor([[v, w] for v in (0.0, linear_k) for w in (-angular_k, 0.0, angular_k)])


class DiscreteActions(Transform):
    """Map a one-hot action over ``table``'s rows to the continuous setpoint of that row.

    >>> t = DiscreteActions(action_table(0.22, 1.0))
    >>> t._inv_apply_transform(torch.tensor([0, 0, 0, 0, 0, 1])).tolist()
    [0.2199999988079071, 1.0]
    """

    def __init__(self, table: torch.Tensor) -> None:
        super().__init__(in_keys_inv=["action"], out_keys_inv=["action"])
        self.register_buffer("table", torch.as_tensor(table, dtype=torch.float32))

    def _inv_apply_transform(self, action: torch.Tensor) -> torch.Tensor:
        return self.table[action.long().argmax(-1)]

    def transform_input_spec(self, input_spec: Composite) -> Composite:
        input_spec = input_spec.clone()
        cont = input_spec["full_action_spec", "action"]
        n = self.table.shape[0]
        input_spec["full_action_spec", "action"] = OneHot(
            n=n, shape=(*cont.shape[:-1], n), dtype=torch.long, device=cont.device
        )
        return input_spec


@dataclass(frozen=True)
class DQNParams:
    """Hyper-parameters; field names match ``conf/algo/dqn.yaml``."""

    hidden: int = 512
    layers: int = 3
    lr: float = 1e-4
    tau: float = 1e-3
    gamma: float = 0.99
    batch_size: int = 64
    buffer_size: int = 1_000_000
    eps_init: float = 1.0
    eps_end: float = 0.05
    eps_annealing_steps: int = 100_000
    linear_k: float = 0.22
    angular_k: float = 1.4


class QLearner:
    """What DQN and DRQN share: epsilon annealing, the update step and checkpoint state.

    Subclasses set ``loss`` (a ``DQNLoss``), ``optim``, ``egreedy`` and ``target_updater``.
    """

    name = "q"

    def _loss(self, batch) -> torch.Tensor:
        return self.loss(batch)["loss"]

    def make_buffer(self, size: int, device: torch.device):
        """Uniform replay of single transitions."""
        return uniform_buffer(size, self.params.batch_size, device)

    def noise_step(self, frames: int) -> None:
        self.egreedy.step(frames)

    def update(self, batch) -> dict[str, float]:
        loss = self._loss(batch)
        value = float(loss.detach())
        if not math.isfinite(value):
            raise FloatingPointError(f"non-finite {self.name.upper()} loss {value}")
        self.optim.zero_grad()
        loss.backward()
        self.optim.step()
        self.target_updater.step()
        return {"loss_value": value}

    def state_dict(self) -> dict:
        return {
            "loss": self.loss.state_dict(),
            "optim": self.optim.state_dict(),
            "egreedy": self.egreedy.state_dict(),
        }

    def load_state_dict(self, state: dict) -> None:
        self.loss.load_state_dict(state["loss"])
        self.optim.load_state_dict(state["optim"])
        self.egreedy.load_state_dict(state["egreedy"])


class DQNAgent(QLearner):
    """Q-network, epsilon-greedy exploration, loss, target updates and optimiser."""

    name = "dqn"

    def __init__(self, obs_dim: int, action_spec, params: DQNParams, device: torch.device) -> None:
        self.params = params
        n = action_spec.shape[-1]
        net = MLP(
            in_features=obs_dim,
            out_features=n,
            num_cells=[params.hidden] * params.layers,
            activation_class=torch.nn.ReLU,
            device=device,
        )
        self.qnet = QValueActor(net, in_keys=["observation"], spec=action_spec.clone())
        self.egreedy = EGreedyModule(
            spec=action_spec.clone(),
            eps_init=params.eps_init,
            eps_end=params.eps_end,
            annealing_num_steps=params.eps_annealing_steps,
            device=device,
        )
        self.explore = TensorDictSequential(self.qnet, self.egreedy)
        self.eval_policy = self.qnet
        self.loss = DQNLoss(self.qnet, delay_value=True, action_space=action_spec.clone())
        self.loss.make_value_estimator(gamma=params.gamma)
        self.target_updater = SoftUpdate(self.loss, tau=params.tau)
        self.optim = torch.optim.Adam(self.loss.parameters(), lr=params.lr, fused=True)

    @staticmethod
    def prepare_env(env, params: DQNParams):
        """Give the env the discrete action set."""
        env.append_transform(DiscreteActions(action_table(params.linear_k, params.angular_k)))
        return env
