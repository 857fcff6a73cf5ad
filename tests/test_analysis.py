"""Analysis: loading runs trees, the thesis's tables with exact values, the notebook."""

from __future__ import annotations

import json
import shutil

import numpy as np
import pandas as pd
import pytest
import yaml

from mapexplore.analysis import NoRunsError, figures, load_runs, tables, thesis
from mapexplore.records import BASE_COLUMNS, TAIL_COLUMNS


def _episode(phase, i, steps, c, success, *, plan="maze", start="entrance", eval_set=""):
    return {
        "phase": phase,
        "episode": i,
        "env_steps": steps,
        "map_completeness": c,
        "success": success,
        "end_reason": "success" if success else "truncated",
        "reward": 10.0 * c,
        "crash_steps": 2,
        "trajectory_length_m": 5.0 + i,
        "actions": 100,
        "floorplan": plan,
        "start": start,
        "seed": 0,
        "wall_time_s": 1.0,
        "eval_set": eval_set,
        "pose_error_m": 0.0,
        "n_eff_min": 1.0,
    }


def _write_run(
    path,
    rows,
    *,
    algo="ddpg",
    reward="curiosity",
    plan="maze",
    seed=0,
    start="first",
    k=None,
    terms=None,
    preset=None,
):
    path.mkdir(parents=True)
    df = pd.DataFrame(rows)
    df["reward_curiosity"] = df["reward"]
    df[[*BASE_COLUMNS, "reward_curiosity", *TAIL_COLUMNS]].to_csv(
        path / "episodes.csv", index=False
    )
    (path / ".hydra").mkdir()
    config = {
        "algo": {"name": algo},
        "env": {"floorplan": plan, "start": start},
        "seed": seed,
        "study": "synthetic",
        "budget": {"name": "short", "frames": 1000},
        "episode": {"max_steps": 100, "completeness_threshold": 0.93},
    }
    if k is not None:  # (novelty distance, bonus) of the curiosity reward
        config["reward"] = {"terms": {"curiosity": {"k": k[0], "alpha": k[1]}}}
    if terms is not None:  # added reward terms, as +reward.terms.NAME.weight=... gives
        config.setdefault("reward", {"terms": {}})["terms"].update(terms)
    (path / ".hydra" / "config.yaml").write_text(yaml.safe_dump(config))
    choices = {"hydra": {"runtime": {"choices": {"reward": reward, "algo": preset or algo}}}}
    (path / ".hydra" / "hydra.yaml").write_text(yaml.safe_dump(choices))
    (path / "summary.json").write_text(json.dumps({"frames": 1000}))


@pytest.fixture
def tree(tmp_path):
    root = tmp_path / "runs"
    # two seeds of curiosity on maze, final test completeness known; seed 0 converges
    train0 = [_episode("train", i, 100 * (i + 1), 0.5, s) for i, s in enumerate([0, 0, 1, 1, 1, 1])]
    _write_run(
        root / "sweep" / "s0",
        [
            *train0,
            _episode("eval", 0, 600, 0.90, 0, eval_set="final"),
            _episode("eval", 1, 600, 0.95, 1, eval_set="final"),
            _episode(
                "eval", 2, 600, 0.80, 0, plan="apartment2", start="entry", eval_set="transfer"
            ),
            _episode("eval", 3, 600, 0.94, 1, plan="maze", start="east", eval_set="transfer"),
        ],
        seed=0,
    )
    train1 = [_episode("train", i, 100 * (i + 1), 0.5, s) for i, s in enumerate([1, 1, 0, 1, 0, 1])]
    _write_run(
        root / "sweep" / "s1",
        [
            *train1,
            _episode("eval", 0, 600, 0.80, 0, eval_set="final"),
            _episode("eval", 1, 600, 1.00, 1, eval_set="final"),
            _episode(
                "eval", 2, 600, 0.70, 0, plan="apartment2", start="entry", eval_set="transfer"
            ),
            _episode("eval", 3, 600, 0.90, 1, plan="maze", start="east", eval_set="transfer"),
        ],
        seed=1,
    )
    _write_run(
        root / "frontier",
        [_episode("eval", 0, 0, 0.95, 1, eval_set="final")],
        algo="frontier",
        reward="curiosity",
    )
    return root


def test_loader_joins_config_columns(tree):
    runs = load_runs(tree)
    assert len(runs.runs) == 3 and not runs.skipped
    ep = runs.episodes
    assert set(ep["method"]) == {"ddpg_curiosity", "frontier"}
    assert set(ep["trained_on"]) == {"maze"} and set(ep["study"]) == {"synthetic"}
    assert ep["reward"].dtype == float  # the episode's reward, not the reward's name
    assert set(ep.loc[ep["algo"] == "ddpg", "reward_structure"]) == {"curiosity"}


def test_test_performance_values_are_exact(tree):
    table = tables.final_performance(load_runs(tree).episodes)
    row = table[table["method"] == "ddpg_curiosity"].iloc[0]
    values = np.array([0.90, 0.95, 0.80, 1.00])
    assert row["episodes"] == 4 and row["runs"] == 2
    assert row["completeness_mean"] == pytest.approx(values.mean())
    assert row["completeness_var"] == pytest.approx(values.var())
    assert row["reward_mean"] == pytest.approx(10 * values.mean())
    assert row["success_rate"] == pytest.approx(0.5)
    assert row["crashes_mean"] == pytest.approx(2.0)
    assert row["best_trajectory_m"] == pytest.approx(6.0)  # shortest successful: episode 1
    # across seeds: per-run means 0.925 and 0.9
    assert row["map_completeness_seed_mean"] == pytest.approx(0.9125)
    assert row["map_completeness_iqm"] == pytest.approx(0.9125)
    assert 0.9 - 1e-9 <= row["map_completeness_ci_low"] <= row["map_completeness_ci_high"]
    assert row["map_completeness_ci_high"] <= 0.925 + 1e-9
    # the thesis's maze curiosity numbers sit beside ours
    assert row["thesis_completeness"] == pytest.approx(0.934)
    assert row["thesis_success"] == pytest.approx(1.0)
    frontier = table[table["method"] == "frontier"].iloc[0]
    assert frontier["thesis_best_trajectory_m"] == pytest.approx(3.90)


def test_bootstrap_and_iqm():
    assert tables.iqm([1, 2, 3, 4, 100, -100, 2.5, 3.5]) == pytest.approx(np.mean([2, 2.5, 3, 3.5]))
    lo, hi = tables.bootstrap_ci([1.0, 1.0, 1.0])
    assert lo == hi == 1.0
    assert np.isnan(tables.bootstrap_ci([1.0])[0])


def test_convergence_step_definition(tree):
    runs = load_runs(tree)
    train = runs.episodes[runs.episodes["phase"] == "train"]
    s0 = train[train["run"] == "sweep/s0"]
    # success 0 0 1 1 1 1; window 2 -> smoothed . 0 .5 1 1 1: stays 1 from episode 3 (400 steps)
    assert tables.convergence_step(s0, window=2) == 400
    s1 = train[train["run"] == "sweep/s1"]
    assert np.isnan(tables.convergence_step(s1, window=2))  # ends 0 1: never stays at 1
    table = tables.convergence(runs.episodes, window=2)
    row = table.iloc[0]
    assert row["runs"] == 2 and row["converged_runs"] == 1
    assert row["convergence_step_mean"] == 400
    assert row["thesis_convergence_step"] == 176_151
    # the thesis's stopping rule: the first time the smoothed success is 1, whatever follows
    assert tables.first_convergence_step(s0, window=2) == 400
    assert tables.first_convergence_step(s1, window=2) == 200  # 1 1 at episodes 0, 1
    assert np.isnan(tables.first_convergence_step(s1[s1["episode"] >= 2], window=2))  # 0 1 0 1
    assert row["converged_once_runs"] == 2
    assert row["first_convergence_step_mean"] == 300 and row["first_convergence_step_min"] == 200


def test_generalization_table(tree):
    table = tables.generalization(load_runs(tree).episodes)
    row = table.iloc[0]
    assert (row["env1"], row["env2"]) == ("maze", "apartment2")
    assert row["completeness_env1"] == pytest.approx((0.94 + 0.90) / 2)
    assert row["completeness_env2"] == pytest.approx((0.80 + 0.70) / 2)
    assert row["mu2_minus_mu1"] == pytest.approx(0.75 - 0.92)
    assert row["success_env1"] == 1.0 and row["success_env2"] == 0.0
    # seed spread of the per-run means: maze 0.94 and 0.90, apartment2 0.80 and 0.70
    assert 0.90 - 1e-9 <= row["completeness_env1_ci_low"] <= row["completeness_env1_ci_high"]
    assert row["completeness_env1_ci_high"] <= 0.94 + 1e-9
    assert row["completeness_env2_ci_low"] == pytest.approx(0.70)
    assert row["completeness_env2_ci_high"] == pytest.approx(0.80)


def test_curiosity_grid_groups_the_final_test_by_k_and_alpha(tmp_path):
    root = tmp_path / "runs"
    final = [(0.4, 10.0, 0, [0.3, 0.5]), (0.4, 10.0, 1, [0.7, 0.7]), (1.2, 10.0, 0, [0.9, 1.0])]
    for k, alpha, seed, values in final:
        rows = [_episode("train", 0, 100, 0.5, 0)]
        rows += [
            _episode("eval", i, 100, c, int(c > 0.93), eval_set="final")
            for i, c in enumerate(values)
        ]
        _write_run(root / f"k{k}_a{alpha}_s{seed}", rows, seed=seed, k=(k, alpha))
    runs = load_runs(root)
    grid = tables.curiosity_grid(runs.episodes)
    assert list(grid["curiosity_k"]) == [0.4, 1.2] and set(grid["curiosity_alpha"]) == {10.0}
    low, high = grid.iloc[0], grid.iloc[1]
    assert low["runs"] == 2 and low["episodes"] == 4
    assert low["completeness_mean"] == pytest.approx(0.55)
    assert low["map_completeness_seed_mean"] == pytest.approx((0.4 + 0.7) / 2)
    assert high["success_rate"] == pytest.approx(0.5) and high["runs"] == 1

    assert figures.save(figures.curiosity_grid(grid), tmp_path / "grid.png").stat().st_size > 1000
    # one (k, alpha) for every run: nothing to compare
    assert tables.curiosity_grid(runs.episodes[runs.episodes["curiosity_k"] == 0.4]).empty


def test_tables_and_figures_keep_runs_of_different_settings_apart(tree, tmp_path):
    """A k_tuning grid (two k values of one method) and a random_start study (two training
    start modes) give one row per setting in every table, never one pooled row."""
    root = tmp_path / "grid"
    # k = 0.4: two seeds, both converge (success from the first episode); k = 1.2: none
    for k, seed, finals, success in (
        (0.4, 0, [0.9, 1.0], 1),
        (0.4, 1, [0.7, 0.8], 1),
        (1.2, 0, [0.3, 0.5], 0),
    ):
        rows = [_episode("train", i, 100 * (i + 1), 0.5, success) for i in range(4)]
        rows += [
            _episode("eval", i, 400, c, int(c > 0.93), eval_set="final")
            for i, c in enumerate(finals)
        ]
        rows.append(
            _episode(
                "eval",
                2,
                400,
                finals[0] / 2,
                0,
                plan="apartment2",
                start="entry",
                eval_set="transfer",
            )
        )
        _write_run(root / f"k{k}_s{seed}", rows, seed=seed, k=(k, 10.0))
    ep = load_runs(root).episodes
    final = tables.final_performance(ep)
    assert list(final["curiosity_k"]) == [0.4, 1.2]
    assert list(final["runs"]) == [2, 1]
    assert final["completeness_mean"].tolist() == pytest.approx([0.85, 0.4])
    conv = tables.convergence(ep, window=2)
    assert list(conv["curiosity_k"]) == [0.4, 1.2]
    assert list(conv["converged_runs"]) == [2, 0]
    assert conv["convergence_step_mean"].iloc[0] == 200
    moved = tables.transfer(ep)
    assert moved.set_index("curiosity_k")["completeness_mean"].to_dict() == pytest.approx(
        {0.4: (0.45 + 0.35) / 2, 1.2: 0.15}
    )
    # alpha is the same for every run, so it does not split (or widen) the tables
    assert "curiosity_alpha" not in final.columns
    best = figures.best_episodes(load_runs(root))
    assert sorted(best["curiosity_k"]) == [0.4, 1.2]
    fig = figures.learning_curves(load_runs(root), window=2)
    labels = sorted(line.get_label() for line in fig.axes[0].get_lines())
    assert labels == [
        "ddpg_curiosity (maze, curiosity_k=0.4)",
        "ddpg_curiosity (maze, curiosity_k=1.2)",
    ]


def test_start_modes_per_plan_settings_and_added_terms_split_or_not_as_they_should(tree, tmp_path):
    """The start modes of random_start split the tables; the one-setting tree of the other
    tests does not; a setting that only follows the group adds nothing; an added reward term
    splits, its absence weighing 0."""
    other = tmp_path / "starts"
    for start, c in (("first", 0.9), ("uniform", 0.6)):
        rows = [_episode("train", 0, 100, 0.5, 0), _episode("eval", 0, 100, c, 0, eval_set="final")]
        _write_run(other / start, rows, start=start)
    final = tables.final_performance(load_runs(other).episodes)
    assert final.set_index("train_start")["completeness_mean"].to_dict() == pytest.approx(
        {"first": 0.9, "uniform": 0.6}
    )
    plain = tables.final_performance(load_runs(tree).episodes)
    assert not {"train_start", "curiosity_k", "slam"} & set(plain.columns)
    # a setting that only follows the group (curiosity's k per training plan) adds nothing
    per_plan = tmp_path / "per_plan"
    for plan, k in (("maze", 0.8), ("apartment", 1.8)):
        rows = [
            _episode("train", 0, 100, 0.5, 0, plan=plan),
            _episode("eval", 0, 100, 0.5, 0, plan=plan, eval_set="final"),
        ]
        _write_run(per_plan / plan, rows, plan=plan, k=(k, 10.0))
    final = tables.final_performance(load_runs(per_plan).episodes)
    assert sorted(final["trained_on"]) == ["apartment", "maze"]
    assert "curiosity_k" not in final.columns
    # a run with an added idle cost beside one without: two rows, the absent term weighing
    # 0; a results folder written before the column existed loads with weight 0 too
    idle = tmp_path / "idle"
    for name, terms, c in (("plain", None, 0.3), ("idle", {"idle": {"weight": 0.1}}, 0.7)):
        rows = [_episode("train", 0, 100, 0.5, 0), _episode("eval", 0, 100, c, 0, eval_set="final")]
        _write_run(idle / name, rows, reward="baseline", terms=terms)
    runs = load_runs(idle)
    final = tables.final_performance(runs.episodes)
    assert final.set_index("idle_weight")["completeness_mean"].to_dict() == pytest.approx(
        {0.0: 0.3, 0.1: 0.7}
    )
    assert "time_penalty_weight" not in final.columns  # not varied
    folder = tmp_path / "idle_results"
    (folder / "episodes").mkdir(parents=True)
    runs.runs.drop(columns=["idle_weight", "time_penalty_weight"]).to_csv(
        folder / "runs.csv", index=False
    )
    for run in runs.runs["run"]:
        (folder / "episodes" / f"{run}.csv").write_text((idle / run / "episodes.csv").read_text())
    kept = load_runs(folder)
    assert kept.runs["idle_weight"].tolist() == [0.0, 0.0]  # no record of a weight: none


def test_motion_table_finds_the_test_episodes_that_stand_still(tree):
    # run s0's two final tests of 20 steps: episode 0 drives every step; episode 1 turns in
    # its first step and then stands still, its heading flipping between -pi and +pi (the
    # same heading: no motion)
    def poses(episode):
        lines = []
        for t in range(21):
            if episode == 0:
                x, yaw = 1.0 + 0.01 * t, 0.0
            else:
                x, yaw = 1.0, 3.1 if t == 0 else (-1) ** t * np.pi
            lines.append(f"maze,entrance,{episode},{t},{x:.4f},1.2000,{yaw:.4f},0.5")
        return lines

    header = "floorplan,start,episode,t,x,y,yaw,map_completeness"
    text = "\n".join([header, *poses(0), *poses(1)]) + "\n"
    (tree / "sweep" / "s0" / "eval_trajectories.csv").write_text(text)
    runs = load_runs(tree)
    traj = runs.trajectories()
    assert len(traj) == 42 and set(traj["run"]) == {"sweep/s0"}
    table = tables.motion(traj, runs.episodes)
    assert len(table) == 1
    row = table.iloc[0]
    assert (row["eval_set"], row["floorplan"], row["runs"], row["episodes"]) == (
        "final",
        "maze",
        1,
        2,
    )
    assert row["steps_mean"] == 20
    # episode 1 moves in step 1 only (3.1 -> -pi), so it stands still from a tenth on
    assert row["moving_steps_mean"] == pytest.approx((20 + 1) / 2)
    assert row["last_move_step_mean"] == pytest.approx((20 + 1) / 2)
    assert row["last_move_step_max"] == 20
    assert row["stopped_share"] == pytest.approx(0.5)
    assert row["stopped_runs"] == 0  # one of the run's two episodes drives
    # episode 0 drives 0.2 m straight; episode 1 turns 0.0416 rad (3.1 -> -pi) and no more
    assert row["path_m_mean"] == pytest.approx(0.2 / 2, abs=1e-6)
    assert row["turn_rad_mean"] == pytest.approx((np.pi - 3.1) / 2, abs=1e-3)
    per_run = tables.motion(traj, runs.episodes, per_run=True)
    assert len(per_run) == 1 and per_run.iloc[0]["run"] == "sweep/s0"
    seed = runs.episodes.loc[runs.episodes["run"] == "sweep/s0", "seed"].iloc[0]
    assert per_run.iloc[0]["seed"] == seed
    shared = [c for c in table.columns if c in per_run.columns]
    assert per_run[shared].iloc[0].equals(row[shared])
    one = tables.motion(traj[traj["episode"] == 1], runs.episodes).iloc[0]
    assert (one["episodes"], one["stopped_share"], one["stopped_runs"]) == (1, 1.0, 1)
    assert tables.motion(pd.DataFrame(), runs.episodes).empty


def test_broken_runs_are_skipped_and_listed(tree, tmp_path):
    bad = tree / "sweep" / "broken"
    bad.mkdir()
    (bad / "episodes.csv").write_text("not,a\ncontract,file\n")
    worse = tree / "sweep" / "binary"
    worse.mkdir()
    (worse / "episodes.csv").write_bytes(b"\x00\xff\x00")
    runs = load_runs(tree)
    assert len(runs.runs) == 3
    reasons = dict(runs.skipped)
    assert "lacks columns" in reasons[str(bad)]
    assert str(worse) in reasons
    empty = tmp_path / "empty"
    empty.mkdir()
    with pytest.raises(NoRunsError, match="no runs"):
        load_runs(empty)
    with pytest.raises(NoRunsError, match="no such directory"):
        load_runs(tmp_path / "nowhere")


def test_markdown_has_every_row(tree):
    table = tables.final_performance(load_runs(tree).episodes)
    md = tables.to_markdown(table)
    assert md.count("\n") == len(table) + 2 and "ddpg_curiosity" in md
    # a table of numbers only keeps its integer columns integers, its floats rounded, NaN blank
    numbers = pd.DataFrame({"seed": [0, 2], "k": [1.2, float("nan")], "frames": [176200, 5]})
    assert tables.to_markdown(numbers).splitlines()[2:] == [
        "| 0 | 1.200 | 176200 |",
        "| 2 |  | 5 |",
    ]


def test_notebook_on_the_smoke_sweep(smoke_sweep, tmp_path):
    from mapexplore.analysis.__main__ import run_notebook

    out = tmp_path / "analysis"
    run_notebook([smoke_sweep], out, html=True)
    manifest = json.loads((out / "manifest.json").read_text())
    expected_tables = {
        "runs",
        "test_performance",
        "generalization",
        "random_starts",
        "ddpg_vs_drqn",
        "motion",
        "motion_runs",
        "convergence",
    }
    # the smoke sweep uses one curiosity (k, alpha): its grid table is written, empty
    assert set(manifest["tables"]) == expected_tables | {"curiosity_grid"}
    assert pd.read_csv(out / "curiosity_grid.csv").empty
    for name in expected_tables:
        assert (out / f"{name}.md").stat().st_size > 0
        assert len(pd.read_csv(out / f"{name}.csv")) > 0, name
    figs = set(manifest["figures"])
    for name in (
        "learning_curves_maze",
        "completeness_over_episode_maze",
        "best_trajectories_maze",
        "per_start_frontier_apartment2",
        "final_map_best_run",
    ):
        assert name in figs
    for name in figs:
        assert (out / f"{name}.png").stat().st_size > 1000
    gen = pd.read_csv(out / "generalization.csv")
    assert set(gen["env2"]) == {"apartment2"}
    assert set(pd.read_csv(out / "random_starts.csv")["train_start"]) == {"first", "uniform"}
    assert (out / "report.html").stat().st_size > 10_000

    # the results folder keeps each run's records, so it is analysed again without the sweep
    # and gives the same tables and figures
    again = tmp_path / "again"
    run_notebook([out], again)
    assert json.loads((again / "manifest.json").read_text()) == manifest
    for name in expected_tables - {"runs"}:
        pd.testing.assert_frame_equal(
            pd.read_csv(again / f"{name}.csv"), pd.read_csv(out / f"{name}.csv"), obj=name
        )
    runs_again = pd.read_csv(again / "runs.csv")
    assert sorted(runs_again["run"]) == sorted(pd.read_csv(out / "runs.csv")["run"])


def test_a_results_folder_loads_like_its_runs_and_a_new_run_wins_over_its_copy(tree, tmp_path):
    """A results folder (``runs.csv`` plus :func:`export_records`) loads as the tree it came
    from; loaded beside a runs tree holding a rerun of one of its runs, the rerun's rows
    replace the copy's and the other runs come from the folder."""
    from mapexplore.analysis.load import export_records

    full = load_runs(tree)
    out = tmp_path / "results"
    out.mkdir()
    full.runs.to_csv(out / "runs.csv", index=False)
    export_records(full, out)
    kept = load_runs(out)
    assert set(kept.kept) == set(full.runs["run"])
    for table in (tables.final_performance, tables.generalization, tables.convergence):
        pd.testing.assert_frame_equal(table(kept.episodes), table(full.episodes))

    rerun = tmp_path / "new"
    shutil.copytree(tree / "sweep" / "s1", rerun / "sweep" / "s1")
    eps = pd.read_csv(rerun / "sweep" / "s1" / "episodes.csv")
    eps.loc[eps["phase"] == "eval", "map_completeness"] = 0.5
    eps.to_csv(rerun / "sweep" / "s1" / "episodes.csv", index=False)
    both = load_runs(out, rerun)  # the order of the roots does not matter
    assert sorted(both.runs["run"]) == sorted(full.runs["run"])
    assert set(both.kept) == set(full.runs["run"]) - {"sweep/s1"}
    s1 = both.episodes[(both.episodes["run"] == "sweep/s1") & (both.episodes["phase"] == "eval")]
    assert (s1["map_completeness"] == 0.5).all()
    s0 = both.episodes[both.episodes["run"] == "sweep/s0"]
    pd.testing.assert_frame_equal(
        s0.reset_index(drop=True),
        full.episodes[full.episodes["run"] == "sweep/s0"].reset_index(drop=True),
        check_dtype=False,
    )

    (out / "episodes" / "sweep__s0.csv").unlink()
    broken = load_runs(out)
    assert "sweep/s0" not in set(broken.runs["run"])
    assert any("sweep/s0" in why for _, why in broken.skipped)

    pd.DataFrame({"method": ["a"]}).to_csv(out / "runs.csv", index=False)  # no run column
    with pytest.raises(NoRunsError, match="broken runs skipped"):
        load_runs(out)


def test_records_of_run_directories_given_one_by_one_are_exported(tree, tmp_path):
    """Runs named on the command line one directory each (not their sweep) keep their
    records too, so that their results folder can be analysed again on its own."""
    from mapexplore.analysis.load import export_records

    dirs = sorted(p.parent for p in (tree / "sweep").rglob("episodes.csv"))
    assert len(dirs) >= 2
    runs = load_runs(*dirs)
    out = tmp_path / "results"
    out.mkdir()
    runs.runs.to_csv(out / "runs.csv", index=False)
    export_records(runs, out)
    for d in dirs:
        assert runs.run_dir(d.name) == d
        copied = out / "episodes" / f"{d.name}.csv"
        assert copied.read_bytes() == (d / "episodes.csv").read_bytes()
    again = load_runs(out)
    assert set(again.kept) == {d.name for d in dirs}


def test_reanalyse_rebuilds_a_results_folder_and_records_the_commit(tree, tmp_path):
    """``analysis/reanalyse.sh`` reruns the notebook on a results folder alone, into itself,
    and appends the command and commit to its COMMANDS.md; a folder that is not a results
    folder is refused."""
    import subprocess
    from pathlib import Path

    from mapexplore.analysis.load import export_records

    repo = Path(__file__).resolve().parents[1]
    full = load_runs(tree)
    out = tmp_path / "results"
    out.mkdir()
    full.runs.to_csv(out / "runs.csv", index=False)
    export_records(full, out)
    (out / "COMMANDS.md").write_text("# How these results were made\n")
    script = [str(repo / "analysis" / "reanalyse.sh"), str(out)]
    done = subprocess.run(script, capture_output=True, text=True, cwd=repo)
    assert done.returncode == 0, done.stderr
    pd.testing.assert_frame_equal(
        pd.read_csv(out / "test_performance.csv"),
        tables.final_performance(full.episodes).reset_index(drop=True),
        check_dtype=False,
    )
    assert not (out / "report.ipynb").exists()
    commands = (out / "COMMANDS.md").read_text()
    head = subprocess.run(["git", "rev-parse", "HEAD"], capture_output=True, text=True, cwd=repo)
    assert commands.startswith("# How these results were made")
    assert f"records alone at {head.stdout.strip()}" in commands
    assert f"python -m mapexplore.analysis {out} --out {out}" in commands
    empty = tmp_path / "empty"
    empty.mkdir()
    refused = subprocess.run([script[0], str(empty)], capture_output=True, text=True, cwd=repo)
    assert refused.returncode == 2 and "not a results folder" in refused.stderr
    bare = subprocess.run([script[0]], capture_output=True, text=True, cwd=repo)
    assert bare.returncode == 2 and "usage: analysis/reanalyse.sh" in bare.stderr


def test_reproduce_refuses_to_overwrite_another_budgets_results(tmp_path):
    """``analysis/reproduce.sh`` stops before any sweep when ``OUT`` holds another budget's
    results, naming the ``OUT`` that keeps both."""
    import os
    import subprocess
    from pathlib import Path

    script = Path(__file__).resolve().parents[1] / "analysis" / "reproduce.sh"
    out = tmp_path / "reward_comparison"
    out.mkdir()
    commands = (
        "- abc1234, 10 s: `python -m mapexplore +experiment=reward_comparison budget=short "
        "hydra/launcher=joblib hydra.launcher.n_jobs=2 -m`\n"
    )
    (out / "COMMANDS.md").write_text(commands)
    done = subprocess.run(
        ["bash", str(script), "reward_comparison", "thesis_176k"],
        env={**os.environ, "OUT": str(out)},
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert done.returncode == 2
    assert "holds results of another budget" in done.stderr
    assert "OUT=analysis/results/reward_comparison_thesis_176k" in done.stderr
    assert sorted(p.name for p in out.iterdir()) == ["COMMANDS.md"]  # nothing written
    assert (out / "COMMANDS.md").read_text() == commands


@pytest.mark.slow
def test_reproduce_adds_a_piece_to_the_results_of_a_sweep_folder_since_lost(tmp_path):
    """A study run in two pieces whose first sweep folder is gone before the second (a new
    machine): the results hold both pieces' runs, records, command lines and hosts."""
    import os
    import subprocess
    from pathlib import Path

    import torch

    script = Path(__file__).resolve().parents[1] / "analysis" / "reproduce.sh"
    out, sweep = tmp_path / "results", tmp_path / "sweep"
    env = {**os.environ, "OUT": str(out), "SWEEP": str(sweep), "WANDB_MODE": "disabled"}
    out.mkdir()  # an invocation recorded before hosts were: commit, seconds, command
    (out / "invocations.tsv").write_text(f"{'a' * 40}\t12\tpython -m mapexplore earlier\n")
    for seed in (0, 1):
        args = ["smoke", "smoke", "method=frontier", "env.start=first", f"seed={seed}"]
        done = subprocess.run(
            ["bash", str(script), *args],
            env=env,
            capture_output=True,
            text=True,
            timeout=600,
        )
        assert done.returncode == 0, done.stderr[-3000:]
        assert "some jobs failed" not in done.stdout
        shutil.rmtree(sweep)  # the piece's runs are gone; only the results folder stays
    runs = pd.read_csv(out / "runs.csv")
    assert sorted(runs["seed"]) == [0, 1]
    assert sorted(pd.read_csv(out / "sweep_index.csv")["job_dir"]) == sorted(runs["run"])
    for folder in ("episodes", "trajectories", "maps"):
        assert len(list((out / folder).iterdir())) == 2, folder
    commands = (out / "COMMANDS.md").read_text()
    listed = [line for line in commands.splitlines() if line.startswith("- ")]
    assert len(listed) == 3 and len((out / "invocations.tsv").read_text().splitlines()) == 3
    assert listed[0] == "- aaaaaaa, 12 s: `python -m mapexplore earlier`"
    for line, seed in zip(listed[1:], (0, 1), strict=True):  # each piece names its host
        assert f"seed={seed}" in line and f" cores, torch {torch.__version__}: `" in line
        assert "torch kernels" in line  # the CPU kind, not its name alone
    finals = pd.read_csv(out / "test_performance.csv")
    assert finals.loc[finals["method"] == "frontier", "runs"].item() == 2


def test_an_agent_preset_is_its_own_method_with_the_thesis_numbers_of_its_agent(tmp_path):
    """``algo=ddpg_thesis`` (DDPG as the thesis ran it) is not mixed with ``algo=ddpg``."""
    rows = [_episode("eval", 0, 600, 0.9, 0, eval_set="final")]
    _write_run(tmp_path / "runs" / "a", rows, preset="ddpg_thesis")
    _write_run(tmp_path / "runs" / "b", rows)
    runs = load_runs(tmp_path / "runs").runs.set_index("run")
    assert runs.loc["a", "method"] == "ddpg_thesis_curiosity"
    assert runs.loc["b", "method"] == "ddpg_curiosity"
    assert thesis.reported_test("ddpg_thesis_curiosity", "maze") == thesis.reported_test(
        "ddpg_curiosity", "maze"
    )
