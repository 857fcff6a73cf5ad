"""The run core: resume and rerun never lose or mix data; bad values are one clear line."""

from __future__ import annotations

import ast
import csv
import errno
import json
import subprocess
import sys
from pathlib import Path

import pytest
from conftest import ROOT, run_app, write_pgm, write_plan

SMOKE = ("mode=train", "budget=smoke", "device=cpu", "threads=1")


def _rows(out: Path) -> list[dict]:
    with open(out / "episodes.csv") as f:
        return [{k: v for k, v in r.items() if k != "wall_time_s"} for r in csv.DictReader(f)]


def _app(out: Path, *args: str):
    return run_app(*SMOKE, f"hydra.run.dir={out}", *args, timeout=600)


def _ok(proc) -> None:
    assert proc.returncode == 0, proc.stderr[-3000:]


def _refused(proc, *phrases: str) -> str:
    text = proc.stderr + proc.stdout
    assert proc.returncode == 2, text[-3000:]
    assert "Traceback" not in text, text[-3000:]
    for phrase in phrases:
        assert phrase in text, (phrase, text[-2000:])
    return text


@pytest.fixture(scope="module")
def whole(tmp_path_factory):
    """An uninterrupted run of the budget the kill tests use."""
    out = tmp_path_factory.mktemp("whole") / "run"
    _ok(_app(out, *LONG))
    return out


LONG = ("budget.frames=1200", "budget.eval_every=200", "resume=true")


def _killed_at(out: Path, frames: int):
    """Run ``LONG`` into ``out``, killed (SIGKILL) right after its checkpoint at ``frames``;
    then resume it."""
    import os

    env = {**os.environ, "MAPEXPLORE_KILL_AFTER_CHECKPOINT": str(frames)}
    killed = run_app(*SMOKE, f"hydra.run.dir={out}", *LONG, env=env)
    assert killed.returncode == -9, killed.stderr[-2000:]
    assert (out / "latest.pt").is_file() and not (out / "summary.json").is_file()
    done = _app(out, *LONG)
    _ok(done)
    assert f"at frame {frames}" in done.stderr + done.stdout
    return out


def _scalar_steps(run: Path) -> dict[str, list[str]]:
    return {
        str(p.relative_to(run)): [line.split(",")[0] for line in p.read_text().split()]
        for p in (run / "logs").glob("**/scalars/**/*.csv")
    }


def test_a_run_killed_between_episodes_resumes_to_the_rows_of_a_run_never_killed(tmp_path, whole):
    """At 400 frames every robot has just ended an episode (T = 100, four robots): the
    resumed run writes exactly the rows, summary counts, losses and scalars of the run that
    was never killed."""
    out = _killed_at(tmp_path / "run", 400)
    assert _rows(out) == _rows(whole)
    mine, theirs = (json.loads((d / "summary.json").read_text()) for d in (out, whole))
    assert mine["train_episodes"] == theirs["train_episodes"] > 0
    assert mine["final_losses"] and mine["final_losses"] == theirs["final_losses"]
    assert _scalar_steps(out) == _scalar_steps(whole)


def test_a_run_killed_mid_episode_goes_on_with_its_episodes(tmp_path, whole):
    """At 200 frames the robots are mid-episode: they go on from where they were (pymunk
    does not pickle its contact cache, so the physics after the checkpoint can differ by
    millimetres), and no row is lost or doubled."""
    out = _killed_at(tmp_path / "run", 200)
    rows, ref = _rows(out), _rows(whole)
    before = [r for r in ref if int(r["env_steps"]) <= 200]
    assert rows[: len(before)] == before  # what came before the checkpoint stays
    for phase in ("train", "eval"):  # continuous, unique, as many as the uninterrupted run
        mine = [int(r["episode"]) for r in rows if r["phase"] == phase]
        assert (
            mine
            == list(range(len(mine)))
            == [int(r["episode"]) for r in ref if r["phase"] == phase]
        )
    assert [r["env_steps"] for r in rows] == [r["env_steps"] for r in ref]
    mine, theirs = (json.loads((d / "summary.json").read_text()) for d in (out, whole))
    assert mine["train_episodes"] == theirs["train_episodes"] and mine["frames"] == theirs["frames"]
    steps = _scalar_steps(out)
    assert steps == _scalar_steps(whole)  # each step logged once, none lost


def test_a_checkpoint_of_other_code_goes_on_with_new_episodes(tmp_path, whole):
    """An env snapshot is only loaded by the code that pickled it: a checkpoint written by
    other code keeps its weights, replay and counters, and its robots start new episodes."""
    import os

    import torch

    out = tmp_path / "run"
    env = {**os.environ, "MAPEXPLORE_KILL_AFTER_CHECKPOINT": "200"}
    assert run_app(*SMOKE, f"hydra.run.dir={out}", *LONG, env=env).returncode == -9
    ckpt = torch.load(out / "latest.pt", weights_only=False)
    assert ckpt["code"] and ckpt["env_state"] is not None
    torch.save({**ckpt, "code": "other"}, out / "latest.pt")
    done = _app(out, *LONG)
    _ok(done)
    text = done.stderr + done.stdout
    assert "at frame 200" in text and "written by other mapexplore code" in text
    rows = _rows(out)
    before = [r for r in _rows(whole) if int(r["env_steps"]) <= 200]
    assert rows[: len(before)] == before
    train = [int(r["episode"]) for r in rows if r["phase"] == "train"]
    assert train == list(range(len(train))) and len(train) > len(before)
    summary = json.loads((out / "summary.json").read_text())
    assert summary["frames"] == json.loads((whole / "summary.json").read_text())["frames"]


def test_a_sweep_job_killed_after_its_first_checkpoint_ends_with_its_episodes(tmp_path, whole):
    sweep = tmp_path / "sweep"
    import os

    cmd = [sys.executable, "-m", "mapexplore", *SMOKE, *LONG, f"hydra.sweep.dir={sweep}", "-m"]
    env = {**os.environ, "MAPEXPLORE_KILL_AFTER_CHECKPOINT": "200"}
    killed = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, timeout=600, env=env)
    assert killed.returncode == -9 and list(sweep.glob("*/latest.pt")), killed.stderr[-2000:]
    rerun = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, timeout=600)
    assert rerun.returncode == 0, rerun.stderr[-3000:]
    with open(sweep / "sweep_index.csv") as f:
        index = list(csv.DictReader(f))
    uninterrupted = json.loads((whole / "summary.json").read_text())["train_episodes"]
    assert [r["status"] for r in index] == ["completed"]
    assert int(index[0]["train_episodes"]) == uninterrupted > 0


def test_resume_without_a_checkpoint_says_so_and_starts_clean(tmp_path):
    out = tmp_path / "run"
    out.mkdir()
    (out / "episodes.csv").write_text("phase,episode\ntrain,0\ntrain,1\n")  # killed early
    done = _app(out, "resume=true")
    _ok(done)
    assert "no checkpoint" in done.stderr + done.stdout
    fresh = tmp_path / "fresh"
    proc = _app(fresh)
    _ok(proc)
    assert _rows(out) == _rows(fresh)
    # what a user sees: the frames it was given, no torchrl notices, a short summary
    assert json.loads((fresh / "summary.json").read_text())["frames"] == 400
    assert "warn" not in proc.stderr.lower() and "[torchrl]" not in proc.stderr + proc.stdout
    assert "final test: completeness" in proc.stderr + proc.stdout
    assert "periodic tests (frame: completeness): 200:" in proc.stderr + proc.stdout
    from PIL import Image

    assert min(Image.open(fresh / "best_eval_map.png").size) >= 600  # readable


def test_a_directory_holding_a_run_is_refused_without_resume(tmp_path):
    out = tmp_path / "run"
    _ok(_app(out, "seed=3"))
    rows = _rows(out)
    _refused(_app(out, "seed=3"), "already holds a finished run", "resume=true")
    _refused(_app(out, "seed=7", "resume=true"), "another config", "seed: 7 here, 3 there")
    _refused(_app(out, "seed=3", "reward=oracle", "resume=true"), "another config", "reward.")
    assert _rows(out) == rows  # nothing was written by the refused runs
    again = _app(out, "seed=3", "resume=true")
    _ok(again)
    assert "already finished" in again.stderr + again.stdout and _rows(out) == rows


@pytest.fixture(scope="module")
def unfinished(tmp_path_factory):
    """A smoke run whose summary is gone: killed in its final test, so ``resume=true``
    loads its checkpoint."""
    out = tmp_path_factory.mktemp("unfinished") / "run"
    _ok(_app(out))
    (out / "summary.json").unlink()
    return out


def test_an_unfinished_run_is_named_so_when_refused(tmp_path, unfinished):
    import shutil

    out = tmp_path / "run"
    shutil.copytree(unfinished, out)
    _refused(_app(out), "already holds an unfinished run", "resume=true")
    assert not (out / "summary.json").exists()


@pytest.mark.parametrize("damage", ["truncated", "empty", "directory", "no_replay", "weights"])
def test_a_damaged_checkpoint_is_one_clear_message(tmp_path, unfinished, damage):
    import shutil

    out = tmp_path / "run"
    shutil.copytree(unfinished, out)
    ckpt = out / "latest.pt"
    if damage == "truncated":
        ckpt.write_bytes(ckpt.read_bytes()[:1000])
    elif damage == "empty":
        ckpt.write_bytes(b"")
    elif damage == "directory":
        ckpt.unlink()
        ckpt.mkdir()
    elif damage == "no_replay":
        for folder in out.glob("replay-*"):
            shutil.rmtree(folder)
    else:
        shutil.copy(out / "best.pt", ckpt)
    phrase = {"no_replay": "replay buffer", "weights": "weights only"}.get(damage, "damaged")
    _refused(_app(out, "resume=true"), str(ckpt), phrase)


def test_a_full_disk_keeps_the_last_good_checkpoint(tmp_path, monkeypatch):
    import torch

    from mapexplore.errors import RunDirError
    from mapexplore.run.recorder import RunDir

    run = RunDir(tmp_path)
    run.save_checkpoint("latest.pt", {"agent": {"w": 1}})

    def full(*args, **kwargs):
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(torch, "save", full)
    with pytest.raises(RunDirError, match=r"the disk is full.*last good checkpoint is kept"):
        run.save_checkpoint("latest.pt", {"agent": {"w": 2}})
    monkeypatch.undo()
    assert run.load_checkpoint()["agent"] == {"w": 1}
    assert not list(tmp_path.glob(".*.tmp"))


@pytest.mark.parametrize(
    ("override", "phrase"),
    [
        ("budget.frames=-5", "budget.frames=-5: must be at least 1"),
        ("budget.frames=0", "budget.frames=0: must be at least 1"),
        ("train.num_envs=0", "train.num_envs=0: must be at least 1"),
        ("budget.frames_per_batch=0", "budget.frames_per_batch=0: must be at least 1"),
        ("episode.max_steps=0", "episode.max_steps=0: must be at least 1"),
        ("features.lidar_beams=0", "features.lidar_beams=0: must be at least 1"),
        ("seed=abc", "seed=abc"),
        ("mode=fly", "mode='fly': must be one of train, eval, rollout"),
        ("budget.framez=3", "budget.framez"),
    ],
)
def test_bad_values_are_one_line_naming_the_key(tmp_path, override, phrase):
    out = tmp_path / "run"
    text = _refused(_app(out, override), phrase)
    assert len([ln for ln in text.splitlines() if "error" in ln.lower()]) == 1, text
    assert not out.exists()  # no empty run folder left behind


def test_a_job_refused_on_its_plan_or_checkpoint_leaves_no_run_folder(tmp_path):
    """The run had begun (its ``run.json``) but wrote nothing: the folder goes, so that the
    same command with the plan or checkpoint mended is not refused as an unfinished run."""
    (tmp_path / "bad.yaml").write_text("walls: [[0, 0\n")
    (tmp_path / "bad.pt").write_text("not a checkpoint")
    for args, phrase in (
        (("env.floorplan=nosuchplan",), "nosuchplan: no such floor plan file"),
        ((f"env.floorplan={tmp_path / 'bad.yaml'}",), "malformed YAML at line 2, column 1"),
        (("mode=eval", f"checkpoint={tmp_path / 'bad.pt'}"), "is damaged or not a mapexplore"),
    ):
        out = tmp_path / "run"
        text = _refused(_app(out, *args), phrase)
        assert len([ln for ln in text.splitlines() if "error" in ln.lower()]) == 1, text
        assert not out.exists(), sorted(p.name for p in out.iterdir())


def test_an_old_plus_override_of_a_schema_key_still_works(tmp_path):
    proc = run_app(*SMOKE, "+budget.stop_after_successes=2", "dry_run=true",
                   f"hydra.run.dir={tmp_path / 'r'}")  # fmt: skip
    _ok(proc)
    assert "stop_after_successes: 2" in proc.stdout


def test_bad_plan_files_are_one_line(tmp_path):
    from mapexplore.errors import FloorPlanError
    from mapexplore.floorplan import load_floorplan

    walls = [[0, 0, 4, 0], [4, 0, 4, 4], [4, 4, 0, 4], [0, 4, 0, 0]]
    for yaw in (float("inf"), float("nan")):
        plan = write_plan(tmp_path / "p.yaml", {"name": "p", "walls": walls,
                                                "starts": {"a": [2.0, 2.0, yaw]}})  # fmt: skip
        with pytest.raises(FloorPlanError, match="must be finite numbers"):
            load_floorplan(str(plan))
    import numpy as np

    pgm = write_pgm(tmp_path / "m.pgm", np.full((20, 20), 254))
    pgm.write_bytes(b"P9\nnot a header\n" + pgm.read_bytes()[20:])
    (tmp_path / "m.yaml").write_text(
        "image: m.pgm\nresolution: 0.05\norigin: [0, 0, 0]\nnegate: 0\n"
        "occupied_thresh: 0.65\nfree_thresh: 0.196\n"
    )
    with pytest.raises(FloorPlanError, match="cannot read map image"):
        load_floorplan(str(tmp_path / "m.yaml"))


def test_eval_of_a_checkpoint_under_another_algo_is_refused(tmp_path):
    trained = tmp_path / "dqn"
    _ok(_app(trained, "algo=dqn"))
    proc = run_app("mode=eval", "budget=smoke", f"checkpoint={trained / 'latest.pt'}",
                   "algo=ddpg", f"hydra.run.dir={tmp_path / 'e'}")  # fmt: skip
    _refused(proc, "is a 'dqn' agent but algo=ddpg was given")


def test_help_describes_the_app():
    proc = run_app("--help")
    _ok(proc)
    for phrase in ("Modes (mode=)", "rollout", "+experiment=", "resume=true"):
        assert phrase in proc.stdout, phrase
    for group in ("algo", "reward", "budget", "slam", "logger", "experiment"):
        for option in (ROOT / "conf" / group).glob("*.yaml"):  # the listed groups are whole
            assert option.stem in proc.stdout, (group, option.stem)


def test_identity_ignores_options_at_their_neutral_value():
    """A config recorded before an option existed (no key) has the identity of today's
    config with the option at its neutral value, so older runs still match."""
    from mapexplore.run.identity import differing_keys, training_identity

    today = {"seed": 0, "budget": {"frames": 10, "stop_after_successes": None},
             "features": {"local_map_size": 0, "local_map_stride": 2}, "mode": "train"}  # fmt: skip
    older = {"seed": 0, "budget": {"frames": 10}, "features": {}, "eval": {"gif": "all"}}
    assert training_identity(today) == training_identity(older)
    other = {**older, "budget": {"frames": 10, "stop_after_successes": 10}}
    keys = differing_keys(training_identity(today), training_identity(other))
    assert keys == ["budget.stop_after_successes"]


def test_the_default_run_keeps_its_identity_without_the_collection_and_map_options():
    """The collector, val-plan, best-test and map-crop options at their defaults leave the
    identity of a run recorded before they existed."""
    import copy

    from hydra import compose, initialize_config_dir
    from omegaconf import OmegaConf

    from mapexplore.run.identity import training_identity

    with initialize_config_dir(config_dir=str(ROOT / "conf"), version_base="1.3"):
        today = OmegaConf.to_container(compose("config", overrides=["budget=smoke"]), resolve=True)
    older = copy.deepcopy(today)
    for key in ("val_floorplan", "collector", "workers", "ray_init", "best_by"):
        del older["train"][key]
    del older["algo"]["map_side"]
    assert training_identity(today) == training_identity(older)


def _functions():
    for path in sorted([*(ROOT / "mapexplore").rglob("*.py"), *(ROOT / "tests").rglob("*.py")]):
        tree = ast.parse(path.read_text())
        for node in ast.walk(tree):
            if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef):
                numba = any("njit" in ast.unparse(d) for d in node.decorator_list)
                yield path, node, numba


def test_no_function_is_longer_than_80_lines():
    """In the package and the tests, numba kernels aside."""
    long = [
        f"{p.relative_to(ROOT)}:{n.lineno} {n.name} ({n.end_lineno - n.lineno + 1} lines)"
        for p, n, numba in _functions()
        if not numba and n.end_lineno - n.lineno + 1 > 80
    ]
    assert not long, long


def test_no_import_cycle():
    modules = {}
    for path in (ROOT / "mapexplore").rglob("*.py"):
        name = ".".join(path.relative_to(ROOT).with_suffix("").parts).removesuffix(".__init__")
        deps = set()
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.ImportFrom) and (node.module or "").startswith("mapexplore"):
                deps.add(node.module)
        modules[name] = deps
    state: dict[str, int] = {}

    def visit(m: str, stack: list[str]) -> None:
        state[m] = 1
        for d in modules.get(m, ()):
            if d in modules and state.get(d) == 1:
                raise AssertionError(" -> ".join([*stack[stack.index(d) :], d]))
            if d in modules and not state.get(d):
                visit(d, [*stack, d])
        state[m] = 2

    for m in modules:
        if not state.get(m):
            visit(m, [m])


def test_reuse_finds_a_run_recorded_before_the_schema_or_names_the_key(tmp_path):
    """A run tree written before a config option existed is still found by
    ``reuse_training``; a run of another config is not, and the nearest one's differing key
    is named."""
    import torch
    from hydra import compose, initialize_config_dir
    from omegaconf import OmegaConf

    from mapexplore.__main__ import CONFIG_PATH
    from mapexplore.config import register_resolvers
    from mapexplore.jobs.train import find_reusable_run

    register_resolvers()
    with initialize_config_dir(config_dir=CONFIG_PATH, version_base="1.3"):
        cfg = compose("config", overrides=["budget=smoke"])
    old = OmegaConf.to_container(cfg, resolve=True)
    del old["budget"]["stop_after_successes"]  # as recorded before the key existed
    run = tmp_path / "tree" / "old"
    run.mkdir(parents=True)
    torch.save({"agent": {}, "config": old}, run / "latest.pt")
    (run / "summary.json").write_text("{}")
    assert find_reusable_run(cfg, tmp_path / "tree")[0] == run
    old["seed"] = 5
    torch.save({"agent": {}, "config": old}, run / "latest.pt")
    found, nearest = find_reusable_run(cfg, tmp_path / "tree")
    assert found is None and "seed: 0 here, 5 there" in nearest


def test_yaml_files_only_choose_and_override():
    """One home per parameter: no algo or env YAML restates a schema default."""
    import yaml

    from mapexplore.config.schema import ALGO_SCHEMAS, EnvConfig

    for path in sorted((ROOT / "conf" / "algo").glob("*.yaml")):
        data = yaml.safe_load(path.read_text()) or {}
        schema = ALGO_SCHEMAS.get(path.stem)
        if schema is None:  # a variant of another agent (ddpg_thesis)
            continue
        defaults = schema()
        same = [k for k, v in data.items() if k != "defaults" and getattr(defaults, k) == v]
        assert not same, (path.name, same)
    env = yaml.safe_load((ROOT / "conf" / "env" / "default.yaml").read_text()) or {}
    assert not [k for k, v in env.items() if getattr(EnvConfig(), k) == v]


def test_the_local_map_crop_is_read_from_features(maze):
    from hydra import compose, initialize_config_dir

    from mapexplore.__main__ import CONFIG_PATH
    from mapexplore.envs.factory import make_env

    with initialize_config_dir(config_dir=CONFIG_PATH, version_base="1.3"):
        cfg = compose("config", overrides=["features.local_map_size=16"])
    td = make_env(cfg).reset()
    assert td["local_map"].shape[-2:] == (8, 8)  # 16 cells at the default stride of 2


def test_resuming_into_the_final_tests_keeps_the_last_losses(tmp_path, unfinished):
    import shutil

    out = tmp_path / "run"
    shutil.copytree(unfinished, out)
    rows = [r for r in _rows(out) if r["eval_set"] != "final"]
    _ok(_app(out, "resume=true"))
    summary = json.loads((out / "summary.json").read_text())
    assert summary["final_losses"] and summary["frames"] == 400
    assert [r for r in _rows(out) if r["eval_set"] != "final"] == rows  # tests run again only


def test_agents_mappers_and_policy_sources_follow_their_protocols(maze):
    import torch
    from torchrl.data import Bounded

    from mapexplore.agents import AGENTS
    from mapexplore.policies import FrontierSource
    from mapexplore.protocols import Agent, PolicySource, StoppingPolicy
    from mapexplore.slam.mappers import GroundTruthMapper, OdometryMapper
    from mapexplore.slam.rbpf import RBPFMapper

    methods = ("prepare_env", "make_buffer", "noise_step", "update", "state_dict",
               "load_state_dict")  # fmt: skip
    for name, (agent_cls, _) in AGENTS.items():
        assert all(callable(getattr(agent_cls, m, None)) for m in methods), name
    spec = Bounded(low=torch.tensor([0.1, -2.84]), high=torch.tensor([0.22, 2.84]), shape=(2,))
    ddpg_cls, ddpg_params = AGENTS["ddpg"]
    assert isinstance(ddpg_cls(20, spec, ddpg_params(), torch.device("cpu")), Agent)
    for mapper in (GroundTruthMapper, OdometryMapper, RBPFMapper):
        names = ("reset", "update", "completeness", "entropy", "ternary", "n_eff")
        assert all(callable(getattr(mapper, m, None)) for m in names), mapper
    assert isinstance(FrontierSource(), PolicySource)
    from mapexplore.agents.frontier import FrontierExplorer

    explorer = FrontierExplorer(maze.grid, 0.105, 0.22, 2.84)
    assert isinstance(explorer, StoppingPolicy)


def test_roll_back_keeps_the_scalar_lines_a_checkpoint_recorded(tmp_path):
    """Lines logged after the checkpoint go, also those of its own step (final scalars) and a
    line cut off by the kill; episode rows past the checkpoint's counts go too."""
    from mapexplore.run.recorder import RunDir

    run = RunDir(tmp_path)
    scalars = tmp_path / "logs" / "scalars" / "eval"
    scalars.mkdir(parents=True)
    (scalars / "map_completeness.csv").write_text("200,0.3\n400,0.31\n")
    counts = run.scalar_lines()
    assert counts == {"logs/scalars/eval/map_completeness.csv": 2}
    with open(scalars / "map_completeness.csv", "a") as f:
        f.write("400,0.5\n60")  # after the checkpoint, at its step, then a cut-off line
    writer = run.episodes(["crashed"], "maze", ["entrance"], 0)
    run.roll_back(writer, {"train": 0, "eval": 0}, 400, counts)
    writer.close()
    assert (scalars / "map_completeness.csv").read_text() == "200,0.3\n400,0.31\n"
