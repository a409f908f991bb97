"""The human operator: the seed's human-intention PID, or an open-loop force.

The operator acts on the master with f_h [N] along +x (the ``f_h`` actuator of the scene). Profiles are
evaluated for the whole run before the loop (vectorised) into float64 arrays (8 bytes per sample); the
loop indexes them through a ``memoryview``, which gives Python floats (a list would take 32 bytes per
sample, an ndarray index a numpy scalar).
"""
from __future__ import annotations


import numpy as np

from teleop_mj.config import ForceOperator, PidOperator, Profile

__all__ = ["evaluate", "PidHuman", "ForceHuman", "create"]


def evaluate(profile: Profile, t: np.ndarray) -> np.ndarray:
    """Sample a profile at times ``t`` (n,) [s]. Returns (n,) in the profile's unit (m or N)."""
    t = np.asarray(t, dtype=float)
    p = profile
    after = t >= p.start
    if p.type == "constant":
        return np.full_like(t, p.value)
    if p.type == "step":
        return np.where(after, p.offset + p.amplitude, p.offset)
    if p.type == "sine":
        return np.where(after, p.offset + p.amplitude * np.sin(2 * np.pi * p.frequency * (t - p.start)), p.offset)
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


class PidHuman:
    """f_h = kp e + ki integral(e) dt - kd v_m, e = x_ref - x_m (seed §2.1 human-intention controller).

    The operator feels the true handle position and velocity (the hand is on the device: no encoder).
    The integral is by forward Euler over the held sample.
    """

    def __init__(self, cfg: PidOperator, *, dt: float, steps: int) -> None:
        self.cfg = cfg
        self.dt = dt
        self.x_ref = evaluate(cfg.reference, np.arange(steps) * dt)  # (steps,) [m], also the recorded signal
        self.reset()

    def reset(self) -> None:
        """Zero the integral. ``force`` is a closure over plain floats (the loop calls it every sample)."""
        x_ref, kp, ki, kd, dt = memoryview(self.x_ref), self.cfg.kp, self.cfg.ki, self.cfg.kd, self.dt
        integral = 0.0

        def force(k: int, x_m: float, v_m: float) -> float:
            nonlocal integral
            e = x_ref[k] - x_m
            f = kp * e + ki * integral - kd * v_m
            integral += e * dt
            return f

        self.force = force


class ForceHuman:
    """f_h(t) = profile(t), open loop."""

    x_ref = None

    def __init__(self, cfg: ForceOperator, *, dt: float, steps: int) -> None:
        self.cfg = cfg
        self.profile = evaluate(cfg.profile, np.arange(steps) * dt)  # (steps,) [N]
        self._at = memoryview(self.profile)

    def reset(self) -> None:
        pass

    def force(self, k: int, x_m: float, v_m: float) -> float:
        return self._at[k]


def create(cfg: PidOperator | ForceOperator, *, dt: float, steps: int) -> PidHuman | ForceHuman:
    return PidHuman(cfg, dt=dt, steps=steps) if cfg.type == "pid" else ForceHuman(cfg, dt=dt, steps=steps)


