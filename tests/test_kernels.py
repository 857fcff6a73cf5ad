"""The compiled loops of the training env's step give the numpy formulas' values bit for bit,
and curiosity's shortcut (a robot near the position it last added is not novel) decides as
the full search over its memory does."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch
from tensordict import TensorDict

from mapexplore.envs.kernels import add_step, compose_reward, episode_row
from mapexplore.rewards import Curiosity


def _compose_numpy(values, fired, terminal, exclusive):
    """Thesis eq. 4.1 as numpy operations, term by term (the reference)."""
    n, k = values.shape
    paid = [values[:, j].copy() for j in range(k)]
    if exclusive:
        taken = np.zeros(n, dtype=bool)
        for j in range(k):
            if terminal[j]:
                now = fired[:, j] & ~taken
                paid[j] = np.where(now, paid[j], 0.0)
                taken |= now
        for j in range(k):
            if not terminal[j]:
                paid[j] = np.where(taken, 0.0, paid[j])
    block = np.empty((n, 1 + k), np.float32)
    block[:, 0] = sum(paid) if paid else np.zeros(n)
    for j, v in enumerate(paid):
        block[:, 1 + j] = v
    return block


@pytest.mark.parametrize("exclusive", [True, False])
@pytest.mark.parametrize("n", [1, 7, 64])
def test_compose_reward_equals_the_numpy_composition(exclusive, n):
    rng = np.random.default_rng(n)
    terminal = np.array([True, True, False, False, False])
    for _ in range(20):
        values = rng.normal(0, 50, (n, 5)) * (rng.random((n, 5)) < 0.7)
        fired = rng.random((n, 5)) < 0.3
        block = np.empty((n, 6), np.float32)
        compose_reward(values.copy(), fired, terminal, exclusive, block)
        np.testing.assert_array_equal(block, _compose_numpy(values, fired, terminal, exclusive))
    # a step that completes the map pays that alone, before the crash penalty
    values = np.array([[200.0, -1.0, 3.5, 0.0, 0.0]])
    block = np.empty((1, 6), np.float32)
    compose_reward(values, np.array([[True, True, False, False, False]]), terminal, True, block)
    assert block.tolist() == [[200.0, 200.0, 0.0, 0.0, 0.0, 0.0]]


@pytest.mark.parametrize("n", [1, 16])
def test_add_step_equals_the_numpy_totals(n):
    rng = np.random.default_rng(3)
    totals, ref = np.zeros((n, 8)), np.zeros((n, 8))
    n_eff_min, ref_min = np.ones(n), np.ones(n)
    true = rng.uniform(-10, 10, (n, 3)).astype(np.float32)
    for _ in range(50):
        paid = rng.normal(0, 5, (n, 4)).astype(np.float32)
        crash = rng.random((n, 1)) < 0.2
        step = rng.normal(0, 0.03, (n, 3)).astype(np.float32)
        now = (true + step).astype(np.float32)
        slam = (now + rng.normal(0, 0.1, (n, 3))).astype(np.float32)
        n_eff = rng.uniform(0, 1, (n, 1)).astype(np.float32)
        add_step(totals, n_eff_min, paid, crash, true, now, slam, n_eff)
        ref[:, 0] += paid[:, 0]
        ref[:, 1] += crash[:, 0]
        moved = now[:, :2] - true[:, :2]
        ref[:, 2] += np.hypot(moved[:, 0], moved[:, 1])
        ref[:, 3] += 1.0
        err = slam[:, :2] - now[:, :2]
        ref[:, 4] += np.hypot(err[:, 0], err[:, 1])
        ref[:, 5:] += paid[:, 1:]
        np.minimum(ref_min, n_eff[:, 0], out=ref_min)
        true = now
    np.testing.assert_array_equal(totals, ref)
    np.testing.assert_array_equal(n_eff_min, ref_min)


@pytest.mark.parametrize("n", [1, 16])
def test_episode_row_equals_the_numpy_columns(n):
    rng = np.random.default_rng(n)
    for terms in (0, 3):
        totals = rng.normal(0, 30, (n, 5 + terms))
        totals[:, 3] = rng.integers(0, 1000, n)  # actions, 0 at a reset
        n_eff = rng.uniform(0, 100, n)
        completeness = rng.uniform(0, 1, (n, 1)).astype(np.float32)
        success = rng.random((n, 1)) < 0.5
        out = np.empty((n, 8 + terms), np.float32)
        episode_row(out, completeness, success, totals, n_eff)
        ref = np.empty_like(out)
        ref[:, 0:1] = completeness
        ref[:, 1:2] = success
        ref[:, 2:6] = totals[:, 0:4]
        actions = ref[:, 5:6]
        ref[:, 6:7] = totals[:, 4:5].astype(np.float32) / np.maximum(actions, np.float32(1.0))
        ref[:, 7] = n_eff
        ref[:, 8:] = totals[:, 5:]
        np.testing.assert_array_equal(out, ref)


def _novelty_by_search(memory, x, y, k, alpha):
    """Algorithm 1 as written: search all of M (the reference)."""
    d = [math.hypot(x - px, y - py) for px, py in memory]
    if min(d) > k:
        memory.append((x, y))
        return alpha * sum(d) / len(memory)
    return 0.0


def test_curiosity_shortcut_decides_as_the_full_search():
    n, k, alpha = 6, 0.8, 10.0
    rng = np.random.default_rng(0)
    pose = rng.uniform(-3, 3, (n, 3))
    cur = Curiosity(k=k, alpha=alpha, wall_margin=0.3)

    def td(p, nearest):
        scan = torch.full((n, 720), 5.0)
        scan[:, 0] = torch.as_tensor(nearest, dtype=torch.float32)
        return TensorDict(
            {"slam_pose": torch.as_tensor(p, dtype=torch.float32), "scan": scan}, batch_size=[n]
        )

    start = td(pose, np.full(n, 5.0))
    cur.reset(np.arange(n), start, n)
    memory = [list(m) for m in cur.memory]
    heading = rng.uniform(-math.pi, math.pi, n)
    novel = 0
    for _ in range(600):  # random walks that leave, come back and cross their own paths
        heading += rng.normal(0, 0.6, n)
        pose[:, 0] += 0.1 * np.cos(heading)
        pose[:, 1] += 0.1 * np.sin(heading)
        np.clip(pose, -3, 3, out=pose)
        nearest = np.where(rng.random(n) < 0.1, 0.25, 5.0)
        step = td(pose, nearest)
        got = cur(start, step, n)
        p32 = step["slam_pose"].numpy().astype(np.float64)
        for i in range(n):
            want = 0.0
            if nearest[i] >= 0.3:
                want = _novelty_by_search(memory[i], p32[i, 0], p32[i, 1], k, alpha)
            assert got[i] == want
            novel += want > 0
    assert cur.memory == memory
    assert novel > 30  # the walks found new places often enough for the test to mean something


@pytest.mark.parametrize("parts", [None, ["pose", "lidar"], ["steps_remaining", "prev_action"]])
def test_observation_in_one_call_equals_the_parts_one_by_one(parts):
    from conftest import ROOT
    from hydra import compose, initialize_config_dir

    from mapexplore.envs.arrays import StepArrays
    from mapexplore.envs.factory import find_transform, make_env
    from mapexplore.envs.step import EpisodeStep

    overrides = ["env.floorplan=maze"] + ([f"features.parts=[{','.join(parts)}]"] if parts else [])
    with initialize_config_dir(config_dir=str(ROOT / "conf"), version_base="1.3"):
        cfg = compose("config", overrides=overrides)
    env = make_env(cfg, num_envs=3, seed=0)
    features = find_transform(env, EpisodeStep).features
    assert features._at is not None  # every part of these has a compiled form
    td = env.reset()
    for _ in range(30):
        td = env.rand_step(td)
        prev, nxt = StepArrays(td, 3), StepArrays(td["next"], 3)
        want = features.values(nxt, prev)["observation"]
        got = features.step_values(nxt, prev)["observation"]
        np.testing.assert_array_equal(got, want)
        assert np.abs(want).max() > 0
        td = td["next"].clone()
