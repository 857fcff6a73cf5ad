# DDPG (thesis §4.5.2, Table B.1).
name: ddpg
hidden: 512
actor_lr: 1.0e-3
critic_lr: 1.0e-4
tau: 1.0e-3
gamma: 0.99
batch_size: 64
buffer_size: 1000000
ema_decay: 0.999
ou_theta: 0.15
ou_sigma: 0.2
ou_annealing_steps: 100000
reverse: false          # allow negative linear speed (thesis §5.5.1, fix 1)
min_linear: 0.1         # m/s: the thesis's slowest forward speed (ignored with reverse)
# Two additions to the thesis's DDPG, without which it does not leave maze's start room in a
# 20k-frame run (it settles into turning on the spot with both heads saturated; the thesis
# needed 176k steps). algo=ddpg_thesis sets both back to the thesis's values.
n_steps: 5              # TD target over 5 steps (TorchRL MultiStep; thesis: 1)
preact_penalty: 1.0e-3  # weight of mean(z^2) on the actor heads' inputs, against saturation (thesis: 0)
