"""``python -m mapexplore``: the Hydra app. ``--help`` describes it."""

from __future__ import annotations

import errno
import logging
import os
import sys
from pathlib import Path

import hydra
from omegaconf import DictConfig, OmegaConf

from mapexplore.config import register_resolvers
from mapexplore.errors import ConfigError, MapexploreError

log = logging.getLogger("mapexplore")

register_resolvers()

#: The configs: ``mapexplore/conf``, in a checkout a link to the repository's ``conf/``, in an
#: installed wheel a copy of it.
CONFIG_PATH = str(Path(__file__).resolve().parent / "conf")


def run_job(cfg: DictConfig, out_dir: Path, asked_algo: str | None = None) -> dict:
    """Run the configured job into ``out_dir`` and return its summary (callable from tests)."""
    from mapexplore.config.schema import validate

    validate(cfg)
    if cfg.mode == "train":
        from mapexplore.jobs.train import train

        return train(cfg, out_dir)
    if cfg.mode == "eval":
        from mapexplore.jobs.evaluate import evaluate_run

        return evaluate_run(cfg, out_dir, asked_algo)
    from mapexplore.jobs.rollout import rollout

    return rollout(cfg, out_dir)


def _set_threads(cfg: DictConfig, parallel_jobs: int) -> None:
    """``threads``, or the cores shared among the launcher's parallel jobs."""
    import torch

    cores = os.cpu_count() or 1
    if parallel_jobs <= 0:  # joblib's n_jobs=-1: one job per core
        parallel_jobs = cores
    threads = cfg.threads
    if threads is None and parallel_jobs > 1:
        threads = max(1, cores // parallel_jobs)
    if threads is not None:
        torch.set_num_threads(int(threads))


def _asked_algo(overrides: list[str]) -> str | None:
    """The ``algo=`` of the command line, if any."""
    given = [o.split("=", 1)[1] for o in overrides if o.startswith("algo=")]
    return given[-1] if given else None


#: What a run has made once it has made anything: a job that fails before these are written
#: (on a bad plan, checkpoint or value) has lost nothing, and leaves no run behind.
_WORK = ("episodes.csv", "latest.pt", "best.pt", "summary.json")


def _drop_empty(out_dir: Path, started_here: bool = False) -> None:
    """A job that failed on its input leaves no run folder: only Hydra's files were there,
    or the run this job ``started_here`` wrote nothing yet but its ``run.json``."""
    import shutil

    from mapexplore.run.recorder import RunDir

    if not out_dir.is_dir():
        return
    run = RunDir(out_dir)
    if started_here and not any((out_dir / name).exists() for name in _WORK):
        run.clear()
    if run.holds_run():
        return
    if all(p.name in (".hydra", "__main__.log", "job_status.json") for p in out_dir.iterdir()):
        shutil.rmtree(out_dir, ignore_errors=True)


def _dry_run(cfg: DictConfig) -> None:
    """The composed job, as it would run; none runs."""
    from omegaconf.errors import OmegaConfBaseException

    try:
        print(OmegaConf.to_yaml(cfg, resolve=True), end="")
    except OmegaConfBaseException as exc:
        raise ConfigError(f"the config does not resolve: {exc}") from exc
    log.info("dry run: nothing was run")


def _single(cfg: DictConfig, out_dir: Path, overrides: list[str]) -> None:
    from mapexplore.run.recorder import RunDir

    started_here = False
    try:
        if bool(cfg.dry_run):
            _dry_run(cfg)
            _drop_empty(out_dir)
            return
        _set_threads(cfg, 1)
        started_here = not RunDir(out_dir).holds_run()
        run_job(cfg, out_dir, _asked_algo(overrides))
    except MapexploreError as exc:
        log.error("%s", exc)
        _drop_empty(out_dir, started_here)
        sys.exit(2)
    except OSError as exc:
        if exc.errno in (errno.ENOSPC, errno.EDQUOT):
            log.error("the disk is full: %s", exc)
            sys.exit(2)
        raise


def _sweep_job(cfg: DictConfig, out_dir: Path, hc) -> None:
    """One job of a sweep: never stop the others; record the outcome for sweep_index.csv."""
    import traceback

    from mapexplore.sweeps import read_status, write_status

    overrides = list(hc.overrides.task)
    if bool(cfg.dry_run):
        write_status(out_dir, "dry_run", overrides=overrides)
        log.info("dry run: %s", " ".join(overrides))
        return
    if read_status(out_dir).get("status") == "completed":
        log.info("%s already completed; skipped", out_dir)
        return
    _set_threads(cfg, int(OmegaConf.select(hc, "launcher.n_jobs", default=1) or 1))
    write_status(out_dir, "running", overrides=overrides, error="")
    try:
        run_job(cfg, out_dir, _asked_algo(overrides))
    except Exception as exc:  # any failure is this job's result, not the sweep's end
        known = isinstance(exc, MapexploreError)
        log.error("job failed: %s", exc if known else traceback.format_exc())
        write_status(out_dir, "failed", error=f"{type(exc).__name__}: {exc}")
        return
    write_status(out_dir, "completed")


@hydra.main(version_base="1.3", config_path=CONFIG_PATH, config_name="config")
def _app(cfg: DictConfig) -> None:
    from hydra.core.hydra_config import HydraConfig
    from hydra.types import RunMode

    hc = HydraConfig.get()
    out_dir = Path(hc.runtime.output_dir)
    if hc.mode == RunMode.MULTIRUN:
        _sweep_job(cfg, out_dir, hc)
    else:
        _single(cfg, out_dir, list(hc.overrides.task))


def _schema_plus(argv: list[str]) -> list[str]:
    """``+key=value`` for a key the schema declares is a plain override (the ``+`` that
    options needed before they had a schema default)."""
    from mapexplore.config.schema import declared_keys

    known = declared_keys()
    return [a[1:] if a.startswith("+") and not a.startswith("++") and
            a[1:].split("=", 1)[0] in known else a for a in argv]  # fmt: skip


#: What marks a value as more than a plain string in Hydra's override grammar.
_GRAMMAR = set(",'\"[]{}()$\\")


def _quote_paths(argv: list[str]) -> list[str]:
    """``key=runs/.../seed=0/latest.pt`` → ``key='runs/.../seed=0/latest.pt'``: an ``=``
    inside a plain value (a sweep job's folder) is quoted for Hydra, which refuses it bare."""
    out = []
    for arg in argv:
        key, sep, value = arg.partition("=")
        if sep and "=" in value and not _GRAMMAR & set(value) and not key.startswith("-"):
            arg = f"{key}='{value}'"
        out.append(arg)
    return out


def _options(message: str) -> str:
    """Hydra's "Available options in 'algo':" list as `` (the algo options: ddpg, ...)``."""
    lines = message.splitlines()
    for i, line in enumerate(lines):
        if line.startswith("Available options in '"):
            group = line.split("'")[1]
            names = [n.strip() for n in lines[i + 1 :] if n.startswith("\t")]
            # not the config search path, nor the schemas behind the YAML files
            names = [n for n in names if "=" not in n and not n.endswith("_schema")]
            return f" (the {group} options: {', '.join(names)})" if names else ""
    return ""


def main() -> None:
    from hydra.errors import HydraException
    from omegaconf.errors import OmegaConfBaseException

    from mapexplore import sweeps

    sys.argv[1:] = _quote_paths(_schema_plus(sys.argv[1:]))
    logging.getLogger("torchrl").setLevel(logging.WARNING)  # its storage notices are noise
    os.environ.setdefault("HYDRA_FULL_ERROR", "1")  # config errors reach the handler below
    try:
        _app()
    except (HydraException, OmegaConfBaseException) as exc:
        from omegaconf.errors import InterpolationResolutionError

        cause = exc.__cause__
        detail = f": {str(cause).splitlines()[0]}" if cause is not None else ""
        what = (
            "the config does not resolve: " if isinstance(exc, InterpolationResolutionError) else ""
        )
        message = f"{what}{str(exc).splitlines()[0]}{detail}{_options(str(exc))}"
        print(f"config error: {message}", file=sys.stderr)
        sys.exit(2)
    if sweeps.FAILED:
        sys.exit(1)


if __name__ == "__main__":
    main()
