"""Run records: ``episodes.csv`` rows, one per finished episode (the contract analysis reads).

Columns: ``phase`` (train/eval), ``episode``, ``env_steps`` (training frames so far),
``map_completeness`` (fraction), ``success``, ``end_reason``, ``reward``, one
``reward_<term>`` per reward term, ``crash_steps``, ``trajectory_length_m``, ``actions``,
``floorplan``, ``start``, ``seed``, ``wall_time_s``, ``eval_set`` (eval rows: ``periodic``
during training, ``final`` for the thesis's final test from the training start, ``transfer``
for ``eval.plans``; empty for train rows), ``pose_error_m`` (mean distance of the SLAM
pose from the true pose over the episode; 0 with the ground-truth mapper), ``n_eff_min``
(the particle filter's smallest effective sample size in the episode; 1 without one).
"""

from __future__ import annotations

import csv
import time
from pathlib import Path

from tensordict import TensorDictBase

BASE_COLUMNS = [
    "phase",
    "episode",
    "env_steps",
    "map_completeness",
    "success",
    "end_reason",
    "reward",
]
TAIL_COLUMNS = [
    "crash_steps",
    "trajectory_length_m",
    "actions",
    "floorplan",
    "start",
    "seed",
    "wall_time_s",
    "eval_set",
    "pose_error_m",
    "n_eff_min",
]


class EpisodeWriter:
    """Append episode rows to ``episodes.csv`` (flushed per row, so a killed run keeps them).

    Args:
        path: The CSV file; created with a header if missing.
        term_names: The reward terms, for the ``reward_<term>`` columns.
        floorplan: Plan name written in every row.
        start_names: Start names indexed by the env's ``start_id``.
        seed: Run seed written in every row.
        source: The env's plan source; when its plans vary, each row names the plan its
            ``plan_id`` says (:meth:`PlanSource.describe`) and that plan's start.

    Training rows and test rows each have their plan: :meth:`set_plan` changes the test's.
    """

    def __init__(
        self,
        path: Path,
        term_names: list[str],
        floorplan: str,
        start_names: list[str],
        seed: int,
        source=None,
    ) -> None:
        self.path = Path(path)
        self.columns = [*BASE_COLUMNS, *(f"reward_{t}" for t in term_names), *TAIL_COLUMNS]
        self.term_names, self.seed = list(term_names), seed
        varying = source if source is not None and source.varies else None
        self._plans = {
            phase: (floorplan, list(start_names), varying) for phase in ("train", "eval")
        }
        self.t0 = time.time()
        self.count = {"train": 0, "eval": 0}
        self.eval_set = "final"  # what the next eval rows are (set by the evaluation)
        new = not self.path.exists()
        self._file = open(self.path, "a", newline="")
        self._csv = csv.DictWriter(self._file, fieldnames=self.columns)
        if new:
            self._csv.writeheader()
            self._file.flush()

    def truncate(self, counts: dict[str, int]) -> None:
        """Keep only the first ``counts[phase]`` rows of each phase (resuming a run from a
        checkpoint drops the rows written after it, so none is lost or doubled)."""
        self._file.close()
        with open(self.path, newline="") as f:
            rows = list(csv.DictReader(f))
        kept, seen = [], {"train": 0, "eval": 0}
        for row in rows:
            phase = row["phase"]
            if seen.get(phase, 0) < counts.get(phase, 0):
                kept.append(row)
                seen[phase] = seen.get(phase, 0) + 1
        with open(self.path, "w", newline="") as f:
            out = csv.DictWriter(f, fieldnames=self.columns)
            out.writeheader()
            out.writerows(kept)
        self.count = {"train": seen.get("train", 0), "eval": seen.get("eval", 0)}
        self._file = open(self.path, "a", newline="")
        self._csv = csv.DictWriter(self._file, fieldnames=self.columns)

    def set_plan(self, floorplan: str, start_names: list[str], source=None) -> None:
        """Test rows from now on are measured on ``floorplan`` (or, for a ``source`` whose
        plans vary, on the plan each row's ``plan_id`` names)."""
        varying = source if source is not None and source.varies else None
        self._plans["eval"] = (floorplan, list(start_names), varying)

    def plan_of(self, phase: str, step: TensorDictBase) -> tuple[str, str]:
        """The plan and start names of the episode that ``step`` ended."""
        floorplan, starts, source = self._plans[phase]
        if source is not None:
            floorplan, starts = source.describe(int(step.get("plan_id").item()))
        start_id = int(step.get("start_id").item())
        return floorplan, starts[start_id] if 0 <= start_id < len(starts) else "random"

    def write_finished(
        self,
        data: TensorDictBase,
        phase: str,
        env_steps: int,
        end_reason: str | None = None,
        terms=None,
    ) -> list[dict]:
        """Write a row for every step of ``data`` that ended an episode; return the rows.

        ``end_reason`` overrides the reason read from the episode (``success`` or
        ``truncated``) for a policy that stopped it itself (``no_frontier``). ``terms`` are
        the reward terms of the env that made ``data`` (default: this writer's); a column
        ``reward_<term>`` of a term that env does not pay is left blank (``goal_dqn``'s
        control-level tests).
        """
        from mapexplore.envs.episode import episode_values

        done = data.get(("next", "done")).reshape(-1)
        if not done.any():
            return []
        nxt = data.get("next").reshape(-1)[done]
        terms = self.term_names if terms is None else list(terms)
        rows = []
        for i in range(nxt.shape[0]):
            ep = episode_values(nxt[i].get("episode"), terms)
            floorplan, start = self.plan_of(phase, nxt[i])
            success = bool(ep["success"])
            row = {
                "phase": phase,
                "episode": self.count[phase],
                "env_steps": env_steps,
                "map_completeness": round(ep["map_completeness"], 6),
                "success": int(success),
                "end_reason": end_reason or ("success" if success else "truncated"),
                "reward": round(ep["reward"], 6),
                **{
                    f"reward_{t}": round(ep[f"reward_{t}"], 6) if f"reward_{t}" in ep else ""
                    for t in self.term_names
                },
                "crash_steps": int(ep["crash_steps"]),
                "trajectory_length_m": round(ep["trajectory_length_m"], 4),
                "actions": int(ep["actions"]),
                "floorplan": floorplan,
                "start": start,
                "seed": self.seed,
                "wall_time_s": round(time.time() - self.t0, 2),
                "eval_set": self.eval_set if phase == "eval" else "",
                "pose_error_m": round(ep["pose_error_m"], 4),
                "n_eff_min": round(ep["n_eff_min"], 2),
            }
            self.count[phase] += 1
            self._csv.writerow(row)
            rows.append(row)
        self._file.flush()
        return rows

    def close(self) -> None:
        self._file.close()
