"""Static figures of a finished run, in the layout of the seed report's figures (matplotlib, headless).

One figure stacks, top to bottom and sharing the time axis [s], the panels whose signals the trace holds:

=================  ===========================================================  ============
panel              signals                                                      unit
=================  ===========================================================  ============
``position``       ``x_ref`` (dashed), ``x_m``, ``x_s``; the wall position line  m
``velocity``       ``v_m``, ``v_s`` (and the estimates ``v_*_est``, faint)       m/s
``force``          ``f_h``, ``f_e`` (and the measured ``f_*_meas``, faint)       N
``waves``          every ``wave_*`` (scattering: ``wave_u_m`` ... ``wave_v_s``)  √W
``energy``         every ``E_*`` and ``H_*`` (channel energy, tank levels)       J
``transparency``   each ``X_tl`` next to ``X`` (two-layer: ``tau_m_tl``/``tau_m``)  N
=================  ===========================================================  ============

Panels and master/slave colours come from the signal table (:mod:`teleop_mj.core.signals`), so an
architecture added later is picked up once its signals have their rows there. Legends use the trace's
signal names, which are the names used in ``trace.npz`` and in the Rerun recording. The Agg backend is selected before pyplot is imported: no display is needed.
matplotlib is the optional ``plot`` extra (``pip install 'teleop-mj[plot]'``).
"""
from __future__ import annotations

import dataclasses

import json
import textwrap
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping

import numpy as np
import yaml

from teleop_mj.core.signals import panel_of, side_of
from teleop_mj.errors import InputError

__all__ = [
    "PANEL_TITLES",
    "RunInfo",
    "panels_for",
    "load_run",
    "figure",
    "panel_figure",
    "comparison_figure",
    "save",
    "plot_run",
]

#: Panel id -> y-axis label (quantity [unit]), in display order.
PANEL_TITLES = {
    "position": "position [m]",
    "velocity": "velocity [m/s]",
    "force": "force [N]",
    "waves": "wave variable [√W]",
    "energy": "energy [J]",
    "transparency": "force [N]",
}

#: Default resolution of saved figures [dots per inch]; 90 keeps a 3-panel figure near 60 KB.
DPI = 90

_COLOURS = {"m": "tab:blue", "s": "tab:orange"}
_FAINT = {"alpha": 0.45, "linewidth": 0.7}
_LEGEND = {"fontsize": 7, "loc": "upper left", "bbox_to_anchor": (1.005, 1.0), "borderaxespad": 0.0,
           "frameon": False}


@dataclass(frozen=True)
class RunInfo:
    """What a figure needs to know about the run besides its signals.

    Attributes:
        name: experiment name (title).
        description: the config's one-line description (subtitle), may be empty.
        architecture: ``architecture.type``, e.g. ``four_channel``.
        delay: ``channel.delay`` [samples].
        wall: wall position [m] when ``environment.type`` is ``wall``, else None.
        contact: a geometric environment's title (``plane at [x, y, z] m, normal [nx, ny, nz]``, ``box at
            ...``) when ``environment.type`` is ``plane`` or ``box``, else None.
        metrics: the run's metrics (``metrics.json``), may be empty.
    """

    name: str = "run"
    description: str = ""
    architecture: str = ""
    delay: int | None = None
    wall: float | None = None
    contact: str | None = None
    metrics: Mapping[str, Any] = field(default_factory=dict)

    @classmethod
    def from_config(cls, cfg: Mapping[str, Any], metrics: Mapping[str, Any] | None = None) -> "RunInfo":
        """From a resolved config mapping (``config.yaml`` parsed, or ``Experiment.model_dump()``)."""
        env = cfg.get("environment") or {}
        arch = cfg.get("architecture") or {}
        wall = env.get("position") if env.get("type", "wall") == "wall" else None
        contact = None
        if env.get("type") in ("plane", "box"):
            where = ", ".join(f"{float(v):g}" for v in env.get("position") or ())
            contact = f"{env['type']} at [{where}] m"
            if env["type"] == "plane" and env.get("normal") is not None:
                contact += ", normal [" + ", ".join(f"{float(v):g}" for v in env["normal"]) + "]"
        return cls(
            name=str(cfg.get("name", "run")),
            description=str(cfg.get("description", "") or ""),
            architecture=str(arch.get("type", "") if isinstance(arch, Mapping) else arch),
            delay=(cfg.get("channel") or {}).get("delay"),
            wall=None if wall is None else float(wall),
            contact=contact,
            metrics=dict(metrics or {}),
        )


def _series(signals: Mapping[str, np.ndarray]) -> list[str]:
    """Names of the 1-D signals as long as ``t`` (in trace order)."""
    n = np.shape(signals["t"])
    return [k for k, v in signals.items() if k != "t" and np.ndim(v) == 1 and np.shape(v) == n]


def _side(name: str) -> dict:
    """Master signals blue, slave signals orange (the side of the signal table, :mod:`teleop_mj.core.signals`)."""
    side = side_of(name)
    # The master's line is drawn wider, so that it stays visible under a slave that tracks it exactly.
    if side == "m":
        return {"color": _COLOURS["m"], "linewidth": 2.2}
    if side == "s":
        return {"color": _COLOURS["s"], "linewidth": 1.1}
    return {}


def panels_for(signals: Mapping[str, np.ndarray]) -> dict[str, list[tuple[str, dict]]]:
    """Panel id -> [(signal, matplotlib line style)], for the panels the trace has data for.

    Args:
        signals: name -> (n,) array, with ``t`` [s].
    """
    names = _series(signals)
    have = set(names)
    panels: dict[str, list[tuple[str, dict]]] = {}

    pos = [("x_ref", {"color": "black", "linestyle": "--", "linewidth": 1.0})] if "x_ref" in have else []
    pos += [(s, _side(s)) for s in ("x_m", "x_s") if s in have]
    vel = [(s, _side(s)) for s in ("v_m", "v_s") if s in have]
    vel += [(s, {**_side(s), **_FAINT}) for s in ("v_m_est", "v_s_est") if s in have]
    frc = [(s, _side(s)) for s in ("f_h", "f_e") if s in have]
    frc += [(s, {**_side(s), **_FAINT}) for s in ("f_h_meas", "f_e_meas") if s in have]
    waves = [(s, {}) for s in names if panel_of(s) == "waves"]
    energy = [(s, _side(s) or {"color": "tab:green"}) for s in names if panel_of(s) == "energy"]
    transparency: list[tuple[str, dict]] = []
    for s in names:
        if s.endswith("_tl") and s[:-3] in have:
            style = _side(s[:-3])
            transparency += [(s, {**style, "linestyle": "--"}), (s[:-3], style)]
    for pid, lines in (("position", pos), ("velocity", vel), ("force", frc), ("waves", waves),
                       ("energy", energy), ("transparency", transparency)):
        if lines:
            panels[pid] = lines
    return panels


def require(option: str = "") -> None:
    """Raise :class:`~teleop_mj.errors.PlottingUnavailable` (the CLI: one line, exit 1) when matplotlib
    cannot be imported; the message starts with ``option`` (e.g. ``--plot``) when given. Called before any
    work by every command that draws."""
    from teleop_mj.errors import PlottingUnavailable

    try:
        _pyplot()
    except ImportError as exc:
        raise PlottingUnavailable(f"{option}: {exc}" if option else str(exc)) from None


def _pyplot():
    try:
        import matplotlib
    except ImportError:  # pragma: no cover - the test extra installs it
        raise ImportError("plotting needs matplotlib: pip install 'teleop-mj[plot]'") from None
    matplotlib.use("Agg", force=True)
    import matplotlib.pyplot as plt

    return plt


def _title(info: RunInfo) -> str:
    bits = [info.name]
    if info.architecture:
        bits.append(info.architecture)
    if info.delay is not None:
        bits.append(f"delay {info.delay} samples")
    if info.wall is not None:
        bits.append(f"wall at {info.wall:g} m")
    elif info.contact is not None:
        bits.append(info.contact)
    else:
        bits.append("free motion")
    head = " | ".join(bits)
    m = info.metrics
    tail = []
    if "stable" in m:
        tail.append("settled" if m["stable"] else str(m.get("stability", "diverged")).upper())
    for key, label in (("contact_force_rmse", "force RMSE"), ("position_rmse", "position RMSE")):
        v = m.get(key)
        if isinstance(v, (int, float)) and not isinstance(v, bool):
            tail.append(f"{label} {v:.3g} {'N' if 'force' in key else 'm'}")
    lines = [head]
    if info.description:
        lines += textwrap.wrap(info.description, 110)[:2]
    if tail:
        lines.append(", ".join(tail))
    return "\n".join(lines)


def _draw(ax, pid: str, lines, signals, info: RunInfo, *, label_prefix: str = "") -> None:
    t = np.asarray(signals["t"], dtype=float)
    for name, style in lines:
        ax.plot(t, np.asarray(signals[name], dtype=float), label=label_prefix + name, **{"linewidth": 1.2, **style})
    if pid == "position" and info.wall is not None:
        ax.axhline(info.wall, color="0.35", linestyle=":", linewidth=1.2, label=f"wall ({info.wall:g} m)")
    if pid == "transparency":
        ax.set_title("transparency layer (--) vs applied forces", fontsize=8, loc="left")
    ax.set_ylabel(PANEL_TITLES[pid], fontsize=8)
    ax.grid(True, alpha=0.3)
    ax.tick_params(labelsize=7)
    ax.legend(**_LEGEND)


def figure(signals: Mapping[str, np.ndarray], info: RunInfo = RunInfo(), *, width: float = 8.5,
           panel_height: float = 1.7):
    """The run's figure: every available panel stacked over a shared time axis.

    Args:
        signals: name -> (n,) array; must hold ``t`` [s].
        info: title, wall position and metrics.
        width: figure width [in]; panel_height: height of one panel [in].

    Returns:
        A matplotlib ``Figure`` (close it with ``matplotlib.pyplot.close`` or use :func:`save`).
    """
    _check(signals)
    plt = _pyplot()
    panels = panels_for(signals)
    n = max(len(panels), 1)
    head = _title(info)
    height = panel_height * n + 0.5 + 0.14 * (head.count("\n") + 1)
    fig, axes = plt.subplots(n, 1, sharex=True, figsize=(width, height), squeeze=False, layout="constrained")
    for ax, (pid, lines) in zip(axes[:, 0], panels.items()):
        _draw(ax, pid, lines, signals, info)
    axes[-1, 0].set_xlabel("time t [s]", fontsize=8)
    fig.suptitle(head, fontsize=8.5, x=0.01, ha="left")
    return fig


def panel_figure(signals: Mapping[str, np.ndarray], pid: str, info: RunInfo = RunInfo()):
    """One panel (see :data:`PANEL_TITLES`) alone; raises KeyError if the trace has no data for it."""
    _check(signals)
    plt = _pyplot()
    lines = panels_for(signals)[pid]
    fig, ax = plt.subplots(figsize=(8.5, 2.6), layout="constrained")
    _draw(ax, pid, lines, signals, info)
    ax.set_xlabel("time t [s]", fontsize=8)
    fig.suptitle(_title(info).splitlines()[0], fontsize=8.5, x=0.01, ha="left")
    return fig


def comparison_figure(runs: list[tuple[Mapping[str, np.ndarray], RunInfo]], *,
                      panels: tuple[str, ...] = ("position", "force"), width: float = 8.5,
                      panel_height: float = 1.5):
    """Several runs one above the other (seed figure 23: PF vs scattering PF at 400 samples of delay).

    Each run gets the given panels (those it has data for), titled with its name; time axes are shared.
    """
    if not runs:
        raise ValueError("comparison_figure: no runs")
    plt = _pyplot()
    rows = []
    for signals, info in runs:
        _check(signals)
        have = panels_for(signals)
        rows += [(signals, info, pid, have[pid]) for pid in panels if pid in have]
    fig, axes = plt.subplots(len(rows), 1, sharex=True, figsize=(width, panel_height * len(rows) + 0.6),
                             squeeze=False, layout="constrained")
    last = None
    for ax, (signals, info, pid, lines) in zip(axes[:, 0], rows):
        _draw(ax, pid, lines, signals, info)
        if info is not last:
            ax.set_title(_title(info).splitlines()[0], fontsize=8, loc="left")
            last = info
    axes[-1, 0].set_xlabel("time t [s]", fontsize=8)
    return fig


def save(fig, path: str | Path, *, dpi: int = DPI, colours: int | None = 64) -> Path:
    """Write ``fig`` as a PNG at ``dpi`` and close it.

    Args:
        colours: quantise to a palette of this many colours (Pillow, a matplotlib dependency): line plots
            look the same and the file is 3-4 times smaller. None keeps full RGBA.
    """
    import io

    plt = _pyplot()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=dpi, metadata={"Software": None})
    plt.close(fig)
    if colours is None:
        path.write_bytes(buf.getvalue())
        return path
    from PIL import Image

    buf.seek(0)
    with Image.open(buf) as img:
        img.convert("RGB").quantize(colors=colours, method=Image.Quantize.MEDIANCUT).save(path, optimize=True)
    return path


def _check(signals: Mapping[str, np.ndarray]) -> None:
    if "t" not in signals:
        raise InputError("trace: no time signal 't'")
    if np.size(signals["t"]) < 2:
        raise InputError(f"trace: fewer than two samples (got {np.size(signals['t'])})")


def load_run(run_dir: str | Path) -> tuple[dict[str, np.ndarray], RunInfo]:
    """Read ``trace.npz`` (required) and ``config.yaml``/``metrics.json`` (optional) of a run directory.

    Raises:
        InputError: RUN_DIR is not a directory, lacks ``trace.npz``, or a file is unreadable.
    """
    run_dir = Path(run_dir)
    trace = run_dir / "trace.npz"
    if not run_dir.is_dir():
        raise InputError(f"{run_dir}: no such run directory")
    if not trace.is_file():
        raise InputError(f"{run_dir}: no trace.npz (not a run directory; make one with teleop-mj run)")
    try:
        with np.load(trace, allow_pickle=False) as npz:
            signals = {k: np.asarray(npz[k]) for k in npz.files}
    except Exception as exc:  # zipfile/pickle/format errors all mean the same to the user
        raise InputError(f"{trace}: unreadable ({type(exc).__name__}: {exc})") from None
    _check(signals)
    cfg: dict = {}
    metrics: dict = {}
    if (run_dir / "config.yaml").is_file():
        try:
            cfg = yaml.safe_load((run_dir / "config.yaml").read_text()) or {}
        except yaml.YAMLError as exc:
            raise InputError(f"{run_dir / 'config.yaml'}: not valid YAML ({str(exc).splitlines()[0]})") from None
    if (run_dir / "metrics.json").is_file():
        try:
            metrics = json.loads((run_dir / "metrics.json").read_text())
        except json.JSONDecodeError as exc:
            raise InputError(f"{run_dir / 'metrics.json'}: not valid JSON ({exc})") from None
    info = RunInfo.from_config(cfg if isinstance(cfg, dict) else {}, metrics)
    if info.name == "run" and not cfg:
        info = RunInfo(name=run_dir.name, metrics=metrics)
    return signals, info


def plot_run(run_dir: str | Path, out: str | Path | None = None, *, dpi: int = DPI) -> list[Path]:
    """Write the figures of a run: ``figure.png`` (all panels) and ``<panel>.png`` for each panel.

    Args:
        run_dir: a directory written by ``teleop-mj run`` (``trace.npz``, ``config.yaml``, ``metrics.json``).
        out: where to write the PNGs (default: ``run_dir``).

    Returns:
        The paths written, ``figure.png`` first.
    """
    signals, info = load_run(run_dir)
    out = Path(out) if out is not None else Path(run_dir)
    if np.ndim(signals.get("x_m")) == 2:  # MJCF devices: one figure per task axis
        return _plot_axes(signals, info, out, _axis_labels(Path(run_dir), signals["x_m"].shape[1]), dpi=dpi)
    paths = [save(figure(signals, info), out / "figure.png", dpi=dpi)]
    for pid in panels_for(signals):
        paths.append(save(panel_figure(signals, pid, info), out / f"{pid}.png", dpi=dpi))
    return paths


def _axis_labels(run_dir: Path, d: int) -> list[str]:
    """The task axes' labels from the run's config (``master.task``), else 0, 1, ..."""
    try:
        task = (yaml.safe_load((run_dir / "config.yaml").read_text()) or {}).get("master", {}).get("task")
    except (OSError, yaml.YAMLError, AttributeError):
        task = None
    if isinstance(task, list) and len(task) == d:
        return [str(a) for a in task]
    return [f"q{i}" if task == "joints" else str(i) for i in range(d)]


#: Joint-space signals of MJCF devices (T, n_joints): not per task axis, left out of the axis figures.
_JOINT_SIGNALS = ("q_m", "q_s", "tau_m", "tau_s")


def axis_signals(signals: Mapping[str, np.ndarray], i: int, d: int) -> dict[str, np.ndarray]:
    """The 1-DoF view of task axis ``i`` of a run of MJCF devices with d task axes: every (T, d) signal's
    column i under its own name, the task-space actuator forces ``tau_m_task``, ``tau_s_task`` column i as
    ``tau_m``, ``tau_s`` (what the 1-DoF actuator panel draws; the joint torques are not per axis), the joint
    signals left out, (T,) signals as they are."""
    n = np.shape(signals["t"])[0]
    out = {}
    for k, v in signals.items():
        if k in _JOINT_SIGNALS:
            continue
        if np.ndim(v) == 2:
            if np.shape(v) == (n, d):
                out[k] = np.asarray(v)[:, i]
            continue
        out[k] = v
    for task, name in (("tau_m_task", "tau_m"), ("tau_s_task", "tau_s")):
        if task in out:
            out[name] = out.pop(task)
    return out


def _axis_metrics(metrics: Mapping[str, Any], label: str) -> dict[str, Any]:
    """The run's metrics with each per-axis value (``<name>_<axis>``) in place of its norm over the axes."""
    out = dict(metrics)
    for key in list(metrics):
        if f"{key}_{label}" in metrics:
            out[key] = metrics[f"{key}_{label}"]
    return out


def _plot_axes(signals, info: RunInfo, out: Path, labels: list[str], *, dpi: int) -> list[Path]:
    """Task-space (n, d) signals: ``figure_<axis>.png`` per axis (the 1-DoF layout of that axis:
    :func:`axis_signals`, the axis's own metrics in the subtitle), and ``figure.png`` the first axis's."""
    paths = []
    for i, label in enumerate(labels):
        axis_info = dataclasses.replace(info, name=f"{info.name} [{label}]", metrics=_axis_metrics(info.metrics, label))
        fig = figure(axis_signals(signals, i, len(labels)), axis_info)
        if i == 0:
            paths.append(save(fig, out / "figure.png", dpi=dpi))
        paths.append(save(fig, out / f"figure_{label}.png", dpi=dpi))
    return paths
