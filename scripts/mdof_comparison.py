"""Print the README's multi-DoF comparison table (issue 16) and draw its per-axis force-tracking figure.

    PYTHONPATH=. python scripts/mdof_comparison.py [FIGURE.png]

Runs every ``configs/mdof_<arch>_plane_delay10.yaml`` (phantom3 driving panda7 onto a plane, delay 10)
once, without recording, and prints per architecture: position RMSE (RMS of |x_m - x_s|), contact-force
RMSE (RMS of |f_h - f_e| over the contact samples), max penetration of the tip sphere, the samples in
contact, the stability class and the loop's us/step (one run: read it against the ``bench`` line, the
machine is shared). With a path, also writes the figure: f_h and f_e per task axis for four architectures.
"""
from __future__ import annotations

import sys
from pathlib import Path

ARCHS = ("pp", "pf", "four_channel", "scattering_pf", "scattering_pp", "two_layer_pf", "two_layer_pp",
         "tdpa_pf", "tdpa_pp")
DRAWN = ("pp", "four_channel", "scattering_pf", "two_layer_pp")


def runs(root: Path) -> dict:
    from teleop_mj import config
    from teleop_mj.core.loop import simulate

    return {a: simulate(config.load(root / "configs" / f"mdof_{a}_plane_delay10.yaml")) for a in ARCHS}


def table(results: dict) -> str:
    rows = ["| architecture | config | position RMSE [mm] | contact-force RMSE [N] | max penetration [mm] | "
            "contact samples | stability | µs/step |", "|---|---|---|---|---|---|---|---|"]
    for arch, r in results.items():
        m = r.metrics
        force = "–" if m["contact_force_rmse"] is None else f"{m['contact_force_rmse']:.3f}"
        rows.append(f"| {arch} | `mdof_{arch}_plane_delay10` | {m['position_rmse'] * 1e3:.2f} | {force} | "
                    f"{m['max_penetration'] * 1e3:.3f} | {m['contact_samples']} | {m['stability']} | "
                    f"{m['us_per_step']:.1f} |")
    return "\n".join(rows)


def figure(results: dict, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(len(DRAWN), 3, figsize=(11, 2.2 * len(DRAWN)), sharex=True, sharey="col")
    for row, arch in zip(axes, DRAWN):
        s = results[arch].signals
        for i, (ax, name) in enumerate(zip(row, "xyz")):
            ax.plot(s["t"], s["f_h"][:, i], lw=1.0, label="f_h (operator on master)")
            ax.plot(s["t"], s["f_e"][:, i], lw=1.0, label="f_e (slave on plane)")
            ax.grid(alpha=0.3)
            if row is axes[0]:
                ax.set_title(f"axis {name}")
            if i == 0:
                ax.set_ylabel(f"{arch}\n[N]")
    for ax in axes[-1]:
        ax.set_xlabel("t [s]")
    axes[0][0].legend(fontsize=7, loc="lower left")
    fig.suptitle("phantom3 -> panda7 onto the plane z = 0.5 m, delay 10: approach, press, slide")
    fig.tight_layout()
    fig.savefig(path, dpi=90)


if __name__ == "__main__":
    root = Path(__file__).resolve().parents[1]
    results = runs(root)
    print(table(results))
    if len(sys.argv) > 1:
        figure(results, Path(sys.argv[1]))
