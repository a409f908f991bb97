"""Metrics over a finished trace (pure functions; nothing here runs in the loop).

Contract names: ``contact_force_rmse`` (RMS of f_h - f_e over the samples in contact, the samples where
the wall force is positive; None when there is none), ``position_rmse`` (RMS of x_m - x_s over the run),
``max_penetration`` (max of x_s - wall position, >= 0) [m], ``contact_samples``, ``stable``.
The simulator adds ``steps`` and ``us_per_step``; couplings add their own.
"""
from __future__ import annotations

from typing import Any

import numpy as np

__all__ = ["compute_metrics", "rms", "rms_ratio"]


def rms(x: np.ndarray) -> float:
    return float(np.sqrt(np.mean(np.square(x)))) if len(x) else float("nan")


def rms_ratio(applied: np.ndarray, demanded: np.ndarray) -> float | None:
    """RMS(applied) / RMS(demanded): how much of a demanded force was applied (None if none demanded)."""
    den = rms(demanded)
    return rms(applied) / den if den > 0 else None


def compute_metrics(experiment, signals: dict[str, np.ndarray], *, stable: bool) -> dict[str, Any]:
    f_h, f_e, x_m, x_s = signals["f_h"], signals["f_e"], signals["x_m"], signals["x_s"]
    contact = f_e > 0.0
    n_contact = int(np.count_nonzero(contact))
    env = experiment.environment
    if env.type == "wall" and len(x_s):
        penetration = max(float(np.max(x_s - env.position)), 0.0)
    else:
        penetration = 0.0
    return {
        "contact_force_rmse": rms(f_h[contact] - f_e[contact]) if n_contact else None,
        "position_rmse": rms(x_m - x_s) if len(x_m) else None,
        "max_penetration": penetration,
        "contact_samples": n_contact,
        "stable": bool(stable),
    }
