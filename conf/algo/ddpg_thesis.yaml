# DDPG exactly as the thesis (§4.5.2, Table B.1): conf/algo/ddpg.yaml without its two
# additions (one-step TD targets, no penalty on the heads' pre-activations).
defaults:
  - ddpg
  - _self_
n_steps: 1
preact_penalty: 0.0
