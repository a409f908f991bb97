"""Identify k and tau of both motors in the three real logs and write docs/motor_identification.md.

Usage (from the repository root):

    python scripts/motor_identification.py --logs /work/shared/data/motor_logs --out docs/motor_identification.md

Also measures the in-loop estimators' cost per ``update`` call.
"""
from __future__ import annotations

import argparse
import math
import platform
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from teleop_mj.estimation import estimators as estimation
from teleop_mj.motor import identification as idf
from teleop_mj.io import logs

SEED_K, SEED_TAU = 15.226487, 1.212946
LOGS = ("500Hz", "1kHz", "2kHz")
MOTORS = {"master": ("M_POS", "M_VEL", "M_VOLT"), "slave": ("S_POS", "S_VEL", "S_VOLT")}
ENCODER_STEP = 3.19579e-5  # rad, the smallest position increment in the logs
R_QUANT = ENCODER_STEP**2 / 12.0  # variance of uniform quantisation


@dataclass(frozen=True)
class Preprocessing:
    label: str
    source: str  # "position" or "velocity"
    preset: idf.Preprocessing


PREPROCESSING = (
    Preprocessing("A: `--preset seed` (KF q=1e3 R=1, V unfiltered)", "position", idf.PRESETS["seed"]),
    Preprocessing("B: default `consistent` (RTS R=quantisation, 5 Hz on V and regressors, V held)", "position",
                  idf.PRESETS["consistent"]),
    Preprocessing("C: drive velocity *_VEL, as B", "velocity", idf.PRESETS["consistent"]),
)


def fmt(x: float, digits: int = 4) -> str:
    return "n/a" if not math.isfinite(x) else f"{x:.{digits}g}"


def identify_all(log_dir: Path) -> list[str]:
    rows = []
    for name in LOGS:
        table = logs.read_table(log_dir / f"master_slave_{name}.txt")
        for motor, (pos, vel, volt) in MOTORS.items():
            sig_p = logs.select_signals(table, time="TIME", position=pos, voltage=volt)
            sig_v = logs.select_signals(table, time="TIME", velocity=vel, voltage=volt)
            # reference velocity for the output-error check: zero-lag RTS estimate with the encoder's noise
            w_ref = estimation.rts_smoother(sig_p.position, estimation.ConstantAccelerationModel(
                dt=sig_p.dt, r=R_QUANT))[:, 1]
            for pre in PREPROCESSING:
                sig = sig_p if pre.source == "position" else sig_v
                reg = idf.motor_regressors(
                    t=sig.t, voltage=sig.voltage,
                    position=sig.position if pre.source == "position" else None,
                    velocity=sig.velocity if pre.source == "velocity" else None,
                    **pre.preset.as_kwargs())
                ls = idf.least_squares(reg.phi, reg.y)
                rls = idf.recursive_least_squares(reg.phi, reg.y, lam=1.0, delta=1e3)
                bound = idf.gradient_gain_bound(reg.phi, dt=reg.dt)
                ad = idf.gradient_adaptive(reg.phi, reg.y, gain=0.5 * bound, dt=reg.dt)
                ad_slow = idf.gradient_adaptive(reg.phi, reg.y, gain=1e-3 * bound, dt=reg.dt)
                if pre.source == "position":
                    w_sim = idf.simulate_motor_velocity(k=ls.k, tau=ls.tau, voltage=sig.voltage, dt=sig.dt) \
                        if ls.tau > 0 else np.full(sig.t.size, np.nan)
                    oe = float(np.sqrt(np.mean((w_sim - w_ref) ** 2)) / np.std(w_ref))
                else:
                    off = sig_p.dropped_rows - sig_v.dropped_rows  # align the two selections in time
                    w_sim = idf.simulate_motor_velocity(k=ls.k, tau=ls.tau, voltage=sig.voltage, dt=sig.dt)[off:]
                    oe = float(np.sqrt(np.mean((w_sim - w_ref) ** 2)) / np.std(w_ref))
                rows.append(
                    f"| {name} | {motor} | {pre.label} | {fmt(ls.k)} | {fmt(ls.tau)} | {fmt(rls.k)} | "
                    f"{fmt(rls.tau)} | {fmt(ad.k)} | {fmt(ad.tau)} | {fmt(ad_slow.k)} | {fmt(ad_slow.tau)} | "
                    f"{bound:.3g} | {ls.r2:.3f} | {fmt(oe, 3)} |"
                )
                print(rows[-1], flush=True)
    return rows


def bench(n: int = 200_000) -> list[str]:
    rows = []
    y = np.sin(np.arange(n) * 1e-3).tolist()
    for kind in estimation.ESTIMATOR_KINDS:
        e = estimation.make_estimator(kind, dt=1e-3, cutoff_hz=5.0 if kind == "difference" else None)
        e.reset(y[0])
        update = e.update
        best = math.inf
        for _ in range(3):
            t0 = time.perf_counter()
            for v in y:
                update(v)
            best = min(best, (time.perf_counter() - t0) / n * 1e6)
        rows.append(f"| `{kind}` | {type(e).__name__} | {best:.2f} |")
        print(rows[-1], flush=True)
    return rows


def _kept_bench(path: Path) -> tuple[list[str], str, str]:
    """The bench rows, Python version and machine of an existing report (for ``--keep-bench``)."""
    text = path.read_text()
    section = text[text.index("## In-loop estimators"):]
    rows = [line for line in section.splitlines() if line.startswith("| `")]
    platform_line = section.split("Python\n", 1)[1].split(", on a 2-core", 1)[0]
    python, machine = platform_line.split(", ", 1)
    return rows, python, machine


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--logs", type=Path, default=Path("/work/shared/data/motor_logs"))
    ap.add_argument("--out", type=Path, default=Path("docs/motor_identification.md"))
    ap.add_argument("--keep-bench", action="store_true",
                    help="keep the timing table (and its platform line) of the existing --out file: timings on a "
                         "loaded machine would not be representative")
    args = ap.parse_args()
    kept = _kept_bench(args.out) if args.keep_bench else None
    id_rows = identify_all(args.logs)
    bench_rows = kept[0] if kept else bench()
    template = (Path(__file__).with_name("motor_identification_template.md")).read_text()
    text = template.format(
        id_rows="\n".join(id_rows),
        bench_rows="\n".join(bench_rows),
        python=kept[1] if kept else platform.python_version(),
        machine=kept[2] if kept else f"{platform.machine()}, {platform.processor() or 'unknown CPU'}",
        r_quant=f"{R_QUANT:.3g}",
    )
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(text)
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
