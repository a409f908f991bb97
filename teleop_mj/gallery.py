"""The gallery: every shipped ``configs/figNN_*.yaml`` run and drawn as the seed report's figure NN.

A config belongs to seed figure NN by its file name alone (``fig03_four_channel_contact_sine.yaml`` is
figure 3), so configs added later are picked up without touching this module. Each config is simulated
(no recording unless asked), drawn with :func:`teleop_mj.plotting.figure` into ``<config stem>.png``; a
figure with several configs (the seed's figure 23 compares PF and scattering PF at 400 samples of delay)
also gets ``figNN_compare.png``, the runs one above the other. ``write_index`` writes ``README.md`` in the
gallery directory: for every seed figure, its caption, the configs that reproduce it, the command, the
picture and the run's metrics (figures without a config are listed as such).
"""
from __future__ import annotations

import fnmatch
import json
import os
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Iterable

from teleop_mj import config, plotting
from teleop_mj.errors import ConfigError, InputError

__all__ = [
    "SEED_FIGURES",
    "FIG_PATTERN",
    "Entry",
    "figure_number",
    "discover",
    "render",
    "render_all",
    "write_index",
]

ROOT = Path(__file__).resolve().parent.parent

#: The seed report's figures (number -> caption, abridged), the reference the gallery is checked against.
SEED_FIGURES: dict[int, str] = {
    1: "4-channel bilateral telemanipulation architecture (block diagram)",
    2: "4-channel architecture in free motion with a sinusoidal reference",
    3: "4-channel architecture in contact at 0.8 with a sinusoidal reference",
    4: "4-channel architecture in contact at 0.8 with a step reference",
    5: "4-channel architecture with white noise (faster sinusoidal reference)",
    6: "4-channel architecture with white noise (faster sinusoidal reference)",
    7: "Velocity and acceleration estimates: Kalman filter, steady-state KF, Euler + 5 Hz LPF",
    8: "Velocity and acceleration estimates: Kalman predictor, steady-state KP, Euler + 5 Hz LPF",
    9: "Velocity and acceleration estimates: Kalman filter and Kalman smoother",
    10: "Least-squares estimation of the DC motor model",
    11: "Recursive least-squares estimation of the DC motor model",
    12: "Adaptive estimation of the DC motor model (g = 0.54)",
    13: "Recursive least squares with forgetting factor of the DC motor model",
    14: "Scattering-based PF in free motion (LPF at 100 Hz in the scattering formulation)",
    15: "Scattering-based PF in contact with a stiff environment at 0.8",
    16: "Scattering-based PF with noisy measurements and Kalman filters, contact at 0.8",
    17: "Scattering-based PF wave variables (contact)",
    18: "Scattering-based PF in contact at 0.8 with a step reference",
    19: "Scattering-based PP in free motion",
    20: "Scattering-based PP in contact with a stiff environment at 0.8",
    21: "Scattering-based PP with noisy measurements and Kalman filters, contact at 0.8, delay 2",
    22: "Scattering-based PP in contact at 0.8 with a step reference",
    23: "PF without scattering vs scattering PF, both with 400 samples of delay",
    24: "Two-layer algorithm for bilateral telemanipulation (block diagram)",
    25: "Workflow of the passivity layer (diagram)",
    26: "Two-layer PF in free motion with the tank energies",
    27: "Two-layer PF in contact at 0.8",
    28: "Two-layer PF in contact at 0.8 with no initial energy; transparency vs passivity layer forces",
    29: "Two-layer PF in contact at 0.8 with Kalman filters; layer forces with full initial energy",
    30: "Two-layer PF in contact at 0.8 with a step reference",
    31: "Two-layer PP in free motion with the tank energies",
    32: "Two-layer PP in contact at 0.8",
    33: "Two-layer PP in contact at 0.8 with no initial energy; transparency vs passivity layer forces",
    34: "Two-layer PP in contact at 0.8 with Kalman filters; layer forces with full initial energy",
    35: "Two-layer PP in contact at 0.8 with a step reference",
}

#: Seed figures that are block diagrams, not runs.
DIAGRAMS = frozenset({1, 24, 25})

#: ``figNN_<anything>.yaml``: seed figure NN.
FIG_PATTERN = re.compile(r"^fig(\d+)_.+\.ya?ml$")

#: Metrics left out of the index: they change from machine to machine (the index must be reproducible).
_UNSTABLE_METRICS = {"us_per_step", "reason"}


@dataclass(frozen=True)
class Entry:
    """One rendered (or failed) config.

    Attributes:
        figure: seed figure number. config: the YAML file. png: the picture written (None if it failed).
        description: the config's description. metrics: the run's metrics. error: why it failed, or "".
        user_error: the failure was a bad config or input (ConfigError/InputError).
    """

    figure: int
    config: Path
    png: Path | None = None
    description: str = ""
    metrics: dict[str, Any] = field(default_factory=dict)
    error: str = ""
    user_error: bool = False


def figure_number(path: str | Path) -> int | None:
    """The seed figure of a config file name (``fig03_x.yaml`` -> 3), None if it is not a figure config."""
    m = FIG_PATTERN.match(Path(path).name)
    return int(m.group(1)) if m else None


def _matches(stem: str, patterns: Iterable[str]) -> bool:
    pats = list(patterns)
    if not pats:
        return True
    for p in pats:
        glob = p if any(c in p for c in "*?[") else f"*{p}*"
        if fnmatch.fnmatchcase(stem, glob):
            return True
    return False


def discover(configs_dir: str | Path, *, only: Iterable[str] = ()) -> dict[int, list[Path]]:
    """Seed figure -> its config files (sorted), for every ``figNN_*.yaml`` directly in ``configs_dir``.

    Args:
        only: keep the configs whose stem matches one of these patterns (fnmatch; a pattern without
            wildcards matches as a substring, so ``fig03`` selects both figure-3 configs).
    """
    configs_dir = Path(configs_dir)
    if not configs_dir.is_dir():
        raise InputError(f"{configs_dir}: no such configs directory")
    groups: dict[int, list[Path]] = {}
    for path in sorted(configs_dir.iterdir()):
        num = figure_number(path)
        if num is None or not path.is_file() or not _matches(path.stem, only):
            continue
        groups.setdefault(num, []).append(path)
    return dict(sorted(groups.items()))


def _reportable(metrics: dict[str, Any]) -> dict[str, Any]:
    return {k: v for k, v in metrics.items() if k not in _UNSTABLE_METRICS}


def render(path: Path, out_dir: Path, *, overrides: tuple[str, ...] = (), dpi: int = plotting.DPI,
           runs_dir: Path | None = None):
    """Simulate one config and draw its figure into ``out_dir/<stem>.png``.

    Returns:
        ``(entry, signals, info)``; on a failure, the entry carries the error and signals is None.
    """
    from teleop_mj.sim import simulate

    num = figure_number(path)
    png = out_dir / f"{path.stem}.png"
    png.unlink(missing_ok=True)  # never leave a stale picture beside a failed config
    try:
        exp = config.load(path, overrides)
        result = simulate(exp)
        if runs_dir is not None:
            from teleop_mj.commands.run import write_outputs

            write_outputs(runs_dir / exp.name, result)
        metrics = dict(result.metrics)
        metrics["reason"] = result.reason
        info = plotting.RunInfo.from_config(exp.model_dump(mode="json"), metrics)
        plotting.save(plotting.figure(result.signals, info), png, dpi=dpi)
    except (ConfigError, InputError) as exc:
        return Entry(figure=num, config=path, error=str(exc), user_error=True), None, None
    except Exception as exc:  # a failing config must not stop the other figures
        return Entry(figure=num, config=path, error=f"{type(exc).__name__}: {exc}"), None, None
    entry = Entry(figure=num, config=path, png=png, description=exp.description, metrics=_reportable(metrics))
    return entry, result.signals, info


def render_all(configs_dir: str | Path, out_dir: str | Path, *, only: Iterable[str] = (),
               overrides: tuple[str, ...] = (), dpi: int = plotting.DPI, runs_dir: Path | None = None,
               progress=None) -> list[Entry]:
    """Render every selected figure config; figures with several configs also get ``figNN_compare.png``.

    A comparison is drawn only when all the figure's configs were selected and rendered.
    ``progress(entry)`` is called after each config.
    """
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    selected = discover(configs_dir, only=only)
    every = discover(configs_dir)
    entries = []
    for num, paths in selected.items():
        runs = []
        for path in paths:
            entry, signals, info = render(path, out_dir, overrides=overrides, dpi=dpi, runs_dir=runs_dir)
            entries.append(entry)
            if progress is not None:
                progress(entry)
            if signals is not None:
                runs.append((signals, info))
        if len(paths) > 1 and len(runs) == len(paths) == len(every.get(num, [])):
            plotting.save(plotting.comparison_figure(runs), out_dir / f"fig{num:02d}_compare.png", dpi=dpi)
    return entries


def _rel(path: Path, start: Path) -> str:
    return Path(os.path.relpath(path.resolve(), start.resolve())).as_posix()


def _command_path(path: Path) -> str:
    try:
        return path.resolve().relative_to(ROOT).as_posix()
    except ValueError:
        return path.as_posix()


def _fmt(value: Any) -> str:
    if value is None:
        return "n/a"
    if isinstance(value, bool):
        return str(value).lower()
    if isinstance(value, float):
        return f"{value:.4g}"
    return str(value)


STORE = "gallery.json"


def _update_store(out_dir: Path, entries: Iterable[Entry], keep: set[str]) -> dict[str, dict]:
    """Merge this run's entries into ``out_dir/gallery.json`` (config stem -> description, metrics, error);
    configs no longer shipped (not in ``keep``) are dropped."""
    path = out_dir / STORE
    try:
        store = json.loads(path.read_text()) if path.is_file() else {}
    except json.JSONDecodeError:
        store = {}
    for e in entries:
        store[e.config.stem] = {"figure": e.figure, "description": e.description, "metrics": e.metrics,
                                "error": e.error}
    store = {k: v for k, v in sorted(store.items()) if k in keep}
    out_dir.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(store, indent=2, default=str) + "\n")
    return store


def write_index(out_dir: str | Path, configs_dir: str | Path, entries: Iterable[Entry] = ()) -> Path:
    """Write ``out_dir/README.md``: seed figure -> caption, configs, command, picture, metrics.

    Every figure config in ``configs_dir`` is listed; its picture is linked when ``out_dir`` holds it
    (so a partial re-render with ``--only`` keeps a complete index). ``entries`` add this run's metrics
    and errors; they are kept in ``gallery.json`` beside the pictures, so configs not re-rendered keep
    theirs. Seed figures without a config are listed as not reproduced yet.
    """
    out_dir = Path(out_dir)
    configs_dir = Path(configs_dir)
    groups = discover(configs_dir)
    store = _update_store(out_dir, entries, {p.stem for paths in groups.values() for p in paths})
    numbers = sorted(set(SEED_FIGURES) | set(groups))
    lines = [
        "# Gallery: the seed report's figures, reproduced",
        "",
        "Each `configs/figNN_*.yaml` reproduces seed figure NN. Regenerate every picture and this page with",
        "",
        "```bash",
        f"teleop-mj gallery --out {_command_path(out_dir)}",
        "```",
        "",
        "(`--only fig03` re-renders a subset). Each panel shows what the trace holds: positions with the",
        "reference `x_ref` and the wall line, velocities, the forces `f_h` (operator on the master) and `f_e`",
        "(slave on the wall), and where the architecture has them the wave variables, the channel/tank",
        "energies and the transparency-layer forces `tau_*_tl` against the applied `tau_*`. A single run is",
        "drawn with `teleop-mj run CONFIG --plot` or `teleop-mj plot RUN_DIR`.",
        "",
        "| Seed figure | Seed caption | Config | Picture |",
        "|---:|---|---|---|",
    ]
    for num in numbers:
        caption = SEED_FIGURES.get(num, "(not a figure of the seed report)")
        paths = groups.get(num, [])
        if not paths:
            what = "— (a diagram, not a run)" if num in DIAGRAMS else "— (no config yet)"
            lines.append(f"| {num} | {caption} | {what} | |")
            continue
        for i, path in enumerate(paths):
            png = out_dir / f"{path.stem}.png"
            pic = f"[{png.name}]({png.name})" if png.is_file() else "not rendered"
            cfg = f"[`{path.name}`]({_rel(path, out_dir)})"
            lines.append(f"| {num if i == 0 else ''} | {caption if i == 0 else ''} | {cfg} | {pic} |")
    lines.append("")
    for num in numbers:
        paths = groups.get(num, [])
        if not paths:
            continue
        lines += [f"## Figure {num}: {SEED_FIGURES.get(num, '(not in the seed report)')}", ""]
        compare = out_dir / f"fig{num:02d}_compare.png"
        if len(paths) > 1 and compare.is_file():
            lines += [f"The {len(paths)} runs one above the other (positions and forces):", "",
                      f"![figure {num}, compared]({compare.name})", ""]
        for path in paths:
            stored = store.get(path.stem, {})
            lines += [f"### `{path.stem}`", ""]
            if stored.get("description"):
                lines += [stored["description"], ""]
            lines += ["```bash", f"teleop-mj run {_command_path(path)} --plot", "```", ""]
            if stored.get("error"):
                lines += [f"**Failed:** {stored['error']}", ""]
            elif stored.get("metrics"):
                shown = ", ".join(f"`{k}` = {_fmt(v)}" for k, v in stored["metrics"].items())
                lines += [f"Metrics: {shown}.", ""]
            png = out_dir / f"{path.stem}.png"
            if png.is_file():
                lines += [f"![{path.stem}]({png.name})", ""]
    index = out_dir / "README.md"
    out_dir.mkdir(parents=True, exist_ok=True)
    index.write_text("\n".join(lines).rstrip() + "\n")
    return index
