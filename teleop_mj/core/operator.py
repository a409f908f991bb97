"""The human operator: the seed's human-intention PID, or an open-loop force.

The operator acts on the master with f_h [N] along +x (the ``f_h`` actuator of the scene). Profiles and
references are evaluated for the whole run before the loop (vectorised) into float64 arrays (8 bytes per
sample); the per-sample law is a compiled kernel of the :data:`~teleop_mj.core.signatures.OPERATOR`
signature that indexes them (:class:`Operator` holds the law and its data).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from teleop_mj.config import ForceOperator, PidOperator, Profile
from teleop_mj.jit import njit
from teleop_mj.core.signatures import OPERATOR

__all__ = ["evaluate", "Operator", "pid_force", "profile_force", "create"]


def evaluate(profile: Profile, t: np.ndarray) -> np.ndarray:
    """Sample a scalar profile at times ``t`` (n,) [s]. Returns (n,) in the profile's unit (m or N)."""
    t = np.asarray(t, dtype=float)
    p = profile
    after = t >= p.start
    if p.type == "constant":
        return np.full_like(t, p.value)
    if p.type == "step":
        return np.where(after, p.offset + p.amplitude, p.offset)
    if p.type == "sine":
        arg = 2 * np.pi * p.frequency * (t - p.start)
        if p.phase:  # only when given: a phase of 0 leaves the 1-DoF arithmetic untouched
            arg = arg + p.phase
        return np.where(after, p.offset + p.amplitude * np.sin(arg), p.offset)
    if p.type == "ramp":
        return p.offset + p.amplitude * np.clip((t - p.start) / p.rise, 0.0, 1.0)
    if p.type == "chirp":
        span = max(float(t[-1] - p.start), 1e-12) if t.size else 1.0
        tau = np.clip(t - p.start, 0.0, None)
        phase = 2 * np.pi * (p.frequency * tau + 0.5 * (p.frequency_end - p.frequency) * tau**2 / span)
        return np.where(after, p.offset + p.amplitude * np.sin(phase), p.offset)
    if p.type == "multisine":
        h = np.asarray(p.harmonics, dtype=float)
        n = len(h)
        phases = -np.pi * np.arange(n) * (np.arange(n) + 1) / n  # Schroeder: low crest factor
        tau = (t - p.start)[:, None]
        out = (p.amplitude * np.cos(2 * np.pi * h[None, :] * tau / p.period + phases[None, :])).sum(axis=1)
        return np.where(after, p.offset + out, p.offset)
    raise AssertionError(p.type)  # unreachable: the config model restricts the type


@njit(OPERATOR)
def pid_force(k, w, p, s, ref, x_m, v_m, f_h):
    """Per task axis i: f_h_i = kp e_i + ki integral(e_i) dt - kd v_m,i, e_i = x_ref,i - x_m,i (seed §2.1
    human-intention controller, applied axis by axis with the same gains).

    p = (kp [N/m], ki [N/(m s)], kd [N s/m], dt [s]); s = (integral of e_i [m s], one per axis);
    ref = x_ref (d, steps) [m]. The operator feels the true handle position and velocity (the hand is on the
    device: no encoder). The integral is by forward Euler over the held sample.
    """
    for i in range(x_m.shape[1]):
        e = ref[w, i, k] - x_m[w, i]
        f_h[w, i] = p[w, 0] * e + p[w, 1] * s[w, i] - p[w, 2] * v_m[w, i]
        s[w, i] += e * p[w, 3]


@njit(OPERATOR)
def profile_force(k, w, p, s, ref, x_m, v_m, f_h):
    """f_h(t_k) = profile(t_k) on each axis, open loop; ref = the profiles (d, steps) [N]."""
    for i in range(x_m.shape[1]):
        f_h[w, i] = ref[w, i, k]


@dataclass(frozen=True)
class Operator:
    """An operator law and its data for one run.

    Attributes:
        law: the compiled :data:`~teleop_mj.core.signatures.OPERATOR` kernel.
        params: (n_p,) float64, the law's parameters; state_size: entries of its state (zero at the start).
        ref: (d, steps) float64, the law's precomputed input, one row per task axis.
        x_ref: the recorded reference position (steps,) [m] for d = 1, (d, steps) for d > 1, or None when
            the operator tracks none.
    """

    law: object
    params: np.ndarray
    state_size: int
    ref: np.ndarray
    x_ref: np.ndarray | None


def axes_profiles(profile, d: int, *, key: str) -> list:
    """The per-axis profiles of ``profile`` for a task space of d axes: a list of profiles gives one per
    axis (its length must be d); one profile with a vector ``value`` (a constant) one row per component;
    one scalar profile serves d = 1 only.

    Raises:
        ConfigError: naming ``key`` when the count does not match d.
    """
    from teleop_mj.errors import ConfigError

    if isinstance(profile, (list, tuple)):
        if len(profile) != d:
            raise ConfigError(f"{key}: {len(profile)} profiles for a task space of {d} axes")
        return list(profile)
    if isinstance(profile.value, tuple):
        if len(profile.value) != d:
            raise ConfigError(f"{key}.value: {len(profile.value)} components for a task space of {d} axes")
        return [profile.model_copy(update={"value": float(v)}) for v in profile.value]
    if d != 1:
        raise ConfigError(f"{key}: one scalar profile for a task space of {d} axes; give a list of {d} "
                          f"profiles (one per axis) or a constant vector value")
    return [profile]


def _rows(profile, t: np.ndarray, d: int, key: str) -> np.ndarray:
    """(d, steps) C-contiguous: the per-axis profiles sampled at ``t``."""
    out = np.empty((d, len(t)))
    for i, prof in enumerate(axes_profiles(profile, d, key=key)):
        out[i] = evaluate(prof, t)
    return out


def create(cfg: PidOperator | ForceOperator, *, dt: float, steps: int, d: int = 1) -> Operator:
    """The operator of ``operator.type`` (pid: :func:`pid_force`; force: :func:`profile_force`) for a task
    space of d axes (d = 1: the 1-DoF scene)."""
    t = np.arange(steps) * dt
    if cfg.type == "pid":
        ref = _rows(cfg.reference, t, d, "operator.reference")
        return Operator(pid_force, np.array([cfg.kp, cfg.ki, cfg.kd, dt], dtype=float), d, ref,
                        ref[0] if d == 1 else ref)
    return Operator(profile_force, np.zeros(1), 1, _rows(cfg.profile, t, d, "operator.profile"), None)
