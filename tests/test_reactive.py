"""The reactive agent with map input: the map crop in the observation and DDPG's CNN."""

from __future__ import annotations

import pytest
import torch
from conftest import run_app
from hydra import compose, initialize_config_dir

from mapexplore.agents.ddpg import ActorNet, CriticNet, DDPGAgent, DDPGParams
from mapexplore.envs.arrays import StepArrays
from mapexplore.envs.factory import find_transform, make_env
from mapexplore.envs.features import Features
from mapexplore.errors import ConfigError

from conftest import ROOT  # isort: skip

CROP = ("features.parts=[lidar,pose,local_map]", "features.local_map_size=16",
        "features.local_map_stride=2", "budget=smoke")  # fmt: skip


def cfg(*overrides):
    with initialize_config_dir(config_dir=str(ROOT / "conf"), version_base="1.3"):
        return compose("config", overrides=list(overrides))


def test_the_map_crop_ends_the_observation_row_by_row():
    env = make_env(cfg(*CROP), num_envs=2)
    td = env.reset()
    obs, crop = td["observation"], td["local_map"]
    assert crop.shape == (2, 8, 8)
    assert obs.shape[-1] == 80 + 3 + 64
    assert torch.equal(obs[:, -64:], crop.reshape(2, 64))
    features = find_transform(env, Features)
    parts = features.split(obs)
    assert list(parts) == ["lidar", "pose", "local_map_flat"]  # sorted, the crop last
    assert torch.equal(parts["local_map_flat"], crop.reshape(2, 64))
    lidar = next(p for p in features.parts if p.out_key == "lidar")
    expected = torch.from_numpy(lidar.compute(StepArrays(td, 2), None))
    assert torch.equal(parts["lidar"], expected)  # the other parts keep their order


def test_a_map_part_without_a_crop_is_one_line(tmp_path):
    proc = run_app("features.parts=[lidar,local_map]", "budget=smoke",
                   f"hydra.run.dir={tmp_path / 'run'}")  # fmt: skip
    text = proc.stderr + proc.stdout
    assert proc.returncode == 2 and "Traceback" not in text
    assert "features.local_map_size is 0" in text


def test_the_cnn_reads_the_crop():
    """With ``map_side`` the actor's and critic's outputs move when only the crop moves."""
    torch.manual_seed(0)
    low, high = -torch.ones(2), torch.ones(2)
    actor = ActorNet(90 + 64, low, high, hidden=32, map_side=8).eval()
    critic = CriticNet(90 + 64, hidden=32, map_side=8).eval()
    a, b = torch.rand(4, 154), torch.rand(4, 154)
    b[:, :90] = a[:, :90]
    assert not torch.allclose(actor(a), actor(b))
    act = torch.zeros(4, 2)
    assert not torch.allclose(critic(a, act), critic(b, act))
    plain = ActorNet(154, low, high, hidden=32).eval()
    assert sum(p.numel() for p in plain.parameters()) != sum(p.numel() for p in actor.parameters())


def test_a_map_side_without_a_crop_in_the_observation_is_one_line(tmp_path):
    env = make_env(cfg("budget=smoke"))
    with pytest.raises(ConfigError, match="map crop at the end of the observation"):
        DDPGAgent(87, env.action_spec, DDPGParams(map_side=32), torch.device("cpu"))
    proc = run_app("algo.map_side=32", "budget=smoke", f"hydra.run.dir={tmp_path / 'run'}")
    text = proc.stderr + proc.stdout
    assert proc.returncode == 2 and "Traceback" not in text, text[-2000:]
    assert "algo.map_side=32 needs a 32x32 map crop" in text


def test_the_reactive_study_trains_on_generated_plans(tmp_path):
    out = tmp_path / "run"
    proc = run_app("+experiment=reactive", "budget=smoke", "seed=0", "threads=1",
                   f"hydra.run.dir={out}")  # fmt: skip
    assert proc.returncode == 0, proc.stderr[-3000:]
    rows = (out / "episodes.csv").read_text().splitlines()
    assert any(",rooms-val-" in r for r in rows)
    # its checkpoint is tested with the features it was trained on, none given here
    test = tmp_path / "test"
    proc = run_app("mode=eval", f"checkpoint={out / 'latest.pt'}", "env.floorplan=maze",
                   "threads=1", f"hydra.run.dir={test}")  # fmt: skip
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert "features of the checkpoint" in proc.stderr + proc.stdout
    assert (test / "episodes.csv").read_text().count(",maze,") >= 1
