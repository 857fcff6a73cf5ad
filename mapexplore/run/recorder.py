"""``RunDir``: the one writer of a run directory.

Every file a run leaves in its directory is written here: ``run.json`` (what the run is),
``episodes.csv`` (through :class:`~mapexplore.records.EpisodeWriter`),
``eval_trajectories.csv``, the best test episode's map (``best_eval_map*.png`` and ROS
``.pgm``/``.yaml``), its route on that map (``best_eval_route*.png``) and GIFs,
``eval_summary.csv``, ``summary.json``, the checkpoints ``latest.pt`` / ``best.pt`` with the
replay buffer beside them, and the scalar logs under ``logs/``. Jobs and phases hand it
result objects; evaluation itself writes nothing.

A directory that already holds a run is claimed with :meth:`RunDir.claim`: it refuses a
foreign or finished run unless ``resume=true`` asks for it, names the keys when the
training identity differs, and starts clean (saying so) when there is no checkpoint.
"""

from __future__ import annotations

import errno
import json
import logging
import math
import shutil
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from mapexplore.errors import CheckpointError, RunDirError
from mapexplore.records import EpisodeWriter
from mapexplore.run.identity import describe_difference, identity_hash, training_identity

log = logging.getLogger(__name__)

#: Files a run owns in its directory (Hydra's ``.hydra/``, its log and a sweep's
#: ``job_status.json`` are not the run's).
RUN_FILES = (
    "run.json",
    "episodes.csv",
    "eval_trajectories.csv",
    "eval_summary.csv",
    "summary.json",
    "latest.pt",
    "best.pt",
    "map.png",
    "map.pgm",
    "map.yaml",
    "trajectory.csv",
    "episode.gif",
)
RUN_GLOBS = ("best_eval*", "eval_*.gif", "replay-*", ".*.tmp", "logs")
#: The smallest side, in pixels, of a saved map image (cells are drawn as squares).
MAP_IMAGE_MIN_SIDE = 600


@dataclass
class Claim:
    """What :meth:`RunDir.claim` found: a clean start, a checkpoint to resume from, or a
    finished run (its summary)."""

    status: str  # fresh | resume | finished
    checkpoint: dict | None = None
    summary: dict | None = None


def _no_space(exc: OSError) -> bool:
    return exc.errno in (errno.ENOSPC, errno.EDQUOT)


class RunDir:
    """The run directory ``path`` and every file in it.

    Args:
        path: The directory (created on :meth:`claim`).
    """

    def __init__(self, path: Path | str) -> None:
        self.path = Path(path)

    # ------------------------------------------------------------------ claiming
    def holds_run(self) -> bool:
        """Whether any file of a run is here."""
        return any((self.path / f).exists() for f in RUN_FILES) or any(
            next(self.path.glob(g), None) is not None for g in RUN_GLOBS
        )

    def recorded_identity(self) -> dict | None:
        """The identity of the run here: ``run.json``'s, else that of ``latest.pt``'s config."""
        try:
            return json.loads((self.path / "run.json").read_text())["identity"]
        except (OSError, ValueError, KeyError):
            pass
        ckpt = self.path / "latest.pt"
        if ckpt.is_file():
            config = self.load_checkpoint(ckpt).get("config")
            return training_identity(config) if config else None
        return None

    def claim(self, kind: str, identity: dict, resume: bool) -> Claim:
        """Take the directory for a ``kind`` run (``train``, ``eval``, ``rollout``).

        Raises:
            RunDirError: the directory holds a run and ``resume`` is off, or it holds a run
                of another identity (the message names the keys that differ).
            CheckpointError: ``latest.pt`` is damaged or cannot resume.
        """
        if not self.holds_run():
            return self._start(kind, identity)
        finished = (self.path / "summary.json").is_file()
        if not resume:
            what = "a finished" if finished else "an unfinished"
            raise RunDirError(
                f"{self.path} already holds {what} run; resume=true continues it (with the "
                "same training config), or choose a new directory with hydra.run.dir=..."
            )
        theirs = self.recorded_identity()
        if theirs is not None and theirs != identity:
            raise RunDirError(
                f"{self.path} holds a run of another config, so resume=true cannot continue "
                f"it: {describe_difference(identity, theirs)}"
            )
        if finished:
            return Claim("finished", summary=json.loads((self.path / "summary.json").read_text()))
        ckpt = self.path / "latest.pt"
        if kind == "train" and ckpt.exists():
            return Claim("resume", checkpoint=self.load_resumable(ckpt))
        log.warning("no checkpoint in %s to resume from: starting the run clean", self.path)
        self.clear()
        return self._start(kind, identity)

    def _start(self, kind: str, identity: dict) -> Claim:
        self.path.mkdir(parents=True, exist_ok=True)
        self.write_json(
            "run.json",
            {"kind": kind, "identity_hash": identity_hash(identity), "identity": identity},
        )
        return Claim("fresh")

    def clear(self) -> None:
        """Remove every file of a run (not Hydra's files, nor a sweep's status)."""
        for name in RUN_FILES:
            (self.path / name).unlink(missing_ok=True)
        for pattern in RUN_GLOBS:
            for p in self.path.glob(pattern):
                shutil.rmtree(p) if p.is_dir() else p.unlink()

    # ------------------------------------------------------------------ files
    def write_json(self, name: str, data: dict) -> Path:
        """Write ``name`` atomically."""
        path = self.path / name
        self._atomic(path, lambda tmp: tmp.write_text(json.dumps(data, indent=2)))
        return path

    def write_summary(self, summary: dict) -> Path:
        return self.write_json("summary.json", summary)

    def _atomic(self, path: Path, write) -> None:
        tmp = path.with_name(f".{path.name}.tmp")
        try:
            write(tmp)
            tmp.replace(path)
        except OSError as exc:
            tmp.unlink(missing_ok=True)
            if _no_space(exc):
                raise RunDirError(
                    f"the disk is full: {path} could not be written"
                    + (" (the last good checkpoint is kept)" if path.suffix == ".pt" else "")
                ) from exc
            raise

    def episodes(self, term_names: list[str], plan: str, starts: list[str], seed: int, source=None):
        """The run's :class:`EpisodeWriter` for ``episodes.csv``."""
        return EpisodeWriter(self.path / "episodes.csv", term_names, plan, starts, seed, source)

    def episodes_for(self, env, seed: int):
        """:meth:`episodes` for ``env``'s plan, starts and reward terms."""
        from mapexplore.envs.factory import reward_terms

        plan, source = env.base_env.plan, env.base_env.source
        terms = reward_terms(env)
        return self.episodes(terms, plan.name, [s.name for s in plan.starts], seed, source)

    # ------------------------------------------------------------------ checkpoints
    def save_checkpoint(self, name: str, payload: dict, replay=None) -> None:
        """Write checkpoint ``name`` atomically; with ``replay`` (a replay buffer) also dump
        it beside the checkpoint, so the two always belong together. A full disk leaves the
        last good checkpoint and says so."""
        import torch

        if replay is not None:
            folder = f"replay-{payload['run_state']['frames']}"
            try:
                if not (self.path / folder).exists():
                    tmp = self.path / f".{folder}.tmp"
                    shutil.rmtree(tmp, ignore_errors=True)
                    replay.dumps(tmp)
                    tmp.replace(self.path / folder)
            except OSError as exc:
                shutil.rmtree(self.path / f".{folder}.tmp", ignore_errors=True)
                if _no_space(exc):
                    raise RunDirError(
                        "the disk is full: the replay buffer could not be written "
                        f"(the last good checkpoint {self.path / name} is kept)"
                    ) from exc
                raise
            payload = {**payload, "replay": folder}
        self._atomic(self.path / name, lambda tmp: torch.save(payload, tmp))
        if replay is not None:
            for old in self.path.glob("replay-*"):
                if old.name != payload["replay"]:
                    shutil.rmtree(old, ignore_errors=True)

    def load_checkpoint(self, path: Path | None = None) -> dict:
        """A checkpoint's contents; one clear message for a missing or damaged file."""
        import torch

        path = Path(path or self.path / "latest.pt")
        try:
            state = torch.load(path, weights_only=False, map_location="cpu")
        except FileNotFoundError as exc:
            raise CheckpointError(f"{path}: no such checkpoint") from exc
        except Exception as exc:  # truncated, empty, a directory, not a torch file
            raise CheckpointError(
                f"{path} is damaged or not a mapexplore checkpoint ({type(exc).__name__}); "
                "delete it (and resume=true starts the run clean) or restore it"
            ) from exc
        if not isinstance(state, dict) or "agent" not in state:
            raise CheckpointError(f"{path} is not a mapexplore checkpoint (no agent weights)")
        return state

    def load_resumable(self, path: Path) -> dict:
        """:meth:`load_checkpoint`, checked to hold everything a resume needs."""
        state = self.load_checkpoint(path)
        if "run_state" not in state:
            raise CheckpointError(f"{path} holds weights only; it cannot resume a run")
        replay = state.get("replay")
        if not replay or not (self.path / replay).is_dir():
            raise CheckpointError(
                f"{path} cannot resume: its replay buffer ({self.path / str(replay)}) is "
                "missing; delete latest.pt to start the run clean"
            )
        return state

    def load_replay(self, checkpoint: dict, buffer) -> None:
        buffer.loads(self.path / checkpoint["replay"])

    # ------------------------------------------------------------------ rolling back
    def scalar_lines(self) -> dict[str, int]:
        """Lines in each scalar log file now (a checkpoint records them)."""
        logs = self.path / "logs"
        return {
            str(p.relative_to(self.path)): len(p.read_text().splitlines())
            for p in logs.glob("**/scalars/**/*.csv")
        }

    def roll_back(
        self,
        writer: EpisodeWriter,
        episodes: dict[str, int],
        frames: int,
        scalar_lines: dict[str, int] | None = None,
    ) -> None:
        """Drop what was written after a checkpoint: episode rows past ``episodes``, their
        poses, and the scalar log lines past ``scalar_lines`` (the counts the checkpoint
        recorded; without them, the lines of steps past ``frames``)."""
        writer.truncate(episodes)
        self._keep_poses(episodes.get("eval", 0))
        for csv_path in (self.path / "logs").glob("**/scalars/**/*.csv"):
            lines = csv_path.read_text().splitlines(keepends=True)
            if scalar_lines is not None:
                kept = lines[: scalar_lines.get(str(csv_path.relative_to(self.path)), 0)]
            else:
                kept = [ln for ln in lines if ln.strip() and int(float(ln.split(",")[0])) <= frames]
            csv_path.write_text("".join(kept))

    def _keep_poses(self, eval_episodes: int) -> None:
        path = self.path / "eval_trajectories.csv"
        if not path.is_file():
            return
        lines = path.read_text().splitlines(keepends=True)
        kept = lines[:1] + [ln for ln in lines[1:] if int(ln.split(",")[2]) < eval_episodes]
        path.write_text("".join(kept))

    # ------------------------------------------------------------------ evaluations
    def record_evaluation(self, evaluation, writer: EpisodeWriter, env_steps: int, gif: str):
        """Write an :class:`~mapexplore.evaluation.Evaluation`: its episode rows, with
        ``files`` also its poses, best map and GIFs; return the rows."""
        plan = evaluation.plan
        writer.set_plan(plan.name, [s.name for s in plan.starts], evaluation.source)
        writer.eval_set = evaluation.eval_set
        rows, lines = [], []
        for ep in evaluation.episodes:
            new = writer.write_finished(
                ep.last, "eval", env_steps, end_reason=ep.end_reason, terms=evaluation.terms
            )
            if not new:
                continue
            rows += new
            ep.row = new[-1]
            lines += _pose_lines(ep.row, ep.poses, ep.completeness)
            if evaluation.files and gif == "all":
                self.save_gif(ep.plan or plan, ep, self.path / f"eval_{ep.row['episode']:04d}.gif")
        best = evaluation.best_episode()
        if evaluation.files and best is not None and lines:
            path = self.path / "eval_trajectories.csv"
            header = [] if path.exists() else ["floorplan,start,episode,t,x,y,yaw,map_completeness"]
            with open(path, "a") as f:
                f.write("\n".join(header + lines) + "\n")
            best_plan = best.plan or plan
            self.save_map(best_plan, best.traj, self.path / f"best_eval_map{evaluation.tag}")
            self.save_route(best_plan, best, self.path / f"best_eval_route{evaluation.tag}.png")
            if gif == "best":
                self.save_gif(best_plan, best, self.path / f"best_eval{evaluation.tag}.gif")
        return rows

    def save_map(self, plan, traj, stem: Path) -> None:
        """An episode's final SLAM map as ``<stem>.png`` and ROS ``<stem>.pgm``/``.yaml``."""
        self.save_ternary_map(traj["next", "slam_map"][-1].numpy(), plan, stem)

    @staticmethod
    def save_ternary_map(ternary: np.ndarray, plan, stem: Path) -> None:
        from PIL import Image

        from mapexplore.render import map_rgb
        from mapexplore.slam.grid import save_ros_map

        save_ros_map(ternary, plan.grid, stem)
        img = Image.fromarray(map_rgb(ternary)[::-1])
        scale = max(1, math.ceil(MAP_IMAGE_MIN_SIDE / max(1, min(img.size))))
        img.resize((img.width * scale, img.height * scale), Image.NEAREST).save(
            stem.with_suffix(".png")
        )

    @staticmethod
    def save_route(plan, episode, path: Path) -> None:
        """One episode's whole route drawn on its final SLAM map, as a still (the GIF's last
        frame without the rays), named with its start, episode and path length."""
        from PIL import Image

        from mapexplore.render import render_frame

        row, poses = episode.row, episode.poses
        text = (
            f"{row['floorplan']} {row['start']} {row['episode']}: "
            f"{float(row['trajectory_length_m']):.1f} m, completeness "
            f"{float(row['map_completeness']):.3f}"
        )
        last = episode.traj["next", "slam_map"][-1].numpy()
        g = plan.grid
        scale = max(40.0, MAP_IMAGE_MIN_SIDE / (min(g.width, g.height) * g.resolution))
        frame = render_frame(plan, last, poses[-1], None, poses, scale=scale, text=text)
        Image.fromarray(frame).save(path)

    @staticmethod
    def save_gif(plan, episode, path: Path) -> None:
        """An animation of one episode (at most ~150 frames)."""
        from mapexplore.render import render_frame, save_animation

        traj, poses, row = episode.traj, episode.poses, episode.row
        maps, scans = traj["next", "slam_map"].numpy(), traj["next", "scan"].numpy()
        every = max(1, len(maps) // 150)
        frames = [
            render_frame(
                plan,
                maps[t],
                poses[t + 1],
                scans[t],
                poses[: t + 2],
                text=f"{row['start']} {row['episode']}  t={t + 1}",
            )
            for t in range(0, len(maps), every)
        ]
        save_animation(frames, path, fps=10)

    def write_eval_table(self, rows: list[dict], algo: str) -> None:
        """``eval_summary.csv``: per plan and start, of evaluation ``rows``; logged too."""
        from mapexplore.evaluation import format_table, summary_table

        table = summary_table(rows)
        table.to_csv(self.path / "eval_summary.csv", index=False)
        log.info("evaluation of %s:\n%s", algo, format_table(table))

    # ------------------------------------------------------------------ scalar logs
    def make_logger(self, spec: dict):
        """The TorchRL logger of a ``conf/logger/*.yaml`` spec (``None`` for ``logger=none``),
        writing into this directory unless the spec names another."""
        from hydra.utils import instantiate

        if spec.get("_target_") is None:
            return None
        spec = dict(spec)
        for key in ("log_dir", "save_dir"):
            if key in spec and spec[key] is None:
                spec[key] = str(self.path)
        return instantiate(spec)


def log_scalars(logger, values: dict[str, Any], step: int) -> None:
    """Log the finite values of ``values`` at ``step`` (nothing without a logger)."""
    if logger is None:
        return
    for key, value in values.items():
        if value is not None and np.isfinite(value):
            logger.log_scalar(key, float(value), step=step)


def close_logger(logger) -> None:
    experiment = getattr(logger, "experiment", None)
    if experiment is not None and hasattr(experiment, "finish"):
        experiment.finish()


def _pose_lines(row: dict, poses: np.ndarray, completeness: list[float]) -> list[str]:
    return [
        f"{row['floorplan']},{row['start']},{row['episode']},{t},{x:.4f},{y:.4f},{a:.4f},{c:.5f}"
        for t, ((x, y, a), c) in enumerate(zip(poses, completeness, strict=True))
    ]
