from __future__ import annotations

import numpy as np
import pytest
import torch
from torchrl.envs.utils import check_env_specs

from mapexplore.envs.explore import ExploreEnv, SimParams
from mapexplore.envs.factory import ConfigError, make_base_env, make_sim_params
from mapexplore.envs.transforms import COMPLETENESS, ENTROPY, SLAM_MAP, SLAM_POSE
from mapexplore.sensors.lidar import LidarParams
from mapexplore.slam.mappers import OdometryMapper


@pytest.mark.parametrize("num_envs", [None, 3])
def test_check_env_specs(maze, num_envs):
    env = make_base_env(maze, num_envs=num_envs, emit_map=True)
    check_env_specs(env, seed=0)
    td = env.reset()
    assert set(td.keys()) >= {
        "scan",
        "odom_pose",
        "true_pose",
        "contact",
        SLAM_POSE,
        COMPLETENESS,
        ENTROPY,
        SLAM_MAP,
    }
    assert td[SLAM_MAP].shape[-2:] == maze.grid.shape


def test_base_env_specs_without_mapping(maze):
    check_env_specs(ExploreEnv(maze, num_envs=2), seed=0)


def _noisy() -> SimParams:
    return SimParams(lidar=LidarParams(noise_std=0.01))


def _rollout(env, seed, steps=40):
    env.set_seed(seed)
    g = torch.Generator().manual_seed(seed)
    td = env.reset()
    out = []
    for _ in range(steps):
        lo, hi = env.action_spec.space.low, env.action_spec.space.high
        td["action"] = lo + (hi - lo) * torch.rand(lo.shape, generator=g)
        td = env.step(td)
        out.append(td["next"].select("scan", "odom_pose", "true_pose", COMPLETENESS).clone())
        td = td["next"]
    return torch.stack(out)


def test_same_seed_same_rollout(maze):
    a = _rollout(make_base_env(maze, sim=_noisy(), start="uniform"), seed=7)
    b = _rollout(make_base_env(maze, sim=_noisy(), start="uniform"), seed=7)
    c = _rollout(make_base_env(maze, sim=_noisy(), start="uniform"), seed=8)
    assert (a == b).all()
    assert not torch.equal(a["scan"], c["scan"])


def test_partial_reset_touches_only_flagged_robots(maze):
    env = make_base_env(maze, num_envs=2, start="entrance")
    td = env.reset()
    for _ in range(15):
        td["action"] = torch.tensor([[0.22, 0.5], [0.22, -0.5]])
        td = env.step(td)["next"]
    before = td.clone()
    td["_reset"] = torch.tensor([[False], [True]])
    td = env.reset(td)
    assert torch.equal(td["true_pose"][0], before["true_pose"][0])
    assert torch.equal(td[COMPLETENESS][0], before[COMPLETENESS][0])
    assert torch.allclose(td["true_pose"][1], torch.tensor([1.0, 1.2, 0.0]))
    assert td[COMPLETENESS][1] < before[COMPLETENESS][1]


def test_start_modes(maze):
    env = ExploreEnv(maze, num_envs=4, start="all")
    td = env.reset()
    names = env.start_names
    assert names == [s.name for s in maze.starts]
    assert torch.allclose(td["true_pose"][2, :2], torch.tensor([3.0, 1.2]))
    env = ExploreEnv(maze, num_envs=8, start="random", seed=1)
    td = env.reset()
    xy = td["true_pose"][:, :2].numpy()
    assert len(np.unique(xy.round(3), axis=0)) == 8
    with pytest.raises(Exception, match="no start named 'kitchen'"):
        ExploreEnv(maze, start="kitchen")


def test_odometry_mapper_drifts_from_truth(maze):
    env = make_base_env(maze, mapper=OdometryMapper, start="entrance")
    td = env.reset()
    for k in range(60):
        td["action"] = torch.tensor([0.15, 0.8 if (k // 15) % 2 else -0.8])
        td = env.step(td)["next"]
    assert torch.equal(td[SLAM_POSE], td["odom_pose"])
    assert not torch.equal(td["odom_pose"], td["true_pose"])


def test_sim_params_reject_unknown_key():
    with pytest.raises(ConfigError, match=r"unknown key env\.robot\.radus; allowed keys: radius"):
        make_sim_params({"robot": {"radus": 0.1}})
    with pytest.raises(ConfigError, match=r"bad value in env\.lidar.*min_range < max_range"):
        make_sim_params({"lidar": {"min_range": 20.0}})


def test_local_map_crop(maze):
    from mapexplore.envs.transforms import LOCAL_MAP

    env = make_base_env(maze, start="entrance", local_map_size=40, local_map_stride=2, num_envs=2)
    check_env_specs(env, seed=0)
    crop = env.reset()[LOCAL_MAP]
    assert crop.shape == (2, 20, 20)
    assert crop.min() >= 0 and crop.max() <= 1
    # centred on the robot in the start room: the centre is known free space
    assert crop[0, 9:11, 9:11].max() == 0.0
    with pytest.raises(ValueError, match="multiple of local_map_stride"):
        make_base_env(maze, local_map_size=41, local_map_stride=2)
