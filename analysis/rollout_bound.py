"""How much shorter a route better goal choices give when the future is known: the
nearest-frontier explorer improved by rollout, with the simulator as its oracle.

    python analysis/rollout_bound.py --family rooms --count 10 \
        --out analysis/results/explorer/rollout_bound [--set env.lidar.max_range=2]

At every decision the rollout explorer tries each of the ``k`` nearest goals in a copy of the
whole simulation (env, SLAM map, noise generators, explorer), drives the rest of the episode
there with the nearest goal at every later decision, and takes the goal whose copy reached C
on the shortest path (Bertsekas's rollout algorithm, with nearest frontier as its base
policy). It sees the unseen part of the plan through the copies, which no explorer can: its
path over nearest frontier's shows how much route one better choice at each decision holds,
given perfect foresight. With ``k = 1`` it is nearest frontier, step for step.

The copies share the episode's noise (sensor, odometry, SLAM), so they foresee that too.
With ``--fresh-noise`` each choice's copies draw their noise anew (one draw for all the
goals of a choice, :func:`reseed`) while the episode keeps its own: the choice then
foresees the plan, not the noise. Rows say which (``noise``: ``shared`` or ``fresh``).

The protocol is the hand scores' (``analysis/hand_scores.py``): the unseen-plans benchmark's
sensor and T, the first start, one episode, on the first ``count`` plans of the family's
``val`` split. Writes ``episodes.csv`` (one row per ``k`` and plan: success, path, decisions,
rollouts) and ``README.md`` (each ``k``'s path over nearest frontier's on the plans both
mapped, with a paired bootstrap 95 % interval, read from ``episodes.csv``).
``--set KEY=VALUE`` changes the benchmark's config for every ``k`` (such as the lidar's
range); the changes are kept in ``protocol.json``, and ``--resume`` or ``--page-only`` refuse
a folder made with others.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import pandas as pd
import torch

sys.path.insert(0, str(Path(__file__).resolve().parent))
from hand_scores import HandScore, paired_ratio

from mapexplore.envs.decision import GoalExplorer


class Scripted(GoalExplorer):
    """A goal explorer that takes the goals of ``script`` first, then the nearest goal; or,
    with ``hook`` set, asks it at each choice. ``before(env, td)``, when set, is called
    before each step."""

    script: list[int]
    hook = before = None

    def choose(self, cands) -> int:
        self.decisions += 1
        if self.hook is not None:
            return self.hook(cands)
        return self.script.pop(0) if self.script else 0

    def __getstate__(self) -> dict:
        return {**self.__dict__, "hook": None, "before": None}


def drive(env, explorer: Scripted, td, steps: int):
    """Step ``explorer`` in ``env`` from ``td`` until the episode ends (as the evaluation's
    :func:`~mapexplore.evaluation.run_episode` does); returns ``(success, path_m)``."""
    from mapexplore.envs.episode import episode_values

    last = None
    for _ in range(steps):
        if explorer.before is not None:
            explorer.before(env, td)
        explorer(td)
        if explorer.finished:
            break
        td = env.step(td)
        last = td.get("next")
        if last.get("done").any():
            break
        td = env.step_mdp(td)
    if last is None:
        return False, 0.0
    totals = episode_values(last.get("episode"))
    return bool(totals["success"]), float(totals["trajectory_length_m"])


def reseed(env, entropy) -> int:
    """Give every numpy generator held by ``env`` and what it holds a new stream from
    ``entropy``: the noise from here on is drawn anew (the plan and the past stay). Returns
    how many generators it replaced."""
    import numpy as np

    streams = np.random.SeedSequence(entropy)
    stack, seen, count = [env], set(), 0
    while stack:
        obj = stack.pop()
        if id(obj) in seen or isinstance(obj, (torch.Tensor, np.ndarray, str, bytes, type)):
            continue
        seen.add(id(obj))
        if isinstance(obj, (list, tuple)):
            stack.extend(obj)
            continue
        items = obj if isinstance(obj, dict) else getattr(obj, "__dict__", None)
        for key, value in (items or {}).items():
            if isinstance(value, np.random.Generator):
                items[key] = np.random.default_rng(streams.spawn(1)[0])
                count += 1
            else:
                stack.append(value)
    return count


class Rollout:
    """The rollout choice over the ``k`` nearest goals of ``explorer`` (module docstring);
    with ``fresh`` set, each choice's copies draw their noise anew from ``seed``."""

    def __init__(self, explorer: Scripted, k: int, steps: int, fresh: bool = False,
                 seed: int = 0) -> None:  # fmt: skip
        self.explorer, self.k, self.steps, self.rollouts = explorer, int(k), int(steps), 0
        self.fresh, self.seed = bool(fresh), int(seed)
        explorer.hook, explorer.before = self.choose, self.before

    def before(self, env, td) -> None:
        """Keep the explorer as it is before this step; the env and ``td`` do not change
        until the step, so they are copied only when a choice needs them."""
        from mapexplore.run.training import dump_snapshot

        self.env, self.td, self.made, self.snap = env, td, [], None
        self.explorer_blob = dump_snapshot(self.explorer)

    def choose(self, cands) -> int:
        from mapexplore.run.training import dump_snapshot, load_snapshot

        n, best, best_key = min(self.k, len(cands.goals)), 0, None
        for j in range(n if n > 1 else 0):
            if self.snap is None:
                self.snap = dump_snapshot((self.env, self.td))
            env, td = load_snapshot(self.snap)
            if self.fresh:  # one draw for every goal of this choice
                reseed(env, [self.seed, self.explorer.decisions, len(self.made)])
            explorer = load_snapshot(self.explorer_blob)
            explorer.script = [*self.made, j]  # this step's earlier choices, then j
            success, path = drive(env, explorer, td, self.steps)
            self.rollouts += 1
            if best_key is None or (not success, path) < best_key:
                best, best_key = j, (not success, path)
        self.made.append(best)
        return best


def make(cfg, params, plan: str):
    """The control env on ``plan`` and a scripted nearest-goal explorer, seeded as the
    evaluation seeds a test (:func:`~mapexplore.evaluation.evaluate_on`), and T + 1."""
    from omegaconf import OmegaConf

    from mapexplore.agents.goal_dqn import GoalDQNAgent
    from mapexplore.evaluation import episode_steps
    from mapexplore.floorplan.sources import open_source

    c = OmegaConf.merge(cfg, {"env": {"floorplan": plan, "start": "first", "num_envs": None}})
    c = OmegaConf.merge(c, {"episode": {"max_steps": episode_steps(c, open_source(plan).plan)}})
    agent = type("Nearest", (), {"scorer": HandScore("nearest", 0.0, params.max_candidates)})()
    seed = int(c.seed) + 10_000
    env, explorer = GoalDQNAgent.test_env(c, params, agent, seed)
    env.set_seed(seed)
    explorer.__class__ = Scripted
    explorer.script = []
    return env, explorer, int(c.episode.max_steps) + 1


def config(overrides: list[str] | tuple[str, ...] = ()):
    """The unseen-plans benchmark's config with ``algo=goal_dqn`` and ``overrides`` (Hydra's
    ``KEY=VALUE``), and the algo's params read from it (so ``algo.*`` overrides apply)."""
    from hydra import compose, initialize_config_dir
    from omegaconf import OmegaConf

    from mapexplore.__main__ import CONFIG_PATH
    from mapexplore.config import register_resolvers
    from mapexplore.policies import agent_classes

    register_resolvers()
    with initialize_config_dir(config_dir=CONFIG_PATH, version_base="1.3"):
        cfg = compose("config", overrides=["+experiment=unseen_plans", "algo=goal_dqn", *overrides])
    _, _, params = agent_classes(OmegaConf.to_container(cfg.algo, resolve=True), "algo")
    return cfg, params


def run(family: str, count: int, ks, out: Path | None = None, done=None,
        overrides=(), fresh: bool = False) -> pd.DataFrame:  # fmt: skip
    """The episodes, with the benchmark's config changed by ``overrides`` (and the copies'
    noise drawn anew with ``fresh``); each row is written to ``out`` (a CSV) as soon as it is
    made. The rows of ``done`` (a frame of earlier rows) are kept, and their
    ``(k, plan, noise)`` not run again."""
    from torchrl.envs.utils import ExplorationType, set_exploration_type

    torch.set_num_threads(1)
    cfg, params = config(overrides)
    rows = [] if done is None else with_noise(done).to_dict("records")
    have = {(r["k"], r["floorplan"], r["noise"]) for r in rows}
    for i in range(count):
        plan = f"gen:{family}/val/{i}"
        for k in ks:
            noise = "fresh" if fresh and k > 1 else "shared"
            if (k, plan, noise) in have:
                continue
            env, explorer, steps = make(cfg, params, plan)
            chooser = Rollout(explorer, k, steps, noise == "fresh", int(cfg.seed) + i)
            with torch.no_grad(), set_exploration_type(ExplorationType.DETERMINISTIC):
                explorer.reset()
                success, path = drive(env, explorer, env.reset(), steps)
            rows.append({"k": k, "floorplan": plan, "success": int(success),
                         "path_m": round(path, 4), "decisions": explorer.decisions,
                         "rollouts": chooser.rollouts, "noise": noise})  # fmt: skip
            print(rows[-1], flush=True)
            if out is not None:
                pd.DataFrame(rows).to_csv(out, index=False)
    return pd.DataFrame(rows)


def with_noise(episodes: pd.DataFrame) -> pd.DataFrame:
    """``episodes`` with their ``noise`` column (rows made before it: ``shared``)."""
    if "noise" not in episodes:
        episodes = episodes.assign(noise="shared")
    return episodes.fillna({"noise": "shared"})


def page(episodes: pd.DataFrame, family: str, overrides=()) -> str:
    episodes = with_noise(episodes)
    ref = episodes[episodes["k"] == 1].set_index("floorplan")
    changed = [f"The benchmark's config changed by `{' '.join(overrides)}`."] if overrides else []
    lines = [
        f"# Rollout with foresight on `{family}` val plans",
        "",
        "Made by `analysis/rollout_bound.py` (see its docstring for the protocol); one episode",
        "per plan, the first plans of the split in order, so each interval is over plans.",
        "`k = 1` is nearest frontier; rollouts: the mean number of copies driven a plan;",
        "noise: whether the copies share the episode's noise or draw their own.",
        *changed,
        "",
        "| k (goals tried) | noise | plans | at C | path / nearest frontier's (95 % CI) "
        "| rollouts |",
        "| --- | --- | --- | --- | --- | --- |",
    ]
    for (k, noise), t in episodes.groupby(["k", "noise"]):
        if k == 1:
            continue
        t = t.set_index("floorplan")
        r, lo, hi = paired_ratio(t, ref)
        lines.append(
            f"| {k} | {noise} | {len(t)} | {int(t['success'].sum())}/{len(t)} | "
            f"{r:.3f} ({lo:.3f}–{hi:.3f})"
            f" | {t['rollouts'].mean():.0f} |"
        )
    lines += per_plan(episodes, ref)
    return "\n".join(lines) + "\n"


def per_plan(episodes: pd.DataFrame, ref: pd.DataFrame) -> list[str]:
    """Where a ``k`` ran with both noises: each plan's path over nearest frontier's with
    each, side by side (page lines; none otherwise)."""
    lines = []
    for k, t in episodes[episodes["k"] > 1].groupby("k"):
        wide = t.pivot(index="floorplan", columns="noise", values="path_m")
        if not {"shared", "fresh"} <= set(wide.columns):
            continue
        wide = wide.dropna()
        base = ref.loc[wide.index, "path_m"]
        lines += ["", f"k = {k}, path / nearest frontier's on the plans run with both noises:",
                  "", "| plan | shared noise | fresh noise |", "| --- | --- | --- |"]  # fmt: skip
        for plan, r in wide.div(base, axis=0).iterrows():
            lines.append(f"| {plan} | {r['shared']:.3f} | {r['fresh']:.3f} |")
        total = wide.sum() / base.sum()
        lines.append(f"| all ({len(wide)}) | {total['shared']:.3f} | {total['fresh']:.3f} |")
    return lines


def add_output_args(parser: argparse.ArgumentParser) -> None:
    """``--out``, ``--page-only`` and ``--resume``, for a script that writes
    ``OUT/FAMILY/episodes.csv`` row by row and a page from it."""
    parser.add_argument("--out", type=Path, required=True)
    parser.add_argument("--page-only", action="store_true", help="rebuild README.md only")
    parser.add_argument(
        "--resume", action="store_true", help="keep the rows of episodes.csv and run the rest"
    )


def output(parser: argparse.ArgumentParser, args) -> tuple[Path, pd.DataFrame | None]:
    """The family's folder (made unless ``--page-only``) and, with ``--resume``, the rows it
    holds; a parser error when ``--resume`` or ``--page-only`` finds no episodes file."""
    out = args.out / args.family
    if (args.resume or args.page_only) and not (out / "episodes.csv").is_file():
        flag = "--resume" if args.resume else "--page-only"
        parser.error(f"{flag} reads {out / 'episodes.csv'}, which does not exist")
    if not args.page_only:
        out.mkdir(parents=True, exist_ok=True)
    return out, pd.read_csv(out / "episodes.csv") if args.resume else None


def add_set_arg(parser: argparse.ArgumentParser) -> None:
    """``--set KEY=VALUE`` (repeatable): changes to the benchmark's config."""
    parser.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="a change to the benchmark's config, e.g. env.lidar.max_range=2 (repeatable)",
    )


def hold_protocol(parser: argparse.ArgumentParser, out: Path, changes: list[str],
                  reads: bool, writes: bool) -> None:  # fmt: skip
    """Keep ``--set``'s ``changes`` in ``out/protocol.json``: a parser error when rows are
    read (``reads``) that were made with other changes; written when rows are made."""
    protocol = out / "protocol.json"
    if reads:
        held = json.loads(protocol.read_text())["set"] if protocol.is_file() else []
        if held != changes:
            made, asked = " ".join(held) or "(none)", " ".join(changes) or "(none)"
            parser.error(f"{out} was made with --set {made}, not {asked}")
    if writes:
        protocol.write_text(json.dumps({"set": changes}) + "\n")


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--family", default="rooms")
    parser.add_argument("--count", type=int, default=10)
    parser.add_argument("--k", default="1,3", help="goals tried at a decision (comma-separated)")
    parser.add_argument(
        "--fresh-noise", action="store_true", help="the copies draw their noise anew"
    )
    add_output_args(parser)
    add_set_arg(parser)
    args = parser.parse_args(argv)
    ks = sorted({int(k) for k in args.k.split(",")} | {1})
    out, done = output(parser, args)
    hold_protocol(parser, out, args.set, done is not None or args.page_only, not args.page_only)
    if not args.page_only:
        run(args.family, args.count, ks, out / "episodes.csv", done, args.set, args.fresh_noise)
    episodes = pd.read_csv(out / "episodes.csv")
    (out / "README.md").write_text(page(episodes, args.family, args.set))


if __name__ == "__main__":
    main()
