"""A run's training identity: the config keys that change what a run learns.

Two runs with the same identity train the same policy (same seed, same code), so
``reuse_training`` may take one for the other and ``resume=true`` may continue one with the
other's command line. The identity is the flattened training part of the resolved config
(dotted keys), less every key listed in :data:`NEUTRAL` at its neutral value: an option added
after runs were recorded is declared there with the value that reproduces those runs, so the
runs recorded without the key keep their identity.
"""

from __future__ import annotations

import hashlib
import json
from collections.abc import Mapping
from typing import Any

#: Top-level config groups that decide what a run learns. Everything else (mode, eval,
#: logger, threads, device, resume, ...) changes how a run is tested or reported, not what
#: it learns.
TRAINING_KEYS = ("env", "slam", "reward", "algo", "budget", "seed", "train", "episode", "features")

#: Options whose value at the right reproduces runs recorded before the option existed.
NEUTRAL: dict[str, Any] = {
    "budget.stop_after_successes": None,
    "features.local_map_size": 0,
    "features.local_map_stride": 2,
    "train.val_floorplan": None,
    "train.collector": "single",
    "train.workers": 2,
    "train.ray_init": None,
    "train.best_by": "completeness",
    "algo.map_side": 0,
    # goal_dqn's rescuer acts in tests only: it changes nothing a run learns
    "algo.rescue_steps": 100,
    "algo.rescue_area_m2": 1.0,
}


def flatten(data: Mapping[str, Any], prefix: str = "") -> dict[str, Any]:
    """``{"a": {"b": 1}}`` → ``{"a.b": 1}``; lists stay values."""
    out: dict[str, Any] = {}
    for key, value in data.items():
        name = f"{prefix}{key}"
        if isinstance(value, Mapping):
            out.update(flatten(value, f"{name}."))
        else:
            out[name] = value
    return out


def _plain(cfg: Any) -> dict:
    from omegaconf import DictConfig, OmegaConf

    if isinstance(cfg, DictConfig):
        return OmegaConf.to_container(cfg, resolve=True)
    return dict(cfg or {})


def training_identity(cfg: Any) -> dict[str, Any]:
    """The dotted training keys of a (resolved) config and their values."""
    data = _plain(cfg)
    flat = flatten({k: data[k] for k in TRAINING_KEYS if k in data})
    return {k: v for k, v in sorted(flat.items()) if not (k in NEUTRAL and v == NEUTRAL[k])}


def identity_hash(identity: Mapping[str, Any]) -> str:
    """A short stable hash of an identity (``sha256`` of its sorted JSON)."""
    text = json.dumps(dict(identity), sort_keys=True, default=str)
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def differing_keys(a: Mapping[str, Any], b: Mapping[str, Any]) -> list[str]:
    """The keys whose values differ between two identities (a key missing on one side too)."""
    return sorted(k for k in set(a) | set(b) if a.get(k, "<unset>") != b.get(k, "<unset>"))


def describe_difference(mine: Mapping[str, Any], theirs: Mapping[str, Any], limit: int = 4) -> str:
    """``reward.terms.x: 1 here, 2 there; ...`` for the first ``limit`` differing keys."""
    both = set(mine) & set(theirs)  # values that differ before keys only one side has
    keys = sorted(differing_keys(mine, theirs), key=lambda k: (k not in both, k))
    parts = [
        f"{k}: {mine.get(k, '<unset>')!r} here, {theirs.get(k, '<unset>')!r} there"
        for k in keys[:limit]
    ]
    more = f" (and {len(keys) - limit} more)" if len(keys) > limit else ""
    return "; ".join(parts) + more
