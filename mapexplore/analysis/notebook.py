# ---
# jupyter:
#   jupytext:
#     formats: py:percent
#     text_representation:
#       extension: .py
#       format_name: percent
#   kernelspec:
#     display_name: Python 3
#     language: python
#     name: python3
# ---

# %% [markdown]
# # mapexplore: the thesis's tables and figures from a runs/ tree
#
# Parameters come from the environment (``python -m mapexplore.analysis`` sets them):
# ``MAPEXPLORE_RUNS`` — one or more runs directories (single runs, sweeps or whole trees),
# separated by ``:``; ``MAPEXPLORE_ANALYSIS_OUT`` — where tables (CSV + Markdown) and figures
# (PNG) go. Nothing here names a particular run: every table is grouped by the config
# columns the loader joins onto the episode rows (method, training plan, start mode, seed).
# Thesis figures (from the SPEC) sit in ``thesis_*`` columns beside ours.

# %%
import json
import os
from pathlib import Path

import pandas as pd

from mapexplore.analysis import figures, leaderboard, load_runs, tables
from mapexplore.analysis.load import export_records
from mapexplore.floorplan.generate import generated_key

RUNS = [Path(p) for p in os.environ.get("MAPEXPLORE_RUNS", "runs").split(os.pathsep) if p]
OUT = Path(os.environ.get("MAPEXPLORE_ANALYSIS_OUT", "analysis/out"))
WINDOW = int(os.environ.get("MAPEXPLORE_SMOOTHING", "10"))
OUT.mkdir(parents=True, exist_ok=True)
pd.set_option("display.width", 160, "display.max_columns", 30)
outputs = {"tables": [], "figures": []}


def publish(name, table):
    """Show a table and write it as CSV and Markdown."""
    table.to_csv(OUT / f"{name}.csv", index=False)
    (OUT / f"{name}.md").write_text(tables.to_markdown(table))
    outputs["tables"].append(name)
    return table


def draw(name, fig):
    """Write a figure as PNG (figures without data are skipped, not listed, and an older PNG
    of that name is removed so that ``OUT`` never shows a figure of other runs). A plan
    source's name (``gen:rooms/train``) is a file name with ``_`` for ``:`` and ``/``."""
    name = name.replace(":", "_").replace("/", "_")
    if figures.save(fig, OUT / f"{name}.png") is not None:
        outputs["figures"].append(name)
    else:
        (OUT / f"{name}.png").unlink(missing_ok=True)


# %% [markdown]
# ## The runs

# %%
runs = load_runs(*RUNS)
ep = runs.episodes
print(f"{len(runs.runs)} runs, {len(ep)} episodes under {', '.join(map(str, RUNS))}")
if runs.skipped:
    print("skipped (broken):")
    for path, why in runs.skipped:
        print(f"  {path}: {why}")
publish("runs", runs.runs)

# %% [markdown]
# ## Test performance per reward structure (Fig. 5.2a / 5.5c)
# The final test: noise-free episodes from the training start. Completeness and success as
# fractions; σ² over episodes; seed spread as the mean of per-run means with a 95 % bootstrap
# CI and the IQM.

# %%
publish("test_performance", tables.final_performance(ep))

# %% [markdown]
# ## Generalisation, Env1 → Env2 (Table 5.1)

# %%
publish("generalization", tables.generalization(ep))

# %% [markdown]
# ## Random starts (Table 5.2)

# %%
publish("random_starts", tables.random_starts(ep))

# %% [markdown]
# ## DDPG vs DRQN (Table 5.3)

# %%
publish("ddpg_vs_drqn", tables.ddpg_vs_drqn(ep))

# %% [markdown]
# ## Do the test episodes drive?
# From the kept poses of the final and transfer tests: steps in which the robot moved, the
# last step it moved at, and the share of episodes in which it stands still from the first
# tenth of the episode on (a policy stuck on a standing or blocked action); the distance
# driven and the heading turned through tell turning on the spot from standing still.
# `motion_runs` gives the same per run.

# %%
trajectories = runs.trajectories()
publish("motion", tables.motion(trajectories, ep))
publish("motion_runs", tables.motion(trajectories, ep, per_run=True))

# %% [markdown]
# ## The curiosity reward's k and α (§4.2.4, `k_tuning`)
# Final test per novelty distance k and bonus α, seeds summarised as above; empty unless
# the runs vary them.
# %%
grid = publish("curiosity_grid", tables.curiosity_grid(ep))
draw("curiosity_grid", figures.curiosity_grid(grid))
# %% [markdown]
# ## Convergence steps (Fig. 5.1c / 5.4d)
# First training step from which the success rate, smoothed over the last ``WINDOW``
# episodes, stays at 100 % to the end of training; empty when a run never gets there.

# %%
publish("convergence", tables.convergence(ep, window=WINDOW))

# %% [markdown]
# ## Learning curves (Fig. 5.1a/b, 5.4a/b)

# %%
for plan in sorted(ep["trained_on"].dropna().unique()):
    draw(f"learning_curves_{plan}", figures.learning_curves(runs, WINDOW, trained_on=plan))

# %% [markdown]
# ## Completeness over the test episode (Fig. 5.5a)

# %%
for plan in sorted(ep["trained_on"].dropna().unique()):
    draw(f"completeness_over_episode_{plan}", figures.completeness_over_episode(runs, plan))

# %% [markdown]
# ## Best trajectories of every method (Fig. 5.3, 5.7)

# %%
finals = ep[(ep["phase"] == "eval") & (ep["eval_set"] == "final")]
named = [p for p in finals["floorplan"].dropna().unique() if not generated_key(p)]
for plan in sorted(named):  # generated plans by the hundred: see the leaderboard
    draw(f"best_trajectories_{plan}", figures.best_trajectories(runs, plan))

# %% [markdown]
# ## Per-start trajectories on the transfer plans (Fig. 5.9, 5.12)

# %%
transfer = ep[(ep["phase"] == "eval") & (ep["eval_set"] == "transfer")]
for (method, plan), _ in transfer.groupby(["method", "floorplan"]):
    if generated_key(plan):
        continue
    draw(f"per_start_{method}_{plan}", figures.per_start_trajectories(runs, method, plan))

# %% [markdown]
# ## The final SLAM map of the best run

# %%
with_map = {r for r in finals["run"].unique() if runs.record(r, "best_eval_map.png")}
mapped = finals[finals["run"].isin(with_map)]
if len(mapped):
    best = mapped.sort_values("map_completeness", ascending=False).iloc[0]
    draw("final_map_best_run", figures.final_map(runs, best["run"]))

# %% [markdown]
# ## The unseen-plans leaderboard
# For every ``+experiment=unseen_plans`` sweep among the runs: success at C, path length to
# C, the paired path ratio to the nearest-frontier explorer (bootstrap 95 % CI, Wilcoxon p),
# failures, coverage against distance and each entrant's worst plans, in
# ``OUT/unseen_plans/`` (``OUT/unseen_plans/<sweep>/`` when there are several).

# %%
sweeps = leaderboard.find_sweeps(*RUNS)
for sweep in sweeps:
    where = OUT / "unseen_plans" / (sweep.name if len(sweeps) > 1 else "")
    board = leaderboard.write(sweep, where)
    outputs["tables"].append(str((where / "leaderboard").relative_to(OUT)))
    print(sweep)
    print(board.to_string(index=False))

# %% [markdown]
# ## The runs' records
# Each run's episode rows, the poses of its final and transfer tests and its best test's
# map go into ``OUT`` as well (``episodes/``, ``trajectories/``, ``maps/``), so the folder
# can be analysed again, alone or together with new runs, without the runs tree.

# %%
export_records(runs, OUT)

# %%
(OUT / "manifest.json").write_text(json.dumps(outputs, indent=2))
print(json.dumps(outputs, indent=2))
