from __future__ import annotations

import math

import numpy as np
import pytest
import torch
from conftest import ROOT, run_app
from hydra import compose, initialize_config_dir
from tensordict import TensorDict
from torchrl.envs.utils import check_env_specs

from mapexplore.envs.episode import episode_values
from mapexplore.envs.factory import ConfigError, find_transform, make_env, reward_terms
from mapexplore.rewards import (
    AreaGain,
    Curiosity,
    Idle,
    InformationGain,
    Reward,
    TimePenalty,
    term_share,
)

REWARDS = ["baseline", "oracle", "infogain", "curiosity"]


def _share(rows, env, name: str) -> torch.Tensor:
    """Term ``name``'s share of each step of ``rows``."""
    return term_share(rows["reward_terms"], name, reward_terms(env))


def cfg(*overrides):
    with initialize_config_dir(config_dir=str(ROOT / "conf"), version_base="1.3"):
        return compose("config", overrides=list(overrides))


def _td(x, y, nearest=1.0):
    scan = torch.full((1, 720), 5.0)
    scan[0, 0] = nearest
    return TensorDict({"slam_pose": torch.tensor([[x, y, 0.0]]), "scan": scan}, batch_size=[1])


def test_curiosity_by_hand():
    cur = Curiosity(k=1.0, alpha=2.0, wall_margin=0.3)
    cur.reset(np.array([0]), _td(0.0, 0.0), 1)  # memory = [(0, 0)]
    prev = _td(0, 0)
    seq = [
        ((0.5, 0.0), 1.0, 0.0),  # within k of (0, 0): not novel
        ((1.5, 0.0), 1.0, 2.0 * (1.5 + 0.0) / 2),  # novel; mean over M after appending
        ((3.0, 0.0), 0.2, 0.0),  # far, but next to a wall: never novel
        ((3.0, 0.0), 1.0, 2.0 * (3.0 + 1.5 + 0.0) / 3),
        ((3.0, 4.0), 1.0, 2.0 * (5.0 + math.hypot(1.5, 4.0) + 4.0 + 0.0) / 4),
    ]
    for (x, y), nearest, expected in seq:
        assert cur(prev, _td(x, y, nearest), 1)[0] == pytest.approx(expected)
    assert len(cur.memory[0]) == 4


def test_curiosity_adaptive_k():
    cur = Curiosity(k=10.0, adaptive_k=0.1)  # k_t = 0.1 * mean(scan) ≈ 0.5 m
    cur.reset(np.array([0]), _td(0, 0), 1)
    assert cur(_td(0, 0), _td(0.6, 0.0), 1)[0] > 0


def test_dense_terms_by_hand():
    prev = TensorDict(
        {"map_completeness": torch.tensor([[0.25]]), "map_entropy": torch.tensor([[100.0]])},
        batch_size=[1],
    )
    nxt = TensorDict(
        {"map_completeness": torch.tensor([[0.30]]), "map_entropy": torch.tensor([[90.0]])},
        batch_size=[1],
    )
    assert AreaGain(scale=100)(prev, nxt, 1)[0] == pytest.approx(5.0, abs=1e-4)
    assert InformationGain(zeta=0.5)(prev, nxt, 1)[0] == pytest.approx(5.0)
    assert TimePenalty(value=-0.01)(prev, nxt, 1)[0] == pytest.approx(-0.01)


def test_idle_by_hand():
    idle = Idle(value=-2.0, min_distance=0.01)
    prev = TensorDict({"slam_pose": torch.tensor([[1.0, 1.0, 0.0], [1.0, 1.0, 0.0]])}, [2])
    nxt = TensorDict({"slam_pose": torch.tensor([[1.006, 1.006, 3.0], [1.0, 1.03, 0.0]])}, [2])
    # 0.0085 m (a turn does not count) is idle; 0.03 m is not
    assert idle(prev, nxt, 2).tolist() == pytest.approx([-2.0, 0.0])
    with pytest.raises(ValueError, match="min_distance"):
        Idle(min_distance=0.0)


def _drive(env, steps, action=(0.2, 0.6)):
    td = env.reset()
    first = td.clone()
    rows = []
    for _ in range(steps):
        td["action"] = torch.tensor(action)
        td = env.step(td)
        rows.append(td["next"].clone())
        if td["next", "done"].any():
            break
        td = td["next"]
    return first, torch.stack(rows)


def test_oracle_and_infogain_terms_telescope():
    c = cfg(
        "reward=oracle",
        "+reward.terms.information_gain._target_=mapexplore.rewards.InformationGain",
        "reward.exclusive=false",
    )
    env = make_env(c)
    first, rows = _drive(env, 60)
    gain = _share(rows, env, "area_gain").sum().item()
    total = 100 * (rows["map_completeness"][-1] - first["map_completeness"]).item()
    assert gain == pytest.approx(total, rel=1e-4)
    info = _share(rows, env, "information_gain").sum().item()
    drop = 0.005 * (first["map_entropy"] - rows["map_entropy"][-1]).item()
    assert info == pytest.approx(drop, rel=1e-3)


def test_time_penalty_every_step():
    c = cfg(
        "reward=baseline",
        "+reward.terms.time={_target_:mapexplore.rewards.TimePenalty,value:-0.5,weight:0.1}",
    )
    env = make_env(c)
    _, rows = _drive(env, 10, action=(0.0, 1.0))
    assert torch.allclose(_share(rows, env, "time"), torch.full((10, 1), -0.05))


def test_term_added_by_name_from_the_command_line():
    env = make_env(cfg("reward=curiosity", "+reward.terms.time_penalty.weight=0.01"))
    _, rows = _drive(env, 5, action=(0.0, 1.0))
    assert torch.allclose(_share(rows, env, "time_penalty"), torch.full((5, 1), -0.01))
    assert {"curiosity", "map_completed", "crashed"} <= set(reward_terms(env))
    assert rows["reward_terms"].shape == (5, len(reward_terms(env)))


def test_idle_charges_standing_and_turning_on_the_spot_not_driving():
    env = make_env(cfg("reward=baseline", "+reward.terms.idle.weight=0.1"))
    paid = {}
    for name, action in {"stand": (0.0, 0.0), "turn": (0.0, 2.84), "drive": (0.22, 0.0)}.items():
        _, rows = _drive(env, 6, action=action)
        assert not rows["crash"].any()
        paid[name] = _share(rows, env, "idle")[:, 0].tolist()
    assert paid["stand"] == pytest.approx([-0.1] * 6)
    assert paid["turn"] == pytest.approx([-0.1] * 6)
    assert paid["drive"] == pytest.approx([0.0] * 6)


def test_bad_idle_distance_is_a_config_error_in_the_app(tmp_path):
    bad = run_app(
        "mode=rollout",
        "budget=smoke",
        f"hydra.run.dir={tmp_path}",
        "+reward.terms.idle.weight=0.1",
        "+reward.terms.idle.min_distance=0",
    )
    assert bad.returncode != 0
    assert "reward.terms.idle.min_distance must be > 0, got 0" in bad.stderr + bad.stdout
    assert "Traceback" not in bad.stderr + bad.stdout


def test_terminal_bonus_fires_once_and_ends_episode():
    c = cfg("reward=oracle", "env.start=centre", "episode.completeness_threshold=0.385")
    env = make_env(c)
    first, rows = _drive(env, 400)
    assert first["map_completeness"].item() < 0.385 and len(rows) < 400
    fired = _share(rows, env, "map_completed") != 0
    assert fired.sum() == 1 and fired[-1].all()
    assert rows["terminated"][-1].all() and rows["success"][-1].all()
    assert rows["reward"][-1].item() == pytest.approx(200.0)  # exclusive: only the bonus
    assert _share(rows, env, "area_gain")[-1].item() == 0.0


def test_crashes_counted_per_step_not_terminal():
    env = make_env(cfg("reward=oracle", "env.start=entrance"))
    _, rows = _drive(env, 40, action=(0.22, 0.0))  # straight into the start room's wall
    crash = rows["crash"].squeeze(-1)
    assert crash.sum() >= 20
    assert not rows["done"].any()
    paid = _share(rows, env, "crashed").squeeze(-1)
    assert torch.all(paid[crash] == -1.0) and torch.all(paid[~crash] == 0.0)
    assert torch.all(_share(rows, env, "area_gain").squeeze(-1)[crash] == 0.0)


@pytest.mark.parametrize("reward", REWARDS)
@pytest.mark.parametrize("num_envs", [None, 2])
def test_reward_configs_pass_env_specs(reward, num_envs):
    env = make_env(cfg(f"reward={reward}"), num_envs=num_envs)
    check_env_specs(env, seed=0)
    assert env.observation_spec["observation"].shape[-1] == 80 + 3 + 2 + 1 + 1


def test_observation_parts_are_one_override():
    env = make_env(cfg("features.parts=[lidar,prev_action]", "features.lidar_beams=40"))
    assert env.reset()["observation"].shape == (42,)


def test_bad_configs_name_the_key():
    with pytest.raises(ConfigError, match=r"reward: reward\.terms\.curiosity\.k must be > 0"):
        make_env(cfg("reward=curiosity", "reward.terms.curiosity.k=-1"))
    from mapexplore.config.schema import validate

    with pytest.raises(ConfigError, match=r"completeness_threshold=1.5: must be in \(0.0, 1.0\]"):
        validate(cfg("episode.completeness_threshold=1.5"))
    with pytest.raises(ConfigError, match="unknown part 'sonar'; allowed: lidar, pose"):
        make_env(cfg("features.parts=[lidar,sonar]"))
    with pytest.raises(ConfigError, match=r"reward: .*NoSuchTerm"):
        make_env(cfg("+reward.terms.bogus._target_=mapexplore.rewards.NoSuchTerm"))
    with pytest.raises(
        ConfigError,
        match=r"unknown reward term reward\.terms\.bogus; known "
        r"terms: map_completed, crashed, area_gain",
    ):
        make_env(cfg("+reward.terms.bogus.weight=1"))
    with pytest.raises(ConfigError, match=r"reward\.terms\.time_penalty: .*unexpected keyword"):
        make_env(cfg("+reward.terms.time_penalty.wieght=1"))


def test_episode_metrics_add_up():
    env = make_env(cfg("reward=oracle", "env.start=entrance", "episode.max_steps=30"))
    first, rows = _drive(env, 40, action=(0.22, 0.3))
    assert len(rows) == 30 and rows["truncated"][-1].all()  # T = 30 truncates
    ep = episode_values(rows["episode"][-1], reward_terms(env))
    assert ep["actions"] == 30
    assert ep["reward"] == pytest.approx(rows["reward"].sum().item(), abs=1e-4)
    for term in ("area_gain", "crashed", "map_completed"):
        paid = _share(rows, env, term).sum().item()
        assert ep[f"reward_{term}"] == pytest.approx(paid, abs=1e-4)
    assert ep["crash_steps"] == rows["crash"].sum().item()
    poses = torch.cat([first["true_pose"][None], rows["true_pose"]])[:, :2]
    length = (poses[1:] - poses[:-1]).norm(dim=-1).sum().item()
    assert ep["trajectory_length_m"] == pytest.approx(length, rel=1e-4)
    assert ep["map_completeness"] == rows["map_completeness"][-1].item()


def test_train_and_eval_envs_match():
    from mapexplore.envs.factory import make_envs

    train, evaluate = make_envs(cfg("reward=infogain", "env.num_envs=2"), seed=1)
    assert train.batch_size == (2,) and evaluate.batch_size == ()
    assert [type(t) for t in train.transform] == [type(t) for t in evaluate.transform]
    assert (
        train.observation_spec["observation"].shape[-1]
        == (evaluate.observation_spec["observation"].shape[-1])
    )


@pytest.mark.parametrize(("plan", "k"), [("maze", 0.8), ("apartment", 1.8), ("apartment2", 1.8)])
def test_curiosity_k_follows_the_plan_as_in_the_thesis(plan, k):
    env = make_env(cfg("reward=curiosity", f"env.floorplan={plan}"))
    assert find_transform(env, Reward).terms["curiosity"].k == k
    env = make_env(cfg("reward=curiosity", f"env.floorplan={plan}", "reward.terms.curiosity.k=1.1"))
    assert find_transform(env, Reward).terms["curiosity"].k == 1.1
