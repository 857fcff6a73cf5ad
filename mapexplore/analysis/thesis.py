"""The thesis's own reported figures (Schulte 2020, as collected in the project's SPEC), typed
in once here and shown beside ours in every table. Fractions, not percent; steps as reported.
Nothing else in the analysis is typed in by hand.
"""

from __future__ import annotations

#: Training steps to convergence (Fig. 5.1c / 5.4d); baseline never converged (its run length).
CONVERGENCE = {
    ("ddpg_baseline", "maze"): None,  # 398,923 steps run, did not converge
    ("ddpg_oracle", "maze"): 266_048,
    ("ddpg_infogain", "maze"): 277_028,
    ("ddpg_curiosity", "maze"): 176_151,
    ("ddpg_baseline", "apartment"): None,  # 391,928 steps run, did not converge
    ("ddpg_oracle", "apartment"): 404_957,
    ("ddpg_infogain", "apartment"): 407_913,
    ("ddpg_curiosity", "apartment"): 173_459,
    ("drqn_baseline", "maze"): 99_543,
    ("drqn_oracle", "maze"): 114_540,
    ("drqn_infogain", "maze"): 111_025,
}

#: The test from the training start, 11 episodes: maze (Fig. 5.2a: completeness, success,
#: crashes per episode, best path) and apartment (§5.1.2, Fig. 5.5c).
TEST = {
    ("ddpg_baseline", "maze"): {
        "completeness": 0.481,
        "success": 0.0,
        "crashes": 12,
        "best_trajectory_m": 28.43,
    },
    ("ddpg_oracle", "maze"): {
        "completeness": 0.942,
        "success": 1.0,
        "crashes": 15,
        "best_trajectory_m": 3.31,
    },
    ("ddpg_infogain", "maze"): {
        "completeness": 0.931,
        "success": 1.0,
        "crashes": 9,
        "best_trajectory_m": 4.49,
    },
    ("ddpg_curiosity", "maze"): {
        "completeness": 0.934,
        "success": 1.0,
        "crashes": 7,
        "best_trajectory_m": 4.72,
    },
    ("frontier", "maze"): {"best_trajectory_m": 3.90},
    # §5.1.2, apartment, 11 episodes from the training start (the Env1 of Table 5.1):
    # completeness 92 / 88 / 79 / 67 %, success 73 / 54 / 18 / 0 % ("6 out of 11")
    ("ddpg_curiosity", "apartment"): {
        "completeness": 0.92,
        "success": 0.73,
        "best_trajectory_m": 8.3,
    },
    ("ddpg_infogain", "apartment"): {
        "completeness": 0.88,
        "success": 0.54,
        "best_trajectory_m": 56.7,
    },
    ("ddpg_oracle", "apartment"): {
        "completeness": 0.79,
        "success": 0.18,
        "best_trajectory_m": 10.2,
    },
    ("ddpg_baseline", "apartment"): {"completeness": 0.67, "success": 0.0},
    ("frontier", "apartment"): {"best_trajectory_m": 20.2},
}

#: Apartment -> Apartment2 (Table 5.1; Table 5.2 for random starts, Table 5.3 for DRQN).
GENERALIZATION = {
    ("ddpg_oracle", "apartment", "apartment2"): (0.788, 0.738, 0.18, 0.28),
    ("ddpg_infogain", "apartment", "apartment2"): (0.875, 0.839, 0.54, 0.46),
    ("ddpg_curiosity", "apartment", "apartment2"): (0.922, 0.910, 0.73, 0.64),
}
RANDOM_START = {
    ("ddpg_curiosity", "apartment", "apartment2", "first"): (0.922, 0.910, 0.73, 0.64),
    ("ddpg_curiosity", "apartment", "apartment2", "uniform"): (0.940, 0.955, 1.0, 0.901),
}
#: DRQN trained on maze (Table 5.3): completeness on maze / on the apartments, success.
DRQN = {
    "drqn_oracle": (0.937, 0.501, 1.0, 0.11),
    "drqn_infogain": (0.943, 0.626, 1.0, 0.11),
}

_ENV_KEYS = ("completeness_env1", "completeness_env2", "success_env1", "success_env2")


def _thesis_method(method: str) -> str:
    """``ddpg_thesis_<reward>`` (the thesis's own DDPG preset) is the thesis's ``ddpg_<reward>``."""
    return "ddpg_" + method[len("ddpg_thesis_") :] if method.startswith("ddpg_thesis_") else method


def convergence(method: str, plan: str) -> float | None:
    return CONVERGENCE.get((_thesis_method(method), plan))


def reported_test(method: str, plan: str) -> dict | None:
    return TEST.get((_thesis_method(method), plan))


def generalization(method, env1, env2, start: str | None = None) -> dict | None:
    method = _thesis_method(method)
    if start is not None and (method, env1, env2, start) in RANDOM_START:
        return dict(zip(_ENV_KEYS, RANDOM_START[(method, env1, env2, start)], strict=True))
    ref = GENERALIZATION.get((method, env1, env2))
    return None if ref is None else dict(zip(_ENV_KEYS, ref, strict=True))


def drqn(method: str, plan: str) -> dict | None:
    """Table 5.3 for a DRQN arm trained on maze: on maze itself, or on an apartment."""
    ref = DRQN.get(method)
    if ref is None:
        return None
    on_maze = plan == "maze"
    return {"completeness": ref[0 if on_maze else 1], "success": ref[2 if on_maze else 3]}
