# DRQN: DQN with an LSTM on the same six discrete actions, trained on sequences.
name: drqn
hidden: 512
lstm_hidden: 256
lr: 1.0e-4
tau: 1.0e-3
gamma: 0.99
batch_size: 16        # sequences per update
seq_len: 8            # steps per sequence
buffer_size: 1000000
eps_init: 1.0
eps_end: 0.05
eps_annealing_steps: ${oc.select:budget.exploration_frames,100000}  # half of budget=short; 100k at budget=thesis (and for a budget without the key)
linear_k: 0.22
angular_k: 1.4
