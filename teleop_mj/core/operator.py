"""The human operator: the seed's human-intention PID, an open-loop force, or a live device.

The operator acts on the master with f_h [N] along +x (the ``f_h`` actuator of the scene). Profiles and
references are evaluated for the whole run before the loop (vectorised) into float64 arrays (8 bytes per
sample); the per-sample law is a compiled kernel of the :data:`~teleop_mj.core.signatures.OPERATOR`
signature that indexes them (:class:`Operator` holds the law and its data).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from teleop_mj.config import ForceOperator, PidOperator, Profile, UdpOperator
from teleop_mj.jit import njit
from teleop_mj.core.signatures import OPERATOR

__all__ = ["evaluate", "Operator", "pid_force", "profile_force", "device_coupling", "create"]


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


@njit(OPERATOR)
def pid_force(k, w, p, s, ref, x_m, v_m):
    """f_h = kp e + ki integral(e) dt - kd v_m, e = x_ref - x_m (seed §2.1 human-intention controller).

    p = (kp [N/m], ki [N/(m s)], kd [N s/m], dt [s]); s = (integral of e [m s],); ref = x_ref (steps,) [m].
    The operator feels the true handle position and velocity (the hand is on the device: no encoder). The
    integral is by forward Euler over the held sample.
    """
    e = ref[w, k] - x_m
    f = p[w, 0] * e + p[w, 1] * s[w, 0] - p[w, 2] * v_m
    s[w, 0] += e * p[w, 3]
    return f


@njit(OPERATOR)
def profile_force(k, w, p, s, ref, x_m, v_m):
    """f_h(t_k) = profile(t_k), open loop; ref = the profile (steps,) [N]."""
    return ref[w, k]


@njit(OPERATOR)
def device_coupling(k, w, p, s, ref, x_m, v_m):
    """f_h = K_c (x_dev - x_m) + B_c (v_dev - v_m): a real device's measured state drives the simulated master
    through a virtual coupling (a spring-damper between the two; Colgate, Stanley & Brown, "Issues in the
    haptic display of tool use", IROS 1995; Adams & Hannaford, IEEE T-RA 15(3), 1999), docs/live.md.

    p = (K_c [N/m], B_c [N s/m]); ref = (x_dev [m] (steps,), then v_dev [m/s] (steps,)) concatenated:
    ``ref[w, k]`` and ``ref[w, steps + k]``, written sample by sample by the live link before sample k runs.
    The coupling is passive for any K_c, B_c >= 0 in continuous time; sampled, it is stable on the master's
    mass M_m while K_c dt^2 / M_m and B_c dt / M_m are well below 4 and 2 (defaults: 0.01 and 0.1).
    """
    n = ref.shape[1] // 2
    return p[w, 0] * (ref[w, k] - x_m) + p[w, 1] * (ref[w, n + k] - v_m)


@dataclass(frozen=True)
class Operator:
    """An operator law and its data for one run.

    Attributes:
        law: the compiled :data:`~teleop_mj.core.signatures.OPERATOR` kernel.
        params: (n_p,) float64, the law's parameters; state_size: entries of its state (zero at the start).
        ref: (steps,) float64, the law's precomputed input.
        x_ref: the recorded reference position (steps,) [m], or None when the operator tracks none.
    """

    law: object
    params: np.ndarray
    state_size: int
    ref: np.ndarray
    x_ref: np.ndarray | None


def create(cfg: PidOperator | ForceOperator | UdpOperator, *, dt: float, steps: int) -> Operator:
    """The operator of ``operator.type`` (pid: :func:`pid_force`; force: :func:`profile_force`; udp: force
    mode :func:`profile_force` over the received forces, state mode :func:`device_coupling`; their ``ref``
    is zero until the live link writes it, sample by sample)."""
    if cfg.type == "udp":
        if cfg.mode == "force":
            return Operator(profile_force, np.zeros(1), 1, np.zeros(steps), None)
        return Operator(device_coupling, np.array([cfg.stiffness, cfg.damping], dtype=float), 1,
                        np.zeros(2 * steps), None)
    t = np.arange(steps) * dt
    if cfg.type == "pid":
        x_ref = evaluate(cfg.reference, t)
        return Operator(pid_force, np.array([cfg.kp, cfg.ki, cfg.kd, dt], dtype=float), 1, x_ref, x_ref)
    return Operator(profile_force, np.zeros(1), 1, np.ascontiguousarray(evaluate(cfg.profile, t), dtype=float), None)
