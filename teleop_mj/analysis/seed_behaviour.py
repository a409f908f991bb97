"""The seed's stated behaviour of the delayed architectures, measured: tracking lag, contact gap, force ratio.

The seed says of its wave-variable and two-layer runs (seed §5.1, §5.2, §6.1, §6.2) that the slave follows
"with minimal delay" in free motion and that in contact the wall is rendered with f_h = f_e at the
operator, as in the undelayed four-channel (seed figure 3: ~31 N on a Ke = 200 N/m wall at 0.8 m). For
a pair of runs (free motion, contact) of one architecture this module measures:

* ``lag_ms``: the tracking lag of the slave behind the master in free motion [ms], the shift τ >= 0 that
  minimises RMS(x_s(t) - x_m(t - τ)) (a whole number of samples, at most ``max_lag``);
* ``tracking_error``: max |x_m - x_s| in free motion [m];
* ``contact_gap``: mean of x_m - x_s over the contact samples (f_e > 0) of the contact run [m];
* ``peak_force``: max f_e of the contact run [N];
* ``force_ratio``: mean f_h / mean f_e over the contact samples [-] (1: the operator feels the wall).

:data:`SEED_PAIRS` lists the shipped configs and their tuned counterparts (``configs/tuned_*``);
:func:`table` renders the README's table (``scripts/seed_behaviour_table.py``).
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

__all__ = ["Behaviour", "SEED_PAIRS", "tracking_lag", "contact_figures", "behaviour", "measure_pair", "table"]

#: (architecture label, free-motion config stem, contact config stem), shipped then tuned (issue 12.7).
SEED_PAIRS: tuple[tuple[str, str, str], ...] = (
    ("scattering PF", "fig14_scattering_pf_free_sine", "fig15_scattering_pf_contact_sine"),
    ("scattering PP", "fig19_scattering_pp_free_sine", "fig20_scattering_pp_contact_sine"),
    ("two-layer PF", "fig26_two_layer_pf_free_sine", "fig27_two_layer_pf_contact_sine"),
    ("two-layer PP", "fig31_two_layer_pp_free_sine", "fig32_two_layer_pp_contact_sine"),
)


@dataclass(frozen=True)
class Behaviour:
    """The figures of one architecture (see the module docstring); units ms, m, m, N, -."""

    lag_ms: float
    tracking_error: float
    contact_gap: float
    peak_force: float
    force_ratio: float


def tracking_lag(lead: np.ndarray, follow: np.ndarray, *, dt: float, max_lag: float = 0.5) -> float:
    """The delay [s] of ``follow`` behind ``lead`` (both (n,) positions [m] sampled every dt [s]).

    τ = s dt with s in {0, ..., max_lag/dt} minimising RMS(follow[s:] - lead[:n-s]) (the first minimum).
    """
    a, b = np.asarray(lead, dtype=float), np.asarray(follow, dtype=float)
    n = min(a.size, b.size, int(round(max_lag / dt)) + 1)
    errs = [float(np.mean(np.square(b[s:] - a[: a.size - s]))) for s in range(n)]
    return int(np.argmin(errs)) * dt


def contact_figures(signals: dict[str, np.ndarray]) -> tuple[float, float, float]:
    """(contact gap [m], peak f_e [N], force ratio [-]) of a run; NaN when it never touched the wall."""
    f_e, f_h = signals["f_e"], signals["f_h"]
    c = f_e > 0.0
    if not np.any(c):
        return float("nan"), 0.0, float("nan")
    gap = float(np.mean(signals["x_m"][c] - signals["x_s"][c]))
    return gap, float(np.max(f_e)), float(np.mean(f_h[c]) / np.mean(f_e[c]))


def behaviour(free: dict[str, np.ndarray], contact: dict[str, np.ndarray], *, dt: float) -> Behaviour:
    """The figures from a free-motion and a contact run's signals (``x_m, x_s, f_h, f_e``, each (n,))."""
    gap, peak, ratio = contact_figures(contact)
    return Behaviour(
        lag_ms=1e3 * tracking_lag(free["x_m"], free["x_s"], dt=dt),
        tracking_error=float(np.max(np.abs(free["x_m"] - free["x_s"]))),
        contact_gap=gap, peak_force=peak, force_ratio=ratio,
    )


def measure_pair(free: str | Path, contact: str | Path) -> Behaviour:
    """Run both configs (no recording) and measure them. Raises ValueError if a run diverged."""
    from teleop_mj import config
    from teleop_mj.core.loop import simulate

    signals = []
    for path in (free, contact):
        exp = config.load(path, ["recording.rerun=false"])
        result = simulate(exp)
        if not result.stable:
            raise ValueError(f"{Path(path).stem}: {result.reason}")
        signals.append(result.signals)
    return behaviour(signals[0], signals[1], dt=exp.sim.dt)


def table(configs_dir: str | Path) -> str:
    """The README table: for each of :data:`SEED_PAIRS`, shipped and ``tuned_`` configs (markdown)."""
    d = Path(configs_dir)
    lines = [
        "| architecture | configs | tracking lag [ms] | max x_m − x_s, free [cm] | contact gap [cm] | peak f_e [N] | f_h / f_e |",
        "|---|---|---|---|---|---|---|",
    ]
    for label, free, contact in SEED_PAIRS:
        for prefix, kind in (("", "shipped"), ("tuned_", "tuned")):
            b = measure_pair(d / f"{prefix}{free}.yaml", d / f"{prefix}{contact}.yaml")
            lines.append(
                f"| {label} ({kind}) | `{prefix}{free[:5]}`, `{prefix}{contact[:5]}` | {b.lag_ms:.0f} | "
                f"{100 * b.tracking_error:.1f} | {100 * b.contact_gap:.1f} | {b.peak_force:.1f} | {b.force_ratio:.2f} |"
            )
    return "\n".join(lines)
