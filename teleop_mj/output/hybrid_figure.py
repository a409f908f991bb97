"""``hybrid.png``: magnitude and phase of the four Lawrence hybrid matrix entries, analytic (line) and
identified (markers), with Llewellyn's verdict in the title (matplotlib, the optional ``plot`` extra).
"""
from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np

from teleop_mj.analysis.hybrid import HybridAnalysis
from teleop_mj.analysis.report import ENTRIES as _ENTRIES

__all__ = ["write_figure"]


def write_figure(path: Path, result: HybridAnalysis, identification: Any | None = None, *,
                 title: str = "") -> None:
    """Bode-style figure: |H̄ij| (log-log) and phase [deg] for the four entries, analytic and identified."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    units = ("N s/m", "-", "-", "m/(N s)")
    fig, axes = plt.subplots(2, 4, figsize=(15, 6.5), sharex=True, constrained_layout=True)
    f = result.frequency_hz
    for i, name in enumerate(_ENTRIES):
        h = result.lawrence[:, i // 2, i % 2]
        mag, ph = axes[0, i], axes[1, i]
        with np.errstate(divide="ignore"):
            mag.loglog(f, np.where(np.abs(h) > 0, np.abs(h), np.nan), label=f"analytic ({result.operators.domain})")
        ph.semilogx(f, np.where(np.abs(h) > 0, np.degrees(np.angle(h)), np.nan))  # no phase for H̄ij = 0
        if identification is not None:
            hi = identification.lawrence[:, i // 2, i % 2]
            fi = identification.frequency_hz
            hd = identification.analytic_discrete[:, i // 2, i % 2]
            mag.loglog(fi, np.abs(hd), "k--", lw=1, label="analytic (sampled loop)")
            ph.semilogx(fi, np.degrees(np.angle(hd)), "k--", lw=1)
            mag.loglog(fi, np.abs(hi), "o", ms=4, label="identified (MuJoCo)")
            ph.semilogx(fi, np.degrees(np.angle(hi)), "o", ms=4)
        mag.set_title(f"H̄{name[1:]} [{units[i]}]")
        ph.set_xlabel("frequency [Hz]")
        mag.grid(True, which="both", alpha=0.3)
        ph.grid(True, which="both", alpha=0.3)
        ph.set_ylim(-185, 185)
    axes[0, 0].legend(fontsize=8)
    axes[0, 0].set_ylabel("magnitude")
    axes[1, 0].set_ylabel("phase [deg]")
    lw = result.llewellyn
    verdict = "absolutely stable" if lw.absolutely_stable else "not absolutely stable"
    fig.suptitle(f"{title}  Lawrence hybrid matrix;  Llewellyn η_min = {lw.eta_min:.4g} "
                 f"at {lw.omega_min / (2 * math.pi):.3g} Hz ({verdict})")
    fig.savefig(path, dpi=110)
    plt.close(fig)
