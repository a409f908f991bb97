"""The Z-width study: the walls (stiffness Ke, damping Be) each architecture renders stably with the passive
arm holding the master at a given delay (Colgate & Brown 1994; docs/algorithms.md §8.3).

A preset of the sweep engine (:mod:`teleop_mj.apps.sweep`, lockstep by default): the grid
``architecture.type`` x ``channel.delay`` x ``environment.damping`` x ``environment.stiffness`` over a base
config whose operator is the arm (``operator.type: arm``) pushing into a wall, written to
``OUT/results.csv`` like any sweep (resumable), and one stability map per delay,
``OUT/zwidth_delay<N>.png`` (x: Ke, y: Be, one panel per architecture, the three stability classes; for
pf, pp and four_channel the analytic bound of the sampled loop dashed, :func:`analytic_radius`).
The Z-width of an architecture at a delay and a damping is the range of Ke whose points are ``settled``.
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from teleop_mj import config
from teleop_mj.analysis.hybrid import contact_loop_poles
from teleop_mj.errors import ConfigError
from teleop_mj.apps.sweep import run_sweep
from teleop_mj.apps.sweep.grid import format_value, parse_axis
from teleop_mj.apps.sweep.lockstep import BATCH_WORLDS
from teleop_mj.apps.sweep.runner import SweepSummary
from teleop_mj.apps.sweep.stability_map import draw_map, map_data, read_results

__all__ = ["ZWidth", "run_zwidth", "zwidth_ranges", "analytic_radius", "BOUNDED", "DEFAULT_STIFFNESS",
           "DEFAULT_DAMPING"]

#: Default axes (``START:STOP:N``, inclusive): Ke [N/m], Be [N s/m].
DEFAULT_STIFFNESS = "100:3000:15"
DEFAULT_DAMPING = "0:40:5"

KE, BE, ARCH, DELAY = "environment.stiffness", "environment.damping", "architecture.type", "channel.delay"


@dataclass(frozen=True)
class ZWidth:
    """A finished study: the sweep's summary, its directory and the map of each delay (delay -> PNG)."""

    summary: SweepSummary
    out: Path
    maps: dict[int, Path]


def _check_base(path: str | Path, overrides: list[str]) -> config.Experiment:
    e = config.load(path, overrides)
    if e.operator.type != "arm":
        raise ConfigError(f"operator.type: the Z-width study needs the arm operator (got {e.operator.type})")
    if e.environment.type != "wall":
        raise ConfigError(f"environment.type: the Z-width study needs a wall (got {e.environment.type})")
    return e


def run_zwidth(config_path: str | Path, *, out: Path, delays: list[int] | None = None,
               stiffness: str = DEFAULT_STIFFNESS, damping: str = DEFAULT_DAMPING,
               architectures: list[str] | None = None, overrides: list[str] = (), workers: int | None = None,
               engine: str = "lockstep", worlds: int = BATCH_WORLDS, progress: bool = True,
               draw: bool = True) -> ZWidth:
    """Run (or resume) the study and draw its maps.

    Args:
        config_path: the base experiment (``operator.type: arm``, ``environment.type: wall``).
        out: the output directory (``results.csv``, ``zwidth_delay<N>.png``).
        delays: channel delays [samples] (default: the config's ``channel.delay``).
        stiffness, damping: the Ke [N/m] and Be [N s/m] axes, as ``--grid`` values (``START:STOP:N`` or
            ``V1,V2,...``).
        architectures: the architectures (default: the config's).
        overrides: ``--set`` items for every point.
        draw: write the maps (needs matplotlib).

    Raises:
        ConfigError: the base is not an arm against a wall, a bad axis, an unknown architecture (checked
            before anything runs, as every sweep checks its grid).
    """
    base = _check_base(config_path, list(overrides))
    delays = list(delays) if delays else [base.channel.delay]
    if any(d < 0 for d in delays):
        raise ConfigError(f"--delay: must be >= 0 samples (got {', '.join(map(str, delays))})")
    archs = list(architectures) if architectures else [base.architecture.type]
    for arch in archs:  # every (architecture, delay) a valid experiment: one line now, not an error per point
        for d in delays:
            config.load(config_path, [*overrides, f"{ARCH}={arch}", f"{DELAY}={d}"])
    for key, text in ((KE, stiffness), (BE, damping)):  # and every wall value (a number, in its range)
        for v in parse_axis(f"{key}={text}", data={}).values:
            config.load(config_path, [*overrides, f"{key}={format_value(v)}"])
    grid = [f"{ARCH}={','.join(archs)}", f"{DELAY}={','.join(str(d) for d in delays)}", f"{BE}={damping}",
            f"{KE}={stiffness}"]
    summary = run_sweep(config_path, grid=grid, overrides=list(overrides), out=out, workers=workers,
                        progress=progress, engine=engine, worlds=worlds)
    maps: dict[int, Path] = {}
    if draw:
        for d in delays:
            png = Path(out) / f"zwidth_delay{d}.png"
            panels = map_data(Path(out), x=KE, y=BE, metric="stable", by=ARCH, where={DELAY: d})
            bounds = {}
            for p in panels:
                if p.title in BOUNDED:
                    bounds[p.title] = analytic_radius(config_path, p.title, d, p.x, p.y, overrides=overrides)
            draw_map(panels, png, x=KE, y=BE, metric="stable", bounds=bounds)
            maps[d] = png
    return ZWidth(summary=summary, out=Path(out), maps=maps)


#: The architectures whose contact loop is linear and has poles (:func:`contact_loop_poles`).
BOUNDED = ("pf", "pp", "four_channel")


def analytic_radius(config_path: str | Path, arch: str, delay: int, ke: np.ndarray, be: np.ndarray, *,
                    overrides: list[str] = (), points: int = 60) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The largest pole modulus of the sampled loop in contact (arm + master + delayed coupling + slave +
    wall, :func:`teleop_mj.analysis.hybrid.contact_loop_poles`) over the map's span: ``points`` values of
    Ke [N/m] (geometric, so that the boundary's knee at soft walls is resolved) and the grid's Be [N s/m].

    Returns:
        ke (points,), be (nb,), radius (nb, points) [-]: the loop is stable in contact where radius < 1.
    """
    base = config.load(config_path, [*overrides, f"{ARCH}={arch}", f"{DELAY}={delay}"])
    kes = np.geomspace(max(float(np.min(ke)), 1e-3), float(np.max(ke)), points)
    bes = np.asarray(be, dtype=float)
    radius = np.empty((len(bes), len(kes)))
    for i, b in enumerate(bes):
        for j, k in enumerate(kes):
            env = base.environment.model_copy(update={"stiffness": float(k), "damping": float(b)})
            radius[i, j] = float(np.max(np.abs(contact_loop_poles(base.model_copy(update={"environment": env})))))
    return kes, bes, radius


def zwidth_ranges(sweep_dir: Path) -> dict[tuple[str, int, float], tuple[float, float] | None]:
    """The Z-width read from a study's ``results.csv``: (architecture, delay, Be) -> (smallest, largest)
    settled Ke [N/m] of the grid, or None when no Ke settled (the settled points need not be contiguous:
    this is their span)."""
    _, rows, _ = read_results(Path(sweep_dir))
    out: dict[tuple[str, int, float], list[float]] = {}
    for r in rows:
        key = (format_value(r[ARCH]), int(r[DELAY]), float(r[BE]))
        out.setdefault(key, [])
        if not r.get("error") and r.get("stability") == "settled":
            out[key].append(float(r[KE]))
    return {k: ((min(v), max(v)) if v else None) for k, v in sorted(out.items())}
