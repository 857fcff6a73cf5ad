# DDPG (thesis §4.5.2, Table B.1).
# Two additions to the thesis's DDPG, without which it does not leave maze's start room in a
# 20k-frame run (it settles into turning on the spot with both heads saturated; the thesis
# needed 176k steps). algo=ddpg_thesis sets both back to the thesis's values.
# Every parameter, its default and meaning: mapexplore/agents/ddpg.py (DDPGParams).
defaults:
  - ddpg_schema
  - _self_
