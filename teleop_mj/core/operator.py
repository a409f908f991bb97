"""The human operator: the seed's human-intention PID, an open-loop force, a replayed recording, a
passive arm driven by an intention, or a live device.

The operator acts on the master with f_h [N] along +x (the ``f_h`` actuator of the scene). Profiles and
references are evaluated for the whole run before the loop (vectorised) into float64 arrays (8 bytes per
sample); the per-sample law is a compiled kernel of the :data:`~teleop_mj.core.signatures.OPERATOR`
signature that indexes them (:class:`Operator` holds the law and its data).
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import numpy as np

from teleop_mj.config import ArmOperator, ForceOperator, PidOperator, Profile, ReplayOperator, UdpOperator
from teleop_mj.config.recorded import read_recording, resample
from teleop_mj.jit import njit
from teleop_mj.core.signatures import OPERATOR

__all__ = ["evaluate", "Operator", "pid_force", "profile_force", "arm_force", "arm_spring", "arm_signals",
           "replayed", "device_coupling", "create"]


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


@njit
def arm_spring(stiffness, drive, x_m):
    """The arm's held force [N]: K (x_0 - x_m) + f_0 = drive - K x_m, drive = K x_0(t_k) + f_0(t_k) [N]."""
    return drive - stiffness * x_m


@njit(OPERATOR)
def arm_force(k, w, p, s, ref, x_m, v_m, f_h):
    """f_h = K (x_0(t_k) - x_m(k)) + f_0(t_k), held over the sample (docs/algorithms.md §8.2); one axis.

    p = (K [N/m],); ref = K x_0 + f_0 (1, steps) [N]. The arm's mass and damper are not here: MuJoCo carries
    them (the master's body mass and joint damping), so the damper is integrated implicitly.
    """
    f_h[w, 0] = arm_spring(p[w, 0], ref[w, 0, k], x_m[w, 0])


def arm_signals(cfg: ArmOperator, signals: dict[str, np.ndarray], *, dt: float) -> dict[str, np.ndarray]:
    """The arm's signals from a finished trace (docs/algorithms.md §8.2), each (n,):

    * ``f_arm`` [N]: the arm's force on the handle over sample k, f_h(k) - B v_m(k+1) (the implicit damper
      acts with the end-of-step velocity; the last sample uses v_m(n-1)).
    * ``E_arm`` [J]: the energy in the arm's spring, K/2 (x_m - x_eq)^2 with x_eq = x_0 + f_0 / K (the
      intention's rest point; 0 when K = 0).
    * ``E_arm_out`` [J]: the energy the arm delivered to the master up to t_k, exactly:
      sum_{j<k} (f_h(j) - B v_m(j+1)) (x_m(j+1) - x_m(j)).
    * ``f_int`` [N]: the intention force f_0(t_k).
    """
    n = len(signals["x_m"])
    t = np.arange(n) * dt
    x0, f0 = evaluate(cfg.reference, t), evaluate(cfg.profile, t)
    x, v, f_h = signals["x_m"], signals["v_m"], signals["f_h"]
    v_end = np.empty(n)
    v_end[:-1], v_end[-1:] = v[1:], v[-1:]
    f_arm = f_h - cfg.damping * v_end
    x_eq = x0 + (f0 / cfg.stiffness if cfg.stiffness > 0 else 0.0)
    e_arm = 0.5 * cfg.stiffness * (x - x_eq) ** 2
    out = np.zeros(n)
    np.cumsum(f_arm[:-1] * np.diff(x), out=out[1:])
    return {"f_arm": f_arm, "E_arm": e_arm, "E_arm_out": out, "f_int": f0}


def replayed(cfg: ReplayOperator, *, dt: float, steps: int) -> np.ndarray:
    """The replay's recorded signal at the run's samples (steps,) (:func:`teleop_mj.config.recorded.resample`)."""
    t, x = read_recording(cfg.file, cfg.signal)
    return resample(t, x, dt=dt, steps=steps)


@njit(OPERATOR)
def device_coupling(k, w, p, s, ref, x_m, v_m, f_h):
    """f_h = K_c (x_dev - x_m) + B_c (v_dev - v_m): a real device's measured state drives the simulated master
    through a virtual coupling (a spring-damper between the two; Colgate, Stanley & Brown, "Issues in the
    haptic display of tool use", IROS 1995; Adams & Hannaford, IEEE T-RA 15(3), 1999), docs/live.md.

    p = (K_c [N/m], B_c [N s/m]); ref = (2, steps): x_dev [m] ``ref[w, 0, k]`` and v_dev [m/s]
    ``ref[w, 1, k]``, written sample by sample by the live link before sample k runs. One axis.
    The coupling is passive for any K_c, B_c >= 0 in continuous time; sampled, it is stable on the master's
    mass M_m while K_c dt^2 / M_m and B_c dt / M_m are well below 4 and 2 (defaults: 0.01 and 0.1).
    """
    f_h[w, 0] = p[w, 0] * (ref[w, 0, k] - x_m[w, 0]) + p[w, 1] * (ref[w, 1, k] - v_m[w, 0])


@dataclass(frozen=True)
class Operator:
    """An operator law and its data for one run.

    Attributes:
        law: the compiled :data:`~teleop_mj.core.signatures.OPERATOR` kernel.
        params: (n_p,) float64, the law's parameters; state_size: entries of its state (zero at the start).
        ref: (d, steps) float64, the law's precomputed input, one row per task axis.
        x_ref: the recorded reference position (steps,) [m] for d = 1, (d, steps) for d > 1, or None when
            the operator tracks none.
        derive: the operator's own signals from the finished trace, ``derive(signals) -> {name: (n,)}``,
            or None.
    """

    law: object
    params: np.ndarray
    state_size: int
    ref: np.ndarray
    x_ref: np.ndarray | None
    derive: Callable[[dict[str, np.ndarray]], dict[str, np.ndarray]] | None = None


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


def create(cfg: PidOperator | ForceOperator | ReplayOperator | ArmOperator | UdpOperator, *, dt: float,
           steps: int, d: int = 1) -> Operator:
    """The operator of ``operator.type`` for a task space of d axes (d = 1: the 1-DoF scene) (pid:
    :func:`pid_force`; force and a replayed f_h: :func:`profile_force`; a replayed x_ref: :func:`pid_force`
    on it; arm: :func:`arm_force`; udp: force mode :func:`profile_force` over the received forces, state mode
    :func:`device_coupling`; their ``ref`` is zero until the live link writes it, sample by sample). Replay,
    arm and udp drive the 1-DoF scene only (the config refuses them with MJCF devices)."""
    t = np.arange(steps) * dt
    if cfg.type == "pid":
        ref = _rows(cfg.reference, t, d, "operator.reference")
        return Operator(pid_force, np.array([cfg.kp, cfg.ki, cfg.kd, dt], dtype=float), d, ref,
                        ref[0] if d == 1 else ref)
    if cfg.type == "force":
        return Operator(profile_force, np.zeros(1), 1, _rows(cfg.profile, t, d, "operator.profile"), None)
    if d != 1:  # unreachable: the config refuses these operators with MJCF devices
        raise ValueError(f"operator.type: {cfg.type} drives the 1-DoF scene only")
    if cfg.type == "udp":
        if cfg.mode == "force":
            return Operator(profile_force, np.zeros(1), 1, np.zeros((1, steps)), None)
        return Operator(device_coupling, np.array([cfg.stiffness, cfg.damping], dtype=float), 1,
                        np.zeros((2, steps)), None)
    if cfg.type == "replay":
        rec = np.ascontiguousarray(replayed(cfg, dt=dt, steps=steps), dtype=float)
        if cfg.signal == "x_ref":
            return Operator(pid_force, np.array([*cfg.gains(), dt], dtype=float), 1, rec[None], rec)
        return Operator(profile_force, np.zeros(1), 1, rec[None], None)
    # arm
    x0 = evaluate(cfg.reference, t)
    drive = np.ascontiguousarray(cfg.stiffness * x0 + evaluate(cfg.profile, t), dtype=float)
    return Operator(arm_force, np.array([cfg.stiffness], dtype=float), 1, drive[None], x0,
                    lambda signals: arm_signals(cfg, signals, dt=dt))
