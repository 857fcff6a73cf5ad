# DQN on six discrete actions: linear {0, linear_k} x angular {-angular_k, 0, angular_k}.
name: dqn
hidden: 512
layers: 3
lr: 1.0e-4
tau: 1.0e-3
gamma: 0.99
batch_size: 64
buffer_size: 1000000
eps_init: 1.0
eps_end: 0.05
eps_annealing_steps: ${oc.select:budget.exploration_frames,100000}  # half of budget=short; 100k at budget=thesis (and for a budget without the key)
linear_k: 0.22
angular_k: 1.4
