"""Metrics over a finished trace (pure functions; nothing here runs in the loop).

Contract names: ``contact_force_rmse`` (RMS of f_h - f_e over the samples in contact, the samples where
the wall force is positive; None when there is none), ``position_rmse`` (RMS of x_m - x_s over the run),
``max_penetration`` (max of x_s - wall position, >= 0; with a plane or box the tip sphere's depth by its closed
form, :func:`teleop_mj.core.contact.tip_penetration`) [m], ``contact_samples``, ``stable``,
``stability`` and ``stability_reason`` (:func:`classify_stability`).
The simulator adds ``steps`` and ``us_per_step``; couplings add their own.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

__all__ = [
    "compute_metrics",
    "rms",
    "rms_ratio",
    "task_force",
    "classify_stability",
    "Stability",
    "STABILITY_CLASSES",
    "WINDOW_FRACTION",
    "MIN_WINDOW_S",
    "DECAY_RATIO",
    "PEAK_FRACTION",
    "MOTION_FLOOR",
]

#: The classes of :func:`classify_stability`; ``stable`` is true for the first only.
STABILITY_CLASSES = ("settled", "oscillating", "diverged")
#: Length of each of the two compared windows, as a fraction of the run (the last quarter and the one before).
WINDOW_FRACTION = 0.25
#: Shortest window the oscillation test accepts [s]; below it the run is too short to judge.
MIN_WINDOW_S = 0.5
#: The motion "does not decay" when its RMS over the last window is at least this fraction of the window
#: before's: a decay time constant w / ln(1/0.8) = 4.5 windows, longer than the run (4 windows). Chosen
#: between what the README's maps measured (10 s runs): limit cycles that still bounce after 40 s had
#: ratios >= 0.82 (RMS over a window that is not a whole number of cycles jitters), slow transients
#: that settle by 40 s had 0.50-0.77.
DECAY_RATIO = 0.8
#: ... or when it is still at least this fraction of the largest earlier window's (the run's peak motion):
#: an irregular limit cycle (bounces of uneven size) can have a window ratio below DECAY_RATIO without
#: coming down. On the same maps: limit cycles >= 0.24 of their peak window when their ratio was >= 0.8,
#: >= 0.47 when it was not; transients that settle by 40 s <= 0.26.
PEAK_FRACTION = 0.4
#: Velocity fluctuation under which a run is at rest whatever the ratio [m/s RMS] (sensor noise, round-off).
MOTION_FLOOR = 2.0e-2


def rms(x: np.ndarray) -> float:
    return float(np.sqrt(np.mean(np.square(x)))) if len(x) else float("nan")


def rms_ratio(applied: np.ndarray, demanded: np.ndarray) -> float | None:
    """RMS(applied) / RMS(demanded): how much of a demanded force was applied (None if none demanded)."""
    den = rms(demanded)
    return rms(applied) / den if den > 0 else None


def task_force(signals: dict[str, np.ndarray], side: str) -> np.ndarray:
    """The coupling's force on ``side`` (``"m"`` or ``"s"``) in the task space, along ``x_<side>`` [N]: the
    1-DoF scene's ``tau_<side>``, or ``tau_<side>_task`` (T, d) of MJCF devices (whose ``tau_<side>`` holds
    the joint torques J^T tau, (T, n_joints)). A coupling's port work, budgets and demand ratios are in
    the task space, against this force."""
    return signals.get(f"tau_{side}_task", signals[f"tau_{side}"])


@dataclass(frozen=True)
class Stability:
    """The outcome of :func:`classify_stability`.

    Attributes:
        label: one of :data:`STABILITY_CLASSES`.
        reason: one line: the stop reason for ``diverged``, else the figures the test compared.
        late, early: velocity fluctuation over the last window and the window before [m/s RMS]
            (NaN when not measured).
        peak: the largest fluctuation of the windows before the last [m/s RMS] (NaN when not measured).
        window_s: length of each window [s] (0 when not measured).
        period_s: the input period removed from the motion [s] (0: constant input, NaN: not measured).
    """

    label: str
    reason: str
    late: float = float("nan")
    early: float = float("nan")
    peak: float = float("nan")
    window_s: float = 0.0
    period_s: float = float("nan")


def _input_profiles(experiment) -> list[tuple[Any, float | None]]:
    """The exogenous inputs' profiles, each with its period [s] (None: not periodic).

    The operator's reference (``pid``) or force profile (``force``) and the environment's force profile
    (``environment.type: force`` or ``spring``). Sensor noise, channel loss and jitter are not inputs here:
    they are judged through the floor.
    """
    op = experiment.operator
    if op.type == "replay":  # a recording: a rest-or-not input, judged by its samples (_replay_input)
        profiles = []
    elif op.type == "arm":
        profiles = [op.reference, op.profile]
    else:
        profiles = [op.reference if op.type == "pid" else op.profile]
    if profiles and isinstance(profiles[0], tuple):  # one profile per task axis
        profiles = list(profiles[0])
    env = experiment.environment
    if env.type in ("force", "spring") and env.profile is not None:
        profiles.append(env.profile)
    out = []
    for p in profiles:
        if isinstance(p.value, tuple):  # a constant vector: constant on every axis
            p = p.model_copy(update={"value": 0.0})
        period = None
        if p.type == "sine" and p.frequency > 0:
            period = 1.0 / p.frequency
        elif p.type == "multisine":
            period = p.period / math.gcd(*p.harmonics)
        out.append((p, period))
    return out


def _replay_input(experiment, signals: dict[str, np.ndarray], start: int, n: int) -> np.ndarray:
    """A replay operator's recorded input at samples start .. n-1, as the run used it: ``x_ref`` (the
    PID's reference), or ``f_h`` (applied open loop: the trace's f_h is the recording's value at each
    sample, docs/algorithms.md §8.1). Never the file read again: it may have changed since the run began."""
    name = "x_ref" if experiment.operator.signal == "x_ref" else "f_h"
    return np.asarray(signals[name][start:n], dtype=float)


def _shifted(x: np.ndarray, lag: float, k0: int, k1: int) -> np.ndarray:
    """x at samples k - lag for k in [k0, k1), linearly interpolated (lag >= 0 in samples, k0 - lag >= 0)."""
    i = int(math.floor(lag))
    frac = lag - i
    a = x[k0 - i:k1 - i]
    if frac == 0.0:
        return a
    return (1.0 - frac) * a + frac * x[k0 - i - 1:k1 - i - 1]


def classify_stability(experiment, signals: dict[str, np.ndarray], *, stop_reason: str) -> Stability:
    """Settled, sustained oscillation (limit cycle) or diverged.

    * ``diverged``: the run stopped early (``stop_reason`` is not ``"completed"``): a position left its
      device's ``workspace`` (or ``sim.bound``), an actuator force left ``sim.force_bound``, or MuJoCo
      reported a bad acceleration.
    * Otherwise the motion over the last part of the run is compared with the window before it. Each window
      is :data:`WINDOW_FRACTION` of the run (the last quarter and the quarter before), at least
      :data:`MIN_WINDOW_S`. The motion is the deviation from the forced steady state, which the exogenous
      inputs (the operator's reference or force profile, an environment force profile) decide over the two
      windows: if they are constant there the steady state is rest and the deviation is the velocity
      itself, d(t) = v(t); if they repeat with period T (sine, multisine) the steady state is T-periodic and
      d(t) = v(t) - v(t - T) (linear interpolation when T is not a whole number of samples; the windows
      shrink, down to the minimum, so that t - T stays inside the run). The fluctuation of a window is

      .. math:: a(W) = \\sqrt{\\operatorname{mean}_W\\big((d_m - \\bar d_m)^2 + (d_s - \\bar d_s)^2\\big)}

      [m/s RMS], with the window means removed (a steady drift is not an oscillation; it is divergence
      once it leaves the workspace). ``oscillating`` when :math:`a(W_2) > a_0` and either
      :math:`a(W_2) \\ge \\rho\\, a(W_1)` or :math:`a(W_2) \\ge \\kappa \\max_j a(W_j)` over all the earlier
      windows W_j (the same length, back to the start of the run), with the floor :math:`a_0` =
      :data:`MOTION_FLOOR` = 0.02 m/s, :math:`\\rho` = :data:`DECAY_RATIO` = 0.8 (a decay time constant
      longer than the run) and :math:`\\kappa` = :data:`PEAK_FRACTION` = 0.4 (it has not come down from the
      run's peak motion); else ``settled``. A transient slower than that is classed ``oscillating``: run
      longer to tell.
    * When the inputs are neither constant nor periodic over the windows (a chirp, a sine whose period
      does not fit twice in the run's second half) or the run is shorter than two minimum windows, the
      motion cannot be told from the forced response: the class is ``settled`` (bounded) and the reason
      says ``oscillation not assessed`` and why.

    Args:
        experiment: the resolved config (inputs, dt).
        signals: the trace; uses ``v_m``, ``v_s`` (n,) [m/s].
        stop_reason: the simulator's ``Result.reason``.
    """
    if stop_reason != "completed":
        return Stability("diverged", stop_reason)
    if experiment.operator.type == "udp":
        return Stability("settled", "bounded; oscillation not assessed (the operator is a live device: its "
                                    "input is not known in advance)")
    v_m, v_s = np.asarray(signals["v_m"], dtype=float), np.asarray(signals["v_s"], dtype=float)
    n = len(v_m)
    dt = experiment.sim.dt
    min_w = max(int(math.ceil(MIN_WINDOW_S / dt)), 2)
    w = int(round(WINDOW_FRACTION * n))
    if w < min_w:
        return Stability("settled", f"bounded; oscillation not assessed (a run of {n * dt:g} s is shorter "
                                    f"than two {MIN_WINDOW_S:g} s windows)")
    from teleop_mj.core.operator import evaluate

    # Only the last 2 w samples and one period before them are ever read: evaluate the inputs there (a
    # whole-run evaluation would be the largest temporary of the run's end, ~30 B per sample).
    profiles = _input_profiles(experiment)
    reach = max((p for _, p in profiles if p is not None), default=0.0) / dt
    start = max(0, n - 2 * w - int(math.ceil(reach)) - 2)
    t = np.arange(start, n) * dt
    inputs = [(evaluate(prof, t), p) for prof, p in profiles]  # sample k is row k - start
    if experiment.operator.type == "replay":
        inputs.append((_replay_input(experiment, signals, start, n), None))  # never periodic: constant, or not assessed
    changing = [(u, p) for u, p in inputs if np.ptp(u[n - 2 * w - start:]) != 0.0]
    lag = 0.0
    if changing:
        periods = {p for _, p in changing}
        if None in periods or len(periods) > 1:
            return Stability("settled", "bounded; oscillation not assessed (the inputs over the last half of "
                                        "the run are neither constant nor of one period)")
        period = periods.pop()
        lag = period / dt
        w = min(w, (n - int(math.ceil(lag))) // 2)  # t - T stays in the run: n - 2w - ceil(lag) >= 0
        if w < min_w:
            return Stability("settled", f"bounded; oscillation not assessed (the input period {period:g} s "
                                        f"and two {MIN_WINDOW_S:g} s windows do not fit in {n * dt:g} s)")
        for u, _ in changing:
            ref = _shifted(u, lag, n - 2 * w - start, n - start)
            if not np.allclose(u[n - 2 * w - start:], ref, rtol=0.0, atol=1e-3 * (1.0 + float(np.max(np.abs(u))))):
                return Stability("settled", f"bounded; oscillation not assessed (the inputs do not repeat "
                                            f"with period {period:g} s over the last part of the run)")

    def fluctuation(k0: int, k1: int) -> float:
        total = 0.0
        for v in (v_m, v_s):
            d = v[k0:k1] - _shifted(v, lag, k0, k1) if lag else v[k0:k1]
            # each task axis's mean removed ((n, d) signals; a (n,) signal is the one-axis case)
            total += float(np.sum(np.mean(np.square(d - np.mean(d, axis=0)), axis=0)))
        return math.sqrt(total)

    late, early = fluctuation(n - w, n), fluctuation(n - 2 * w, n - w)
    # The earlier windows, back to the start of the run (or to one period after it): the reference for
    # "has the motion come down at all" (the response to the operator's step, the first bounces).
    peak, k1 = early, n - 2 * w
    while k1 - w >= int(math.ceil(lag)):
        peak = max(peak, fluctuation(k1 - w, k1))
        k1 -= w
    span = w * dt
    what = "velocity" if not lag else f"deviation from the {lag * dt:g} s-periodic response"
    base = dict(late=late, early=early, peak=peak, window_s=span, period_s=lag * dt)
    ratio = late / early if early > 0 else math.inf
    of_peak = late / peak if peak > 0 else math.inf
    head = f"{what} fluctuation {late:.3g} m/s RMS over the last {span:g} s"
    if late <= MOTION_FLOOR:
        return Stability("settled", f"at rest: {head} <= floor {MOTION_FLOOR:g} m/s", **base)
    figures = (f"{ratio:.3g} x the {span:g} s before, {of_peak:.3g} x the largest earlier {span:g} s window")
    if ratio >= DECAY_RATIO or of_peak >= PEAK_FRACTION:
        return Stability("oscillating", f"sustained: {head}, {figures} (>= {DECAY_RATIO:g} or >= {PEAK_FRACTION:g}, "
                                        f"above the {MOTION_FLOOR:g} m/s floor)", **base)
    return Stability("settled", f"decaying: {head}, {figures} (< {DECAY_RATIO:g} and < {PEAK_FRACTION:g})", **base)


def _norm(a: np.ndarray) -> np.ndarray:
    """|a| over the task axes of an (n, d) signal."""
    return np.sqrt(np.sum(np.square(a), axis=1))


def compute_metrics(experiment, signals: dict[str, np.ndarray], *, stop_reason: str,
                    axes: tuple[str, ...] = ()) -> dict[str, Any]:
    """The contract metrics of a trace (see the module docstring); ``stop_reason`` is ``Result.reason``.

    Task-space signals ((n, d) arrays of MJCF devices, ``axes`` their d labels): the same names over the
    norms of the axes (``position_rmse`` = RMS of |x_m - x_s|, ``contact_force_rmse`` = RMS of
    |f_h - f_e| over the samples with f_e != 0), plus per axis ``position_rmse_<axis>`` and
    ``contact_force_rmse_<axis>``.
    """
    if np.ndim(signals["x_m"]) == 2:
        return _vector_metrics(experiment, signals, stop_reason=stop_reason, axes=axes)
    f_h, f_e, x_m, x_s = signals["f_h"], signals["f_e"], signals["x_m"], signals["x_s"]
    contact = f_e > 0.0
    n_contact = int(np.count_nonzero(contact))
    env = experiment.environment
    if env.type == "wall" and len(x_s):
        penetration = max(float(np.max(x_s - env.position)), 0.0)
    else:
        penetration = 0.0
    cls = classify_stability(experiment, signals, stop_reason=stop_reason)
    return {
        "contact_force_rmse": rms(f_h[contact] - f_e[contact]) if n_contact else None,
        "position_rmse": rms(x_m - x_s) if len(x_m) else None,
        "max_penetration": penetration,
        "contact_samples": n_contact,
        "stable": cls.label == "settled",
        "stability": cls.label,
        "stability_reason": cls.reason,
    }


def _max_tip_penetration(experiment, signals: dict[str, np.ndarray], contact: np.ndarray) -> float:
    """max over the contact samples of the slave tip's penetration into a plane/box [m] (0 without one):
    the closed form of :func:`teleop_mj.core.contact.tip_penetration` at the recorded ``q_s``."""
    from teleop_mj.config.schema import GEOMETRIC_ENVIRONMENTS

    env = experiment.environment
    if env.type not in GEOMETRIC_ENVIRONMENTS or not contact.any() or "q_s" not in signals:
        return 0.0
    from teleop_mj.core.contact import tip_penetration

    depth = tip_penetration(env, experiment.slave.model, signals["q_s"][contact])
    return max(float(np.max(depth)), 0.0)


def _vector_metrics(experiment, signals: dict[str, np.ndarray], *, stop_reason: str,
                    axes: tuple[str, ...]) -> dict[str, Any]:
    """:func:`compute_metrics` of (n, d) task-space signals."""
    f_h, f_e, x_m, x_s = signals["f_h"], signals["f_e"], signals["x_m"], signals["x_s"]
    n, d = x_m.shape
    axes = axes or tuple(str(i) for i in range(d))
    contact = _norm(f_e) > 0.0
    n_contact = int(np.count_nonzero(contact))
    cls = classify_stability(experiment, signals, stop_reason=stop_reason)
    out: dict[str, Any] = {
        "contact_force_rmse": rms(_norm(f_h[contact] - f_e[contact])) if n_contact else None,
        "position_rmse": rms(_norm(x_m - x_s)) if n else None,
        "max_penetration": _max_tip_penetration(experiment, signals, contact),
        "contact_samples": n_contact,
        "stable": cls.label == "settled",
        "stability": cls.label,
        "stability_reason": cls.reason,
    }
    for i, name in enumerate(axes):
        out[f"position_rmse_{name}"] = rms(x_m[:, i] - x_s[:, i]) if n else None
        out[f"contact_force_rmse_{name}"] = (rms(f_h[contact, i] - f_e[contact, i]) if n_contact else None)
    return out
