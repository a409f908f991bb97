"""Figures of ``teleop-mj estimate --plot`` and ``teleop-mj identify --plot`` (seed §3-4, figures 7-13).

Estimation (one figure per seed figure; rows velocity and acceleration, columns the whole log and a zoom
on its first seconds, where the time-varying Kalman gain has not yet converged to the steady-state one):

======================  =============================  ===================================
file                    estimators drawn               seed figure
======================  =============================  ===================================
``fig07_kalman_filter``     ``kf, kf_ss, euler_lpf``   7: filter, steady-state filter, Euler + LPF
``fig08_kalman_predictor``  ``kp, kp_ss, euler_lpf``   8: predictor, steady-state predictor
``fig09_kalman_smoother``   ``kf, rts``                9: filter vs RTS smoother
======================  =============================  ===================================

Identification (DC motor ``V = (tau/k) dw/dt + (1/k) w``):

* ``fig10_ls_fit``: measured V against the LS prediction phi beta, and the velocity w used as regressor
  against the velocity the LS model predicts when driven by V (output error).
* ``fig11_rls``: k(t) and tau(t) of RLS, with the batch LS values.
* ``fig12_adaptive``: k(t), tau(t) of the gradient law and its step gain Ts g |phi|^2 against the stability
  bound 2; the title says whether the divergence check fired (and why).
* ``fig13_rls_forgetting``: k(t), tau(t) of RLS without and with a forgetting factor.

Legends use the estimator names of the CSV/JSON outputs (``kf, kf_ss, kp, kp_ss, rts, euler_lpf``;
``ls, rls, adaptive``). k(t) = 1/beta_2(t) and tau(t) = beta_1/beta_2 are meaningless while beta_2 is still
near its initial 0, so the parameter axes are limited to a robust range (stated on the axis) instead of
the first samples' spikes. matplotlib's Agg backend is used (no display); files go through
:func:`teleop_mj.output.plotting.save` (palette PNG, small).
"""
from __future__ import annotations

from pathlib import Path
from typing import Mapping, Sequence

import numpy as np

from teleop_mj.output import plotting

__all__ = [
    "ESTIMATION_FIGURES",
    "IDENTIFICATION_FIGURES",
    "COLOURS",
    "estimation_figure",
    "write_estimation_figures",
    "ls_fit_figure",
    "trajectory_figure",
    "adaptive_figure",
    "write_identification_figures",
]

#: Estimation figure stem -> (estimators drawn, title).
ESTIMATION_FIGURES: dict[str, tuple[tuple[str, ...], str]] = {
    "fig07_kalman_filter": (("kf", "kf_ss", "euler_lpf"),
                            "Kalman filter, steady-state Kalman filter, Euler + low-pass (seed Fig. 7)"),
    "fig08_kalman_predictor": (("kp", "kp_ss", "euler_lpf"),
                               "Kalman predictor, steady-state Kalman predictor, Euler + low-pass (seed Fig. 8)"),
    "fig09_kalman_smoother": (("kf", "rts"), "Kalman filter and RTS smoother (seed Fig. 9)"),
}

#: Identification figure stems, in seed order (figures 10-13).
IDENTIFICATION_FIGURES = ("fig10_ls_fit", "fig11_rls", "fig12_adaptive", "fig13_rls_forgetting")

#: One colour per estimator (the same as in ``estimation.rrd``), black for the truth/measurement.
COLOURS = {
    "kf": "tab:blue", "kf_ss": "tab:orange", "kp": "tab:green", "kp_ss": "tab:red", "rts": "tab:purple",
    "euler_lpf": "0.55", "truth": "black", "measured": "black",
    "ls": "black", "rls": "tab:blue", "rls_forgetting": "tab:red", "adaptive": "tab:green",
    "reference": "tab:gray",
}
#: Line width per estimator: the baseline thin (and drawn below), so the Kalman lines stay visible.
_WIDTH = {"euler_lpf": 0.8, "truth": 1.0}
_LEGEND = {"fontsize": 7, "loc": "upper left", "bbox_to_anchor": (1.005, 1.0), "borderaxespad": 0.0,
           "frameon": False}


def _style(ax, ylabel: str) -> None:
    ax.set_ylabel(ylabel, fontsize=8)
    ax.grid(True, alpha=0.3)
    ax.tick_params(labelsize=7)


def _robust_limits(series: Sequence[np.ndarray], *, lo: float = 0.2, hi: float = 99.8,
                   margin: float = 0.08) -> tuple[float, float] | None:
    """Axis limits holding the lo..hi percentiles of every series (so that a few spikes do not flatten
    the rest), with a margin; None when nothing finite is left."""
    vals = [np.asarray(s, float) for s in series if s is not None and np.size(s)]
    vals = [v[np.isfinite(v)] for v in vals]
    vals = [v for v in vals if v.size]
    if not vals:
        return None
    a = min(float(np.percentile(v, lo)) for v in vals)
    b = max(float(np.percentile(v, hi)) for v in vals)
    if not b > a:
        pad = max(abs(a), 1.0) * 0.1
        return a - pad, b + pad
    pad = margin * (b - a)
    return a - pad, b + pad


def default_zoom(t: np.ndarray) -> float:
    """Length [s] of the zoom on the start of the log: 2 s, or a quarter of a shorter log."""
    span = float(t[-1] - t[0])
    return min(2.0, 0.25 * span)


def estimation_figure(
    t: np.ndarray,
    est: Mapping[str, np.ndarray],
    names: Sequence[str],
    *,
    velocity: np.ndarray | None = None,
    acceleration: np.ndarray | None = None,
    unit: str = "rad",
    title: str = "",
    subtitle: str = "",
    zoom_s: float | None = None,
):
    """Velocity and acceleration estimates of ``names``: whole log (left) and its first ``zoom_s`` s (right).

    Args:
        t: (n,) time [s].
        est: estimator name -> (n, 3) [position, velocity, acceleration] (``compute_estimates``).
        names: the estimators drawn, in legend order.
        velocity, acceleration: true signals (simulated data) drawn dashed black as ``truth``.
        unit: position unit (``rad`` or ``m``), for the axis labels.
        zoom_s: length of the zoom [s] (default :func:`default_zoom`); 0 for no zoom column.
    """
    plt = plotting._pyplot()
    t = np.asarray(t, float)
    zoom = default_zoom(t) if zoom_s is None else float(zoom_s)
    cols = 2 if zoom > 0 else 1
    fig, axes = plt.subplots(2, cols, figsize=(10.0 if cols == 2 else 8.5, 4.6), squeeze=False,
                             layout="constrained", sharex="col",
                             gridspec_kw={"width_ratios": [2.2, 1.0][:cols]})
    truths = (velocity, acceleration)
    labels = (f"velocity [{unit}/s]", f"acceleration [{unit}/s²]")
    for row in range(2):
        state = row + 1
        for col in range(cols):
            ax = axes[row, col]
            sel = slice(None) if col == 0 else (t <= t[0] + zoom)
            shown = []
            for name in names:
                y = np.asarray(est[name], float)[:, state]
                ax.plot(t[sel], y[sel], color=COLOURS.get(name), linewidth=_WIDTH.get(name, 1.1), label=name,
                        zorder=1.5 if name == "euler_lpf" else 2.5)
                shown.append(y[sel])
            if truths[row] is not None:
                y = np.asarray(truths[row], float)
                ax.plot(t[sel], y[sel], color=COLOURS["truth"], linestyle="--", linewidth=_WIDTH["truth"],
                        label="truth")
                shown.append(y[sel])
            lim = _robust_limits(shown)
            if lim is not None:
                ax.set_ylim(*lim)
            _style(ax, labels[row] if col == 0 else "")
            if row == 0 and col == 1:
                ax.set_title(f"first {zoom:g} s", fontsize=8, loc="left")
            if row == 1:
                ax.set_xlabel("time t [s]", fontsize=8)
        axes[row, -1].legend(**_LEGEND)
    head = title or ", ".join(names)
    fig.suptitle(head + (f"\n{subtitle}" if subtitle else ""), fontsize=8.5, x=0.01, ha="left")
    return fig


def write_estimation_figures(
    out_dir: str | Path,
    t: np.ndarray,
    est: Mapping[str, np.ndarray],
    *,
    velocity: np.ndarray | None = None,
    acceleration: np.ndarray | None = None,
    unit: str = "rad",
    subtitle: str = "",
    dpi: int = plotting.DPI,
) -> list[Path]:
    """Write the three :data:`ESTIMATION_FIGURES` as ``out_dir/<stem>.png``; returns the paths."""
    out = Path(out_dir)
    paths = []
    for stem, (names, title) in ESTIMATION_FIGURES.items():
        fig = estimation_figure(t, est, names, velocity=velocity, acceleration=acceleration, unit=unit,
                                title=title, subtitle=subtitle)
        paths.append(plotting.save(fig, out / f"{stem}.png", dpi=dpi))
    return paths


# --------------------------------------------------------------------------------------------------
# Identification
# --------------------------------------------------------------------------------------------------


def _parameter_trajectory(beta: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(k(t), tau(t)) from beta(t) (n, 2); NaN where beta_2 is 0 or beta is not finite."""
    beta = np.asarray(beta, float)
    with np.errstate(divide="ignore", invalid="ignore"):
        k = 1.0 / beta[:, 1]
        tau = beta[:, 0] / beta[:, 1]
    bad = ~np.isfinite(k) | ~np.isfinite(tau)
    k[bad] = np.nan
    tau[bad] = np.nan
    return k, tau


def _limits_after_transient(series: Sequence[np.ndarray], fixed: Sequence[float]) -> tuple[float, float] | None:
    """Robust limits over the last 90 % of each trajectory, always holding the ``fixed`` values."""
    tails = [np.asarray(s, float)[len(s) // 10:] for s in series]
    lim = _robust_limits(tails + [np.asarray([f for f in fixed if np.isfinite(f)], float)], lo=2.0, hi=98.0,
                         margin=0.15)
    return lim


def _fmt(x: float) -> str:
    return "n/a" if x is None or not np.isfinite(x) else f"{x:.4g}"


def _parameter_axes(axes, t: np.ndarray, lines: Sequence[tuple[str, str, np.ndarray, dict]],
                    ls_result, reference: tuple[str, float, float] | None, k_unit: str) -> None:
    """Draw k(t) on axes[0] and tau(t) on axes[1] for each (label, colour key, beta trajectory, style)."""
    ks, taus = [], []
    for label, key, traj, style in lines:
        k, tau = _parameter_trajectory(traj)
        axes[0].plot(t, k, color=COLOURS[key], label=label, **{"linewidth": 1.2, **style})
        axes[1].plot(t, tau, color=COLOURS[key], label=label, **{"linewidth": 1.2, **style})
        ks.append(k)
        taus.append(tau)
    fixed_k, fixed_tau = [], []
    if ls_result is not None and np.isfinite(ls_result.k) and np.isfinite(ls_result.tau):
        axes[0].axhline(ls_result.k, color=COLOURS["ls"], linestyle="--", linewidth=1.0,
                        label=f"ls (k={_fmt(ls_result.k)})")
        axes[1].axhline(ls_result.tau, color=COLOURS["ls"], linestyle="--", linewidth=1.0,
                        label=f"ls (tau={_fmt(ls_result.tau)} s)")
        fixed_k.append(ls_result.k)
        fixed_tau.append(ls_result.tau)
    if reference is not None:
        name, k_ref, tau_ref = reference
        axes[0].axhline(k_ref, color=COLOURS["reference"], linestyle=":", linewidth=1.4,
                        label=f"{name} (k={k_ref:.4g})")
        axes[1].axhline(tau_ref, color=COLOURS["reference"], linestyle=":", linewidth=1.4,
                        label=f"{name} (tau={tau_ref:.4g} s)")
        fixed_k.append(k_ref)
        fixed_tau.append(tau_ref)
    for ax, series, fixed, label in ((axes[0], ks, fixed_k, f"k [{k_unit}]"), (axes[1], taus, fixed_tau, "tau [s]")):
        lim = _limits_after_transient(series, fixed)
        if lim is not None:
            ax.set_ylim(*lim)
        _style(ax, label)
        ax.legend(**_LEGEND)
    axes[0].set_title("axes limited to the range after the first 10 % of samples", fontsize=7, loc="right",
                      color="0.4")


def ls_fit_figure(reg, ls_result, *, velocity_unit: str = "rad/s", title: str = "", subtitle: str = ""):
    """Seed Fig. 10: measured V vs the LS prediction phi beta (top); the regressor velocity vs the velocity
    of the LS model driven by the same V (bottom, output error).

    Args:
        reg: :class:`teleop_mj.motor.identification.Regressors`.
        ls_result: the ``ls`` :class:`~teleop_mj.motor.identification.IdentificationResult`.
    """
    from teleop_mj.motor import identification as idf

    plt = plotting._pyplot()
    t = np.asarray(reg.t, float)
    fig, axes = plt.subplots(2, 1, sharex=True, figsize=(8.5, 4.4), layout="constrained", squeeze=False)
    ax_v, ax_w = axes[:, 0]
    v_hat = reg.phi @ ls_result.beta
    ax_v.plot(t, reg.y, color=COLOURS["measured"], linewidth=0.8, label="V measured")
    ax_v.plot(t, v_hat, color="tab:orange", linewidth=1.0, alpha=0.85, label="ls: phi beta")
    lim = _robust_limits([reg.y, v_hat])
    if lim is not None:
        ax_v.set_ylim(*lim)
    _style(ax_v, "voltage V [V]")
    ax_v.set_title(f"R² of V = {_fmt(ls_result.r2)}, NRMSE = {_fmt(ls_result.nrmse)}", fontsize=8, loc="left")
    ax_v.legend(**_LEGEND)
    w = reg.phi[:, 1]
    ax_w.plot(t, w, color=COLOURS["measured"], linewidth=0.9, label="w (regressor)")
    oe = float("nan")
    if np.isfinite(ls_result.k) and np.isfinite(ls_result.tau) and ls_result.tau > 0:
        w_sim = idf.simulate_motor_velocity(k=ls_result.k, tau=ls_result.tau, voltage=reg.y, dt=reg.dt,
                                            omega0=float(w[0]))
        ax_w.plot(t, w_sim, color="tab:orange", linewidth=1.0, alpha=0.85, label="ls: model driven by V")
        sd = float(np.std(w))
        oe = float(np.sqrt(np.mean((w_sim - w) ** 2)) / sd) if sd > 0 else float("nan")
    ax_w.set_title(f"output error NRMSE of w = {_fmt(oe)}", fontsize=8, loc="left")
    _style(ax_w, f"velocity w [{velocity_unit}]")
    ax_w.set_xlabel("time t [s]", fontsize=8)
    ax_w.legend(**_LEGEND)
    head = title or (f"Least squares (seed Fig. 10): k = {_fmt(ls_result.k)} {velocity_unit}/V, "
                     f"tau = {_fmt(ls_result.tau)} s")
    fig.suptitle(head + (f"\n{subtitle}" if subtitle else ""), fontsize=8.5, x=0.01, ha="left")
    return fig


def trajectory_figure(t: np.ndarray, lines: Sequence[tuple[str, str, np.ndarray]], *, ls_result=None,
                      reference: tuple[str, float, float] | None = None, velocity_unit: str = "rad/s",
                      title: str = "", subtitle: str = ""):
    """k(t) and tau(t) of recursive estimates (seed Figs. 11 and 13).

    Args:
        t: (n,) time [s].
        lines: (legend label, colour key of :data:`COLOURS`, beta trajectory (n, 2)) per estimate.
        ls_result: drawn as the dashed ``ls`` line.
        reference: ``(name, k, tau)`` drawn dotted (e.g. the seed's or the true values).
    """
    plt = plotting._pyplot()
    fig, axes = plt.subplots(2, 1, sharex=True, figsize=(8.5, 4.2), layout="constrained", squeeze=False)
    _parameter_axes(axes[:, 0], np.asarray(t, float), [(lab, key, tr, {}) for lab, key, tr in lines], ls_result,
                    reference, f"{velocity_unit}/V")
    axes[-1, 0].set_xlabel("time t [s]", fontsize=8)
    fig.suptitle(title + (f"\n{subtitle}" if subtitle else ""), fontsize=8.5, x=0.01, ha="left")
    return fig


def adaptive_figure(reg, result, *, gain: float, bound: float, ls_result=None,
                    reference: tuple[str, float, float] | None = None, normalized: bool = False,
                    velocity_unit: str = "rad/s", subtitle: str = ""):
    """Seed Fig. 12: k(t), tau(t) of the gradient law and its step gain Ts g |phi|^2 against the bound 2.

    The title reports the divergence check of :func:`teleop_mj.motor.identification.gradient_adaptive`
    (``diverged`` and ``reason``); a vertical line marks where the estimates blew up, if they did.
    """
    plt = plotting._pyplot()
    t = np.asarray(reg.t, float)
    fig, axes = plt.subplots(3, 1, sharex=True, figsize=(8.5, 5.6), layout="constrained", squeeze=False,
                             gridspec_kw={"height_ratios": [1.0, 1.0, 0.8]})
    label = f"{result.method} (g={gain:.4g})"
    _parameter_axes(axes[:2, 0], t, [(label, "adaptive", result.trajectory, {})], ls_result, reference,
                    f"{velocity_unit}/V")
    n2 = np.sum(np.asarray(reg.phi, float) ** 2, axis=1)
    step = reg.dt * gain * (n2 / (1.0 + n2) if normalized else n2)
    ax = axes[2, 0]
    ax.plot(t, np.maximum(step, 1e-12), color=COLOURS["adaptive"], linewidth=0.8, label="Ts g |phi|²")
    ax.axhline(2.0, color="tab:red", linestyle="--", linewidth=1.0, label="stability bound 2")
    ax.set_yscale("log")
    positive = step[step > 0]
    if positive.size:  # the first samples (w = 0) would stretch the log axis over many decades
        ax.set_ylim(max(float(np.percentile(positive, 2.0)) / 3.0, 1e-6), max(3.0 * float(positive.max()), 4.0))
    _style(ax, "step gain [-]")
    ax.set_xlabel("time t [s]", fontsize=8)
    ax.legend(**_LEGEND)
    blown = np.flatnonzero(~np.all(np.isfinite(result.trajectory), axis=1) |
                           (np.abs(np.nan_to_num(result.trajectory, nan=np.inf)) > 1e8).any(axis=1))
    if blown.size:
        for a in axes[:, 0]:
            a.axvline(t[blown[0]], color="tab:red", linewidth=1.0, linestyle=":",
                      label="estimates blew up" if a is ax else None)
        ax.legend(**_LEGEND)
    if result.diverged:
        verdict = "DIVERGED: " + result.reason
    else:
        verdict = (f"not diverged: max step gain {result.max_step_gain:.3g} < 2 (g bound {bound:.4g}); "
                   f"final k = {_fmt(result.k)}, tau = {_fmt(result.tau)} s")
    import textwrap

    head = f"Gradient adaptive law (seed Fig. 12), g = {gain:.4g}, bound 2/(Ts max|phi|²) = {bound:.4g}"
    lines = [head] + textwrap.wrap(verdict, 120)[:3] + ([subtitle] if subtitle else [])
    fig.suptitle("\n".join(lines), fontsize=8.5, x=0.01, ha="left",
                 color="tab:red" if result.diverged else "black")
    return fig


def write_identification_figures(
    out_dir: str | Path,
    reg,
    results: Mapping[str, object],
    *,
    gain: float,
    bound: float,
    lam: float,
    forgetting_lam: float,
    normalized: bool = False,
    reference: tuple[str, float, float] | None = None,
    velocity_unit: str = "rad/s",
    subtitle: str = "",
    dpi: int = plotting.DPI,
) -> list[Path]:
    """Write the four :data:`IDENTIFICATION_FIGURES` as ``out_dir/<stem>.png``; returns the paths.

    Args:
        reg: the :class:`~teleop_mj.motor.identification.Regressors` the methods ran on.
        results: ``ls``, ``rls``, ``adaptive`` and ``rls_forgetting`` results.
        gain, bound: the adaptive law's gain and its stability bound; lam, forgetting_lam: the
            forgetting factors of ``rls`` and ``rls_forgetting``.
    """
    out = Path(out_dir)
    ls = results["ls"]
    rls = results["rls"]
    forget = results["rls_forgetting"]
    t = reg.t
    figs = {
        "fig10_ls_fit": ls_fit_figure(reg, ls, velocity_unit=velocity_unit, subtitle=subtitle),
        "fig11_rls": trajectory_figure(
            t, [(f"rls (λ={lam:g})", "rls", rls.trajectory)], ls_result=ls, reference=reference,
            velocity_unit=velocity_unit, subtitle=subtitle,
            title=f"Recursive least squares (seed Fig. 11): final k = {_fmt(rls.k)}, tau = {_fmt(rls.tau)} s"),
        "fig12_adaptive": adaptive_figure(reg, results["adaptive"], gain=gain, bound=bound, ls_result=ls,
                                          reference=reference, normalized=normalized,
                                          velocity_unit=velocity_unit, subtitle=subtitle),
        "fig13_rls_forgetting": trajectory_figure(
            t, [(f"rls (λ={lam:g})", "rls", rls.trajectory),
                (f"rls (λ={forgetting_lam:g}, memory ≈ {reg.dt / max(1.0 - forgetting_lam, 1e-12):.3g} s)",
                 "rls_forgetting", forget.trajectory)],
            ls_result=ls, reference=reference, velocity_unit=velocity_unit, subtitle=subtitle,
            title=(f"RLS with forgetting factor λ = {forgetting_lam:g} (seed Fig. 13): final k = {_fmt(forget.k)}, "
                   f"tau = {_fmt(forget.tau)} s")),
    }
    return [plotting.save(fig, out / f"{stem}.png", dpi=dpi) for stem, fig in figs.items()]
