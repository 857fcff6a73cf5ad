"""A training run in phases: train → final test → transfer tests.

:class:`TrainingRun` orchestrates, as TorchRL's ``sota-implementations`` do: collect → store
→ update → maybe test → log, with every object from a ``make_*`` below. Its progress is a
:class:`~mapexplore.run.state.RunState`; each periodic test ends with a full checkpoint
(agent, optimisers, replay buffer, RNG, and a snapshot of the env and the collector's
carrier), so a killed run resumes mid-episode exactly where the checkpoint left it. The
run's files are written by its :class:`~mapexplore.run.recorder.RunDir`.
"""

from __future__ import annotations

import hashlib
import io
import logging
import os
import pickle
import random
import signal
import time
import weakref
from dataclasses import dataclass
from functools import cache
from pathlib import Path
from typing import Any

import numpy as np
import torch
from omegaconf import DictConfig, OmegaConf
from torchrl.collectors import Collector
from torchrl.envs import TransformedEnv
from tqdm import tqdm
from tqdm.contrib.logging import logging_redirect_tqdm

from mapexplore.errors import ConfigError, TrainingError
from mapexplore.evaluation import eval_plans, evaluate, evaluate_on, mean_of, per_plan
from mapexplore.policies import AgentSource, agent_classes, check_checkpoint, pick_device
from mapexplore.run.identity import training_identity
from mapexplore.run.recorder import Claim, RunDir, close_logger, log_scalars
from mapexplore.run.state import RunState

log = logging.getLogger("mapexplore.train")

#: Environment variable: kill the process (SIGKILL) right after the full checkpoint at this
#: frame count, so that tests of resuming stop a run at a known point.
KILL_AFTER_CHECKPOINT = "MAPEXPLORE_KILL_AFTER_CHECKPOINT"

#: What a transition keeps in the replay buffer.
KEEP = (
    "observation",
    "action",
    ("next", "observation"),
    ("next", "reward"),
    ("next", "done"),
    ("next", "terminated"),
    "steps_to_next_obs",  # n-step returns (algo.n_steps > 1)
)
#: What recurrent agents also need: their state, reset flags and trajectory ids.
#: The action mask of agents over masked choices (goal_dqn), for the target's max.
MASK_KEYS = ("action_mask", ("next", "action_mask"))
RECURRENT_KEYS = (
    "is_init",
    ("next", "is_init"),
    "recurrent_state_h",
    "recurrent_state_c",
    ("next", "recurrent_state_h"),
    ("next", "recurrent_state_c"),
    ("collector", "traj_ids"),
    ("next", "truncated"),
    "step_count",
)


def mean_path_at_c(rows: list[dict]) -> float | None:
    """Mean path (m) of the test episodes that reached C; ``None`` when none did."""
    return mean_of([r for r in rows if r["success"]], "trajectory_length_m")


def score_test(rows: list[dict], best_by: str) -> float:
    """How good a test is, higher better (``train.best_by``); -1 for no rows.

    ``completeness``: the mean completeness. ``path``: the number of episodes at C, then the
    shorter mean path of those: ``n + 1 / (1 + path)``, so one more episode at C always wins.
    """
    if not rows:
        return -1.0
    if best_by == "completeness":
        return float(mean_of(rows, "map_completeness"))
    path = mean_path_at_c(rows)
    return float(sum(bool(r["success"]) for r in rows) + (0.0 if path is None else 1 / (1 + path)))


@dataclass
class Parts:
    """The objects a training run is made of (see :func:`make_parts`)."""

    name: str
    agent_cls: type
    params: Any
    agent: Any
    env: Any
    eval_env: Any
    obs_dim: int
    buffer: Any
    multistep: Any
    device: torch.device
    eval_policy: Any = None  # what tests run in eval_env (default: the agent's)

    def __post_init__(self) -> None:
        if self.eval_policy is None:
            self.eval_policy = self.agent.eval_policy


def make_train_env(cfg: DictConfig, agent_cls, params, seed: int, num_envs: int | None, **kw):
    """The env of ``cfg`` prepared for the agent (action mapping, recurrent primers)."""
    from torchrl.envs import InitTracker

    from mapexplore.envs.factory import make_env

    if hasattr(agent_cls, "build_env"):  # an agent with an env of its own (goal decisions)
        return agent_cls.build_env(cfg, params, seed, num_envs, kw.get("emit_map", False))
    env = agent_cls.prepare_env(make_env(cfg, seed=seed, num_envs=num_envs, **kw), params)
    env.append_transform(InitTracker())  # recurrent policies read is_init
    return env


def make_parts(cfg: DictConfig, seed: int, device: torch.device) -> Parts:
    """Agent, training env (``train.num_envs`` robots), test env (one robot, its own seed),
    replay buffer and the n-step post-processor of ``cfg``."""
    from torchrl.data.postprocs import MultiStep

    name, agent_cls, params = agent_classes(
        OmegaConf.to_container(cfg.algo, resolve=True), "algo.name"
    )
    env = make_train_env(cfg, agent_cls, params, seed, int(cfg.train.num_envs))
    single = OmegaConf.merge(cfg, {"env": {"num_envs": None}})
    if cfg.train.val_floorplan is not None:  # periodic tests on held-out plans, first starts
        val = {"floorplan": cfg.train.val_floorplan, "start": "first"}
        single = OmegaConf.merge(single, {"env": val})
    obs_dim = env.observation_spec["observation"].shape[-1]
    agent = agent_cls(obs_dim, env.action_spec, params, device)
    agent.eval_policy.eval()
    tester = None
    if hasattr(agent_cls, "test_env"):  # tested at the control level (goal decisions)
        eval_env, tester = agent_cls.test_env(single, params, agent, seed + 10_000)
    else:
        eval_env = make_train_env(single, agent_cls, params, seed + 10_000, None, emit_map=True)
    buffer = agent.make_buffer(min(params.buffer_size, int(cfg.budget.frames)), device)
    # n-step returns: TorchRL's MultiStep sums n discounted rewards per transition and the
    # value estimator discounts the bootstrap by gamma ** steps_to_next_obs
    n_steps = int(getattr(params, "n_steps", 1))
    multistep = MultiStep(params.gamma, n_steps) if n_steps > 1 else None
    return Parts(
        name, agent_cls, params, agent, env, eval_env, obs_dim, buffer, multistep, device, tester
    )


class _Pickler(pickle.Pickler):
    """Pickles weak references (TorchRL's links from transforms to their parents and from
    an env to its collector) as ``None``; :func:`load_snapshot` links them again."""

    def persistent_id(self, obj):
        return "weakref" if isinstance(obj, weakref.ReferenceType) else None


class _Unpickler(pickle.Unpickler):
    def persistent_load(self, pid):
        return None


@cache
def code_fingerprint() -> str:
    """A hash of the package's simulation code (everything but the analysis): a pickled
    env snapshot is only loaded by the code that wrote it."""
    root = Path(__file__).resolve().parents[1]
    digest = hashlib.sha1()
    for path in sorted(root.rglob("*.py")):
        rel = path.relative_to(root)
        if rel.parts[0] != "analysis":
            digest.update(str(rel).encode() + b"\0" + path.read_bytes())
    return digest.hexdigest()


def dump_snapshot(obj) -> bytes:
    buf = io.BytesIO()
    _Pickler(buf).dump(obj)
    return buf.getvalue()


def load_snapshot(blob: bytes):
    """What :func:`dump_snapshot` pickled, every env in it relinked (:func:`relink`)."""
    obj = _Unpickler(io.BytesIO(blob)).load()
    for item in obj if isinstance(obj, tuple) else (obj,):
        if isinstance(item, TransformedEnv):
            relink(item)
    return obj


def relink(env) -> None:
    """Link an unpickled env's transforms to their parents again."""
    env._collector = None
    links = [(env.transform, env)]
    while links:
        child, parent = links.pop()
        if getattr(child, "_container", None) is None:
            child.set_container(parent)
        links += [(t, child) for t in getattr(child, "transforms", [])]


class ResumableCollector(Collector):
    """TorchRL's :class:`~torchrl.collectors.Collector` that can start from a snapshot of
    its env and carrier (:meth:`snapshot`) instead of a reset, so that a resumed run goes
    on mid-episode as if it had never stopped. Built with :meth:`from_snapshot`."""

    _resume: tuple | None = None

    @classmethod
    def from_snapshot(cls, blob: bytes | None, env, *args, **kwargs) -> ResumableCollector:
        """A collector over ``env``, or over the env and carrier of snapshot ``blob``."""
        if blob is None:
            return cls(env, *args, **kwargs)
        restored, carrier, pool = load_snapshot(blob)
        collector = cls.__new__(cls)
        collector._resume = (carrier, pool)
        collector.__init__(restored, *args, **kwargs)
        return collector

    def _make_carrier(self) -> None:
        if self._resume is None:
            return super()._make_carrier()
        carrier, pool = self._resume
        self._resume = None
        self._carrier = carrier
        self._carrier_has_no_device = (
            self.policy_device != self.env_device or self.env_device is None
        )
        if pool is not None:
            self._traj_pool.load_state_dict(pool)

    def snapshot(self) -> bytes:
        """The env's whole state (physics, sensors, maps, reward memory, its RNG), the
        carrier and the trajectory-id pool, pickled."""
        pool = self._traj_pool.state_dict() if self.track_traj_ids else None
        return dump_snapshot((self.env, self._carrier, pool))


def worker_collector(cfg: DictConfig, p: Parts, seed: int, kw: dict):
    """TorchRL's collector over ``train.workers`` processes (``train.collector``):
    ``multi`` (:class:`~torchrl.collectors.MultiSyncCollector`, on this machine) or ``ray``
    (:class:`~torchrl.collectors.distributed.RayCollector`, on a Ray cluster or a local one).
    Each worker builds its own env of ``train.num_envs`` robots with its own seed; a batch
    is ``budget.frames_per_batch`` frames from all of them. A snapshot of envs in other
    processes is not kept: a resumed run's robots start new episodes."""
    from functools import partial

    workers, n = int(cfg.train.workers), int(cfg.train.num_envs)
    if kw["frames_per_batch"] % (workers * n):
        raise ConfigError(
            f"budget.frames_per_batch={kw['frames_per_batch']} must be a multiple of "
            f"train.workers x train.num_envs = {workers * n}"
        )
    fns = [
        partial(make_train_env, cfg, p.agent_cls, p.params, seed + 1_000_003 * (w + 1), n)
        for w in range(workers)
    ]
    if str(cfg.train.collector) == "multi":
        from torchrl.collectors import MultiSyncCollector

        return MultiSyncCollector(fns, p.agent.explore, cat_results=0, **kw)
    try:
        import ray  # noqa: F401
        from torchrl.collectors.distributed import RayCollector
    except ImportError as exc:
        raise ConfigError("train.collector=ray needs Ray: pip install 'mapexplore[ray]'") from exc
    init = OmegaConf.to_container(cfg.train.ray_init) if cfg.train.ray_init else {}
    _patient_ray_weight_sync()
    return RayCollector(fns, p.agent.explore, num_collectors=workers, sync=True,
                        ray_init_config=init, **kw)  # fmt: skip


def _patient_ray_weight_sync(seconds: float = 600.0) -> None:
    """Give the Ray actors ``seconds`` to join the weights' process group. TorchRL 0.15
    waits 60 s (``torchrl.weight_update._ray._DIST_TIMEOUT``, whatever timeout its
    sender is given), which actors starting on a busy machine overrun."""
    from datetime import timedelta

    import torchrl.weight_update._ray as ray_sync

    if hasattr(ray_sync, "_DIST_TIMEOUT"):
        ray_sync._DIST_TIMEOUT = max(ray_sync._DIST_TIMEOUT, timedelta(seconds=seconds))


def rng_state() -> dict:
    return {
        "torch": torch.get_rng_state(),
        "numpy": np.random.get_state(),  # noqa: NPY002
        "python": random.getstate(),
    }


def set_rng_state(state: dict) -> None:
    torch.set_rng_state(state["torch"])
    np.random.set_state(state["numpy"])  # noqa: NPY002
    random.setstate(state["python"])


class TrainingRun:
    """One training run of ``cfg`` in ``run``, fresh or from ``claim``'s checkpoint."""

    def __init__(self, cfg: DictConfig, run: RunDir, claim: Claim) -> None:
        self.cfg, self.run, self.budget = cfg, run, cfg.budget
        self.seed = int(cfg.seed)
        torch.manual_seed(self.seed)
        np.random.seed(self.seed % 2**32)  # noqa: NPY002 - only libraries that use the global state
        random.seed(self.seed)
        self.parts = make_parts(cfg, self.seed, pick_device(str(cfg.device)))
        self.state = RunState(next_eval=int(self.budget.eval_every))
        self.writer = run.episodes_for(self.parts.env, self.seed)
        self.logger = run.make_logger(OmegaConf.to_container(cfg.logger, resolve=True))
        self.stop_after = self.budget.stop_after_successes
        self.checkpoint = claim.checkpoint
        self._t0 = time.time()
        self._trained_before = 0.0
        if self.checkpoint is not None:
            self._resume(self.checkpoint)

    # ------------------------------------------------------------------ checkpoints
    def _resume(self, ckpt: dict) -> None:
        p = self.parts
        check_checkpoint(ckpt, p.name, p.obs_dim, self.run.path / "latest.pt")
        p.agent.load_state_dict(ckpt["agent"])
        self.run.load_replay(ckpt, p.buffer)
        if ckpt.get("code") != code_fingerprint() and ckpt.get("env_state") is not None:
            log.warning(
                "%s was written by other mapexplore code: the weights, replay and counters "
                "go on, the envs start new episodes",
                self.run.path / "latest.pt",
            )
            ckpt = {**ckpt, "env_state": None, "eval_env_state": None}
            self.checkpoint = ckpt
        if ckpt.get("eval_env_state") is not None:  # the test env goes on as it was, too
            p.eval_env = load_snapshot(ckpt["eval_env_state"])
        self.state.load_state_dict(ckpt["run_state"])
        self._trained_before = self.state.train_time_s
        self.run.roll_back(
            self.writer, self.state.episodes, self.state.frames, ckpt.get("scalar_lines")
        )
        log.info(
            "resumed %s at frame %d (%d train episodes)",
            self.run.path / "latest.pt",
            self.state.frames,
            self.writer.count["train"],
        )

    def _payload(self) -> dict:
        p = self.parts
        return {
            "format": 2,
            "algo": p.name,
            "obs_dim": p.obs_dim,
            "frames": self.state.frames,
            "agent": p.agent.state_dict(),
            "config": OmegaConf.to_container(self.cfg, resolve=True),
            "identity": training_identity(self.cfg),
        }

    def _save_full(self, collector: ResumableCollector | None) -> None:
        s = self.state
        s.episodes, s.train_time_s = dict(self.writer.count), self._train_time()
        s.torch_rng = rng_state()
        payload = {
            **self._payload(),
            "run_state": s.state_dict(),
            "env_state": collector.snapshot() if hasattr(collector, "snapshot") else None,
            "code": code_fingerprint(),
            "eval_env_state": dump_snapshot(self.parts.eval_env),
            "scalar_lines": self.run.scalar_lines(),
        }
        self.run.save_checkpoint("latest.pt", payload, replay=self.parts.buffer)
        if os.environ.get(KILL_AFTER_CHECKPOINT) == str(s.frames):  # tests of resuming
            os.kill(os.getpid(), signal.SIGKILL)

    def _train_time(self) -> float:
        if self.state.phase != "train":
            return self.state.train_time_s
        return self._trained_before + time.time() - self._t0

    # ------------------------------------------------------------------ phases
    def execute(self) -> dict:
        """Run the phases that are left; return the summary (also ``summary.json``)."""
        if self.state.phase == "train":
            self.train_phase()
        final = self.final_test()
        transfer = self.transfer_tests()
        self.writer.close()
        summary = self.summary(final, transfer)
        self.run.write_summary(summary)
        log_scalars(
            self.logger,
            {
                "eval/final_map_completeness": summary["eval_map_completeness"],
                "eval/final_success_rate": summary["eval_success_rate"],
            },
            self.state.frames,
        )
        close_logger(self.logger)
        return summary

    def _collector(self):
        b, s, p = self.budget, self.state, self.parts
        batch = int(b.frames_per_batch)
        whole = -(-int(b.frames) // batch) * batch  # whole batches: the last one fills up
        if whole != int(b.frames) and s.frames == 0:
            log.info("budget.frames=%d is collected in whole batches of %d: %d frames",
                     int(b.frames), batch, whole)  # fmt: skip
        kw = {
            "frames_per_batch": batch,
            "total_frames": whole - s.frames,
            "init_random_frames": -(-max(int(b.init_random_frames) - s.frames, 0) // batch) * batch,
            "device": p.device,
        }
        if str(self.cfg.train.collector) != "single":
            return worker_collector(self.cfg, p, self.seed, kw)
        collector = ResumableCollector.from_snapshot(
            (self.checkpoint or {}).get("env_state"), p.env, p.agent.explore, **kw
        )
        if self.checkpoint is not None:  # after the collector's own set-up, which draws
            set_rng_state(self.state.torch_rng)
        return collector

    def train_phase(self) -> None:
        """Collect and learn until the budget is spent or training has converged."""
        s = self.state
        self._t0 = time.time()
        if s.frames < int(self.budget.frames) and not s.converged:
            collector = self._collector()
            bar = tqdm(total=int(self.budget.frames), initial=s.frames, desc="train",
                       unit="frame", dynamic_ncols=True)  # fmt: skip
            with logging_redirect_tqdm():
                for data in collector:
                    stop = self._after_batch(data, collector)
                    bar.update(data.numel())
                    self._progress(bar)
                    if stop:
                        break
            bar.close()
            collector.shutdown()
        s.train_time_s = self._train_time()
        s.phase = "test"  # a run killed from here on is tested again, not trained
        self._save_full(None)

    def _after_batch(self, data, collector: ResumableCollector) -> bool:
        """Store a batch, update, maybe test; ``True`` once training has converged."""
        p, s = self.parts, self.state
        n = data.numel()
        s.frames += n
        stored = p.multistep(data) if p.multistep is not None else data
        p.buffer.extend(stored.reshape(-1).select(*KEEP, *RECURRENT_KEYS, *MASK_KEYS, strict=False))
        p.agent.noise_step(n)
        s.recent += self.writer.write_finished(data, "train", s.frames)
        s.recent = s.recent[-max(20, self.stop_after or 0) :]
        if self._converged():  # the policy that converged is the one tested: no update after
            log.info(
                "the last %d training episodes all reached C: stopped at frame %d "
                "(budget.stop_after_successes)",
                self.stop_after,
                s.frames,
            )
            return True
        self._update()
        if not isinstance(collector, ResumableCollector):  # workers in other processes
            collector.update_policy_weights_()
        self._log_training()
        if s.frames >= s.next_eval:
            self._periodic_test()
            self._save_full(collector)
        return False

    def _converged(self) -> bool:
        k, recent = self.stop_after, self.state.recent
        self.state.converged = bool(
            k is not None and len(recent) >= k and all(r["success"] for r in recent[-k:])
        )
        return self.state.converged

    def _update(self) -> None:
        p, s, b = self.parts, self.state, self.budget
        if s.frames < int(b.init_random_frames) or len(p.buffer) < p.params.batch_size:
            return
        for _ in range(int(b.updates_per_batch)):
            try:
                s.losses = p.agent.update(p.buffer.sample().to(p.device))
            except FloatingPointError as exc:
                self.run.save_checkpoint("latest.pt", self._payload())
                self.writer.close()
                raise TrainingError(
                    f"{exc} at frame {s.frames}; stopped. The weights before this "
                    f"update are in {self.run.path / 'latest.pt'}"
                ) from exc

    def _periodic_test(self) -> None:
        """A noise-free test of the current policy; ``best.pt`` when it is the best yet."""
        p, s = self.parts, self.state
        s.next_eval += int(self.budget.eval_every)
        episodes = int(self.budget.eval_episodes_periodic)
        if self.cfg.train.val_floorplan is not None:  # the same held-out plans every time
            p.eval_env.set_seed(self.seed + 20_000)
        result = evaluate(p.eval_policy, p.eval_env, episodes, "periodic", keep="none")
        rows = self.run.record_evaluation(result, self.writer, s.frames, gif="none")
        completeness = mean_of(rows, "map_completeness")
        completeness = -1.0 if completeness is None else completeness
        successes = sum(r["success"] for r in rows)
        path = mean_path_at_c(rows)
        log_scalars(
            self.logger,
            {
                "eval/map_completeness": completeness,
                "eval/success_rate": mean_of(rows, "success"),
                "eval/path_at_c_m": path,
            },
            s.frames,
        )
        log.info(
            "test at frame %d: completeness %.3f, %d of %d at C, mean path at C %s",
            s.frames, completeness, successes, len(rows),
            "-" if path is None else f"{path:.2f} m",
        )  # fmt: skip
        score = score_test(rows, str(self.cfg.train.best_by))
        if score > s.best:
            s.best = score
            self.run.save_checkpoint("best.pt", self._payload())

    def _log_training(self) -> None:
        recent, s = self.state.recent, self.state
        log_scalars(
            self.logger,
            {
                "train/map_completeness": mean_of(recent, "map_completeness"),
                "train/success_rate": mean_of(recent, "success"),
                **{f"loss/{k.removeprefix('loss_')}": v for k, v in s.losses.items()},
                "time/frames_per_s": s.frames / max(self._train_time(), 1e-9),
            },
            s.frames,
        )

    def _progress(self, bar: tqdm) -> None:
        recent = self.state.recent
        if recent:
            bar.set_postfix(
                completeness=f"{mean_of(recent, 'map_completeness'):.1%}",
                success=f"{mean_of(recent, 'success'):.0%}",
                refresh=False,
            )

    def final_test(self) -> list[dict]:
        """The thesis's test: ``budget.eval_episodes`` from the training start."""
        p = self.parts
        p.eval_env.set_seed(self.seed + 10_000)  # afresh, so a resumed run tests the same way
        gif = str(self.cfg.eval.gif)
        keep = "all" if gif == "all" else "best"
        result = evaluate(p.eval_policy, p.eval_env, int(self.budget.eval_episodes),
                          "final", keep=keep)  # fmt: skip
        rows = self.run.record_evaluation(result, self.writer, self.state.frames, gif)
        # The final test draws other plans than the periodic ones: by path, it only stands in
        # for a periodic test that never ran
        best_by = str(self.cfg.train.best_by)
        final = score_test(rows, best_by)
        if final > self.state.best and (best_by == "completeness" or self.state.best < 0):
            self.run.save_checkpoint("best.pt", self._payload())
        return rows

    def transfer_tests(self) -> list[dict]:
        """The same policy on each plan of ``eval.plans``, from ``eval.starts``."""
        p = self.parts
        source = AgentSource(p.agent_cls, p.params, p.agent, p.obs_dim, self.run.path / "latest.pt")
        rows = []
        for plan in eval_plans(self.cfg):
            result = evaluate_on(self.cfg, source, plan=plan)
            rows += self.run.record_evaluation(result, self.writer, self.state.frames,
                                               str(self.cfg.eval.gif))  # fmt: skip
        if rows:
            self.run.write_eval_table(rows, p.name)
        return rows

    def summary(self, final: list[dict], transfer: list[dict]) -> dict:
        s = self.state
        return {
            "algo": self.parts.name,
            "floorplan": self.parts.env.base_env.source.name,
            "frames": s.frames,
            "stopped_at_convergence": s.converged,
            "train_episodes": self.writer.count["train"],
            "train_time_s": round(s.train_time_s, 2),
            "eval_episodes": len(final),
            "eval_map_completeness": mean_of(final, "map_completeness"),
            "eval_success_rate": mean_of(final, "success"),
            "final_losses": s.losses,
            "transfer": per_plan(transfer),
        }
