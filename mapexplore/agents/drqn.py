"""DRQN: DQN with an LSTM memory (thesis §4.6.4, Botteghi et al. 2020), after TorchRL's
``dqn_with_rnn`` tutorial: an MLP embedding, ``LSTMModule`` (its tensordict primer and
``InitTracker`` on the env carry the recurrent state through the collector and the replay
buffer), an MLP head and ``QValueModule``; sequence replay with ``SliceSampler`` (slices of
one trajectory, ``[batch, time]``) and ``DQNLoss`` on the LSTM in recurrent mode.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
from tensordict.nn import TensorDictModule, TensorDictSequential
from torchrl.data import LazyTensorStorage, OneHot, TensorDictReplayBuffer
from torchrl.data.replay_buffers import SliceSampler
from torchrl.modules import MLP, EGreedyModule, LSTMModule, QValueModule, set_recurrent_mode
from torchrl.objectives import DQNLoss, SoftUpdate

from mapexplore.agents.dqn import DiscreteActions, QLearner, action_table


@dataclass(frozen=True)
class DRQNParams:
    """Hyper-parameters; field names match ``conf/algo/drqn.yaml``."""

    hidden: int = 512
    lstm_hidden: int = 256
    lr: float = 1e-4
    tau: float = 1e-3
    gamma: float = 0.99
    batch_size: int = 16  # sequences per update
    seq_len: int = 8  # steps per sequence
    buffer_size: int = 1_000_000
    eps_init: float = 1.0
    eps_end: float = 0.05
    eps_annealing_steps: int = 100_000
    linear_k: float = 0.22
    angular_k: float = 1.4


class DRQNAgent(QLearner):
    """Recurrent Q-network, epsilon-greedy exploration, sequence loss, target updates."""

    name = "drqn"

    def __init__(self, obs_dim: int, action_spec, params: DRQNParams, device: torch.device) -> None:
        self.params = params
        n = action_spec.shape[-1]
        embed = TensorDictModule(
            MLP(
                in_features=obs_dim,
                out_features=params.hidden,
                num_cells=[params.hidden],
                activation_class=torch.nn.ReLU,
                activate_last_layer=True,
                device=device,
            ),
            in_keys=["observation"],
            out_keys=["embed"],
        )
        self.lstm = LSTMModule(
            input_size=params.hidden,
            hidden_size=params.lstm_hidden,
            in_key="embed",
            out_key="embed",
            device=device,
        )
        head = TensorDictModule(
            MLP(
                in_features=params.lstm_hidden,
                out_features=n,
                num_cells=[params.hidden],
                activation_class=torch.nn.ReLU,
                device=device,
            ),
            in_keys=["embed"],
            out_keys=["action_value"],
        )
        one = OneHot(n=n, dtype=action_spec.dtype, device=device)  # per-sample spec
        qval = QValueModule(spec=one)
        self.eval_policy = TensorDictSequential(embed, self.lstm, head, qval)
        self.egreedy = EGreedyModule(
            spec=action_spec.clone(),
            eps_init=params.eps_init,
            eps_end=params.eps_end,
            annealing_num_steps=params.eps_annealing_steps,
            device=device,
        )
        self.explore = TensorDictSequential(self.eval_policy, self.egreedy)
        self.loss = DQNLoss(self.eval_policy, delay_value=True, action_space=one)
        self.loss.make_value_estimator(gamma=params.gamma)
        self.target_updater = SoftUpdate(self.loss, tau=params.tau)
        self.optim = torch.optim.Adam(self.loss.parameters(), lr=params.lr, fused=True)

    @staticmethod
    def prepare_env(env, params: DRQNParams):
        """Discrete actions, and the primer that puts the LSTM state in every tensordict."""
        env.append_transform(DiscreteActions(action_table(params.linear_k, params.angular_k)))
        lstm = LSTMModule(
            input_size=params.hidden,
            hidden_size=params.lstm_hidden,
            in_key="embed",
            out_key="embed",
        )
        env.append_transform(lstm.make_tensordict_primer())
        return env

    def make_buffer(self, size: int, device: torch.device) -> TensorDictReplayBuffer:
        """Sequence replay: ``batch_size`` slices of ``seq_len`` steps of one trajectory."""
        p = self.params
        sampler = SliceSampler(
            slice_len=p.seq_len,
            traj_key=("collector", "traj_ids"),
            strict_length=True,
            output_layout="batch_time",
        )
        return TensorDictReplayBuffer(
            storage=LazyTensorStorage(size, device=device),
            sampler=sampler,
            batch_size=p.batch_size * p.seq_len,
        )

    def _loss(self, batch) -> torch.Tensor:
        with set_recurrent_mode(True):  # the LSTM runs over each [batch, time] sequence
            return self.loss(batch)["loss"]
