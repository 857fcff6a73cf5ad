"""The training env's one pass after mapping (EpisodeStep) writes what the transforms it
fuses write one after the other: every key, value, dtype and spec."""

from __future__ import annotations

import pytest
import torch
from conftest import ROOT
from hydra import compose, initialize_config_dir
from torchrl.envs import StepCounter
from torchrl.envs.utils import check_env_specs

from mapexplore.envs.factory import find_transform, make_env, reward_terms
from mapexplore.envs.step import EpisodeStep
from mapexplore.rewards import Reward, term_share


def _cfg(reward: str, threshold: float):
    overrides = [
        f"reward={reward}",
        "env.floorplan=maze",
        "episode.max_steps=60",
        f"episode.completeness_threshold={threshold}",
        "+reward.terms.idle.weight=0.5",
        "+reward.terms.time_penalty.weight=0.01",
    ]
    with initialize_config_dir(config_dir=str(ROOT / "conf"), version_base="1.3"):
        return compose("config", overrides=overrides)


def _chained(cfg, num_envs, seed):
    """The same env with the fused pass taken apart into its transforms, one after another."""
    env = make_env(cfg, num_envs=num_envs, seed=seed)
    fused = env.transform[-1]
    assert isinstance(fused, EpisodeStep)
    del env.transform[-1]
    env.append_transform(StepCounter(max_steps=fused.max_steps))
    for part in fused.components:
        env.append_transform(part)
    return env


def _rollout(env, steps: int) -> list:
    g = torch.Generator().manual_seed(0)
    lo, hi = env.action_spec.space.low, env.action_spec.space.high
    td, rows = env.reset(), []
    for _ in range(steps):
        td["action"] = lo + (hi - lo) * torch.rand(lo.shape, generator=g)
        stepped, td = env.step_and_maybe_reset(td)
        rows.append(stepped.clone())
    return rows


# threshold 0.29 ends episodes at C within 60 steps of maze; 0.45 never does, and robots crash
@pytest.mark.parametrize(
    "reward,threshold", [("curiosity", 0.29), ("oracle", 0.45), ("infogain", 0.45)]
)
@pytest.mark.parametrize("num_envs", [None, 4])
def test_fused_pass_equals_the_transforms_one_after_another(reward, threshold, num_envs):
    cfg = _cfg(reward, threshold)
    fused, chained = make_env(cfg, num_envs=num_envs, seed=3), _chained(cfg, num_envs, seed=3)
    assert fused.full_observation_spec == chained.full_observation_spec
    assert fused.full_done_spec == chained.full_done_spec
    assert fused.full_state_spec == chained.full_state_spec
    a, b = torch.stack(_rollout(fused, 200)), torch.stack(_rollout(chained, 200))
    assert set(a.keys(True, True)) == set(b.keys(True, True))
    for key in a.keys(True, True):
        assert a[key].dtype == b[key].dtype, key
        assert torch.equal(a[key], b[key]), key
    # the rollout covered what it is meant to: episodes ended, by success or by the limit
    assert a["next", "done"].sum() >= 2
    if threshold < 0.3:
        completed = term_share(a["next", "reward_terms"], "map_completed", reward_terms(fused))
        assert a["next", "success"].any() and completed.any()
    else:
        assert a["next", "truncated"].any() and a["next", "crash"].any()


def test_fused_env_passes_torchrl_spec_checks_and_finds_its_parts():
    env = make_env(_cfg("curiosity", 0.93), num_envs=2)
    check_env_specs(env)
    assert find_transform(env, Reward).terms["curiosity"].k == pytest.approx(0.8)
    assert find_transform(env, EpisodeStep).max_steps == 60


def test_chain_steps_as_compose_does_with_an_inverse_transform_appended():
    from torchrl.envs import Compose

    from mapexplore.agents.ddpg import UnitActions
    from mapexplore.envs.step import Chain

    cfg = _cfg("curiosity", 0.29)
    envs = [make_env(cfg, num_envs=3, seed=5) for _ in range(2)]
    plain = envs[1]
    parts = list(plain.transform)
    for t in parts:
        t.reset_parent()
    plain.transform = Compose(*parts)
    for env in envs:
        env.append_transform(
            UnitActions(loc=torch.tensor([0.1, 0.0]), scale=torch.tensor([0.1, 1.0]))
        )
    assert type(envs[0].transform) is Chain and type(plain.transform) is Compose
    assert [type(t) for t in envs[0].transform] == [type(t) for t in plain.transform]
    a, b = (torch.stack(_rollout(env, 120)) for env in envs)
    assert set(a.keys(True, True)) == set(b.keys(True, True))
    for key in a.keys(True, True):
        assert torch.equal(a[key], b[key]), key
    assert a["next", "done"].sum() >= 1
    # the inverse pass ran: the base env got the actions scaled to [0, 0.2] x [-1, 1]
    env, seen = envs[0], []
    inner = env.base_env._step
    env.base_env._step = lambda td: (seen.append(td["action"].clone()), inner(td))[1]
    td = env.reset()
    td["action"] = torch.tensor([[-1.0, -1.0], [1.0, 0.5], [0.0, 0.0]])
    env.step(td)
    expected = torch.tensor([[0.0, -1.0], [0.2, 0.5], [0.1, 0.0]])
    assert torch.allclose(seen[0], expected)
