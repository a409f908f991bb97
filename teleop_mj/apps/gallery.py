"""The gallery: every shipped ``configs/figNN_*.yaml`` run and drawn as the seed report's figure NN.

A config belongs to seed figure NN by its file name alone (``fig03_four_channel_contact_sine.yaml`` is
figure 3), so configs added later are picked up without touching this module. Each config is simulated
(no recording unless asked), drawn with :func:`teleop_mj.output.plotting.figure` into ``<config stem>.png``; a
figure with several configs (the seed's figure 23 compares PF and scattering PF at 400 samples of delay)
also gets ``figNN_compare.png``, the runs one above the other. ``write_index`` writes ``README.md`` in the
gallery directory: for every seed figure, its caption, the configs that reproduce it, the command, the
picture and the run's metrics (figures without a config are listed as such).

Seed figures 7-13 (Kalman estimation, DC-motor identification) are not simulations of a config: they are
drawn by ``teleop-mj estimate --plot`` and ``teleop-mj identify --plot`` from a motor log
(:data:`MOTOR_FIGURES`, :func:`render_motor_figures`). The default log is the shared 500 Hz log's master
motor (``<repository>/../shared/data/motor_logs/master_slave_500Hz.txt``, whose seed-tuned LS estimate is
closest to the seed's k and tau, docs/motor_identification.md); without it, a log simulated with the MuJoCo DC
motor of :mod:`teleop_mj.motor.dc_motor` at the seed's k and tau (:func:`simulated_motor_log`).
"""
from __future__ import annotations

import contextlib
import fnmatch
import io
import json
import os
import re
import shutil
import tempfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Iterable

from teleop_mj import config
from teleop_mj.output import plotting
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
    "MOTOR_FIGURES",
    "DEFAULT_MOTOR_LOG",
    "MotorSource",
    "MotorEntry",
    "motor_source",
    "simulated_motor_log",
    "render_motor_figures",
]

ROOT = Path(__file__).resolve().parents[2]  # teleop_mj/apps/gallery.py -> the checkout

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

#: Seed figures drawn from a motor log, not from a config: figure -> (command, picture stem).
MOTOR_FIGURES: dict[int, tuple[str, str]] = {
    7: ("estimate", "fig07_kalman_filter"),
    8: ("estimate", "fig08_kalman_predictor"),
    9: ("estimate", "fig09_kalman_smoother"),
    10: ("identify", "fig10_ls_fit"),
    11: ("identify", "fig11_rls"),
    12: ("identify", "fig12_adaptive"),
    13: ("identify", "fig13_rls_forgetting"),
}

#: The seed's DC-motor estimates (§4), drawn as reference lines and used for the simulated motor.
SEED_K, SEED_TAU = 15.226487, 1.212946

#: The seed's adaptive-law gain (Fig. 12).
SEED_ADAPTIVE_GAIN = 0.54

#: Where the motor logs are in CI and here: a copy of ``shared/`` beside the repository.
MOTOR_LOGS_DIR = ROOT.parent / "shared" / "data" / "motor_logs"

#: The default log of figures 7-13 (its master motor, ``M_POS``/``M_VOLT``).
DEFAULT_MOTOR_LOG = MOTOR_LOGS_DIR / "master_slave_500Hz.txt"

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
    from teleop_mj.core.loop import simulate

    num = figure_number(path)
    png = out_dir / f"{path.stem}.png"
    png.unlink(missing_ok=True)  # never leave a stale picture beside a failed config
    try:
        exp = config.load(path, overrides)
        result = simulate(exp)
        if runs_dir is not None:
            from teleop_mj.io.run_dir import write_outputs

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


# --------------------------------------------------------------------------------------------------
# Seed figures 7-13: estimation and identification from a motor log
# --------------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class MotorSource:
    """The data of figures 7-13.

    Attributes:
        path: the log file (a shared motor log, or the simulated ``.npz``).
        position: its position column (``M_POS`` for the motor logs, ``position`` for simulated data).
        label: a one-line description for the index.
        simulated: True for :func:`simulated_motor_log` data.
    """

    path: Path
    position: str
    label: str
    simulated: bool = False


@dataclass(frozen=True)
class MotorEntry:
    """One rendered (or failed) motor figure: seed ``figure``, picture ``stem``, the ``command`` that draws
    it, ``source`` (the data's label), the numbers shown in the index (``metrics``), ``error``."""

    figure: int
    stem: str
    command: str
    source: str
    png: Path | None = None
    metrics: dict[str, Any] = field(default_factory=dict)
    error: str = ""
    user_error: bool = False


def simulated_motor_log(path: str | Path, *, duration: float = 20.0, dt: float = 2e-3, seed: int = 7,
                        k: float = SEED_K, tau: float = SEED_TAU) -> Path:
    """Simulate the MuJoCo DC motor (:mod:`teleop_mj.motor.dc_motor`) like the 500 Hz log and save it as ``.npz``.

    Random voltage steps within +-2.5 V held 2 s (the logs' kind of excitation), a 196608-count encoder with
    2e-5 rad of noise; columns ``t, position, velocity, acceleration, voltage`` (true velocity and
    acceleration, so ``teleop-mj estimate`` reports RMSEs and draws the truth).
    """
    import numpy as np

    from teleop_mj.motor import dc_motor

    rng = np.random.default_rng(seed)
    n = int(round(duration / dt))
    volts = dc_motor.random_steps(n, dt=dt, amplitude=2.5, hold_s=2.0, rng=rng)
    rec = dc_motor.simulate_dc_motor(volts, dt=dt, parameters=dc_motor.DCMotorParameters(k=k, tau=tau),
                                     noise_std=2e-5, rng=rng)
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    np.savez(path, **rec.as_arrays())
    return path


def motor_source(spec: str | Path | None, work_dir: str | Path) -> MotorSource | None:
    """The data of figures 7-13 for ``--motor-log``.

    Args:
        spec: None for the default (:data:`DEFAULT_MOTOR_LOG` if it exists, else simulated data), ``"sim"``
            for simulated data, ``"none"`` for no motor figures (returns None), or a log path.
        work_dir: where the simulated ``.npz`` is written.

    Raises:
        InputError: a given log path does not exist.
    """
    if spec is not None and str(spec) == "none":
        return None
    if spec is None and DEFAULT_MOTOR_LOG.is_file():
        spec = DEFAULT_MOTOR_LOG
    if spec is None or str(spec) == "sim":
        path = simulated_motor_log(Path(work_dir) / "dc_motor_sim.npz")
        return MotorSource(path=path, position="position", simulated=True,
                           label=f"simulated MuJoCo DC motor (k = {SEED_K}, tau = {SEED_TAU} s, 500 Hz, 20 s; "
                                 "`teleop_mj.apps.gallery.simulated_motor_log`)")
    path = Path(spec)
    if not path.is_file():
        raise InputError(f"--motor-log {spec}: no such file")
    from teleop_mj.io import logs

    table = logs.read_table(path)
    position = "M_POS" if "M_POS" in table.names else logs.resolve_columns(table)["position"]
    motor = {"M_POS": "master motor", "S_POS": "slave motor"}.get(position, f"column {position}")
    return MotorSource(path=path, position=position, label=f"motor log `{path.name}`, {motor}")


def _log_path(path: Path) -> str:
    """A log's path as the index shows it: relative to the repository root where possible."""
    path = path.resolve()
    for base, prefix in ((ROOT, ""), (ROOT.parent, "../")):
        try:
            return prefix + path.relative_to(base).as_posix()
        except ValueError:
            continue
    return path.as_posix()


def _motor_argv(command: str, source: MotorSource, *, shown: bool) -> list[str]:
    """The ``teleop-mj`` arguments of one motor job (``shown``: as the index prints it); the job itself runs
    with the same options from :func:`_motor_options` (a test parses these arguments and compares)."""
    path = (_log_path(source.path) if not source.simulated else source.path.name) if shown else str(source.path)
    argv = [command, path, "--position", source.position]
    if command == "identify":
        ref = "true" if source.simulated else "seed"
        # the seed's figures with the seed's pre-processing (it reproduces the seed's k, tau on the 500 Hz
        # master log); the default, consistent preset is in docs/motor_identification.md
        argv += ["--preset", "seed", "--gain", f"{SEED_ADAPTIVE_GAIN:g}", "--reference", f"{SEED_K}", f"{SEED_TAU}",
                 "--reference-name", ref]
    return argv + ["--plot"]


def _motor_options(command: str, source: MotorSource, out: Path):
    """The options of one motor job, as :func:`_motor_argv` gives them to ``teleop-mj``: the
    :class:`~teleop_mj.apps.motor_estimate.EstimateOptions` or :class:`~teleop_mj.apps.motor_identify.IdentifyOptions`
    (the seed's pre-processing, g = 0.54 and k, tau as reference lines for ``identify``), with ``--plot``."""
    if command == "estimate":
        from teleop_mj.apps.motor_estimate import EstimateOptions

        return EstimateOptions(input=str(source.path), position=source.position, out=out, plot=True)
    from teleop_mj.apps.motor_identify import IdentifyOptions

    return IdentifyOptions(input=str(source.path), position=source.position, out=out, plot=True, preset="seed",
                           gain=SEED_ADAPTIVE_GAIN, reference=(SEED_K, SEED_TAU),
                           reference_name="true" if source.simulated else "seed")


def _run_motor_job(command: str, source: MotorSource, out: Path) -> None:
    """Run one motor job into ``out`` (:func:`teleop_mj.apps.motor_estimate.estimate` or
    :func:`teleop_mj.apps.motor_identify.identify`), what ``teleop-mj <command>`` does without its printout."""
    from teleop_mj.apps import motor_estimate
    from teleop_mj.apps import motor_identify

    opts = _motor_options(command, source, out)
    if command == "estimate":
        motor_estimate.estimate(opts)
    else:
        motor_identify.identify(opts)


def _motor_metrics(command: str, report: dict[str, Any]) -> dict[int, dict[str, Any]]:
    """Figure -> the numbers the index shows, from ``estimation.json`` or ``identification.json``."""
    if command == "estimate":
        ss = report.get("steady_state", {})
        rmse = report.get("rmse", {})

        def vel_rmse(*names: str) -> dict[str, Any]:
            return {f"{n}_velocity_rmse": rmse[n]["velocity"] for n in names if n in rmse}

        return {
            7: {"samples": report.get("samples"), "dt": report.get("dt"), "K_inf": ss.get("gain"),
                **vel_rmse("kf", "kf_ss", "euler_lpf")},
            8: {"predictor_gain": ss.get("predictor_gain"), **vel_rmse("kp", "kp_ss", "euler_lpf")},
            9: vel_rmse("kf", "rts"),
        }
    ls, rls, ad, fo = (report.get(m, {}) for m in ("ls", "rls", "adaptive", "rls_forgetting"))
    return {
        10: {"preset": report.get("preset"), "ls_k": ls.get("k"), "ls_tau": ls.get("tau"), "ls_r2": ls.get("r2"),
             "ls_valid": ls.get("valid")},
        11: {"rls_k": rls.get("k"), "rls_tau": rls.get("tau"), "rls_lam": rls.get("lam")},
        12: {"adaptive_gain": ad.get("gain"), "gain_bound": ad.get("gain_bound"),
             "max_step_gain": ad.get("max_step_gain"), "diverged": ad.get("diverged"),
             "adaptive_k": ad.get("k"), "adaptive_tau": ad.get("tau")},
        13: {"rls_forgetting_lam": fo.get("lam"), "rls_forgetting_k": fo.get("k"), "rls_forgetting_tau": fo.get("tau")},
    }


def motor_stems(only: Iterable[str] = ()) -> dict[int, str]:
    """Figure -> picture stem of the motor figures selected by ``only`` (the ``--only`` patterns)."""
    return {num: stem for num, (_, stem) in MOTOR_FIGURES.items() if _matches(stem, only)}


def render_motor_figures(out_dir: str | Path, source: MotorSource, *, only: Iterable[str] = (),
                         runs_dir: Path | None = None, progress=None) -> list[MotorEntry]:
    """Draw the selected seed figures 7-13 from ``source`` into ``out_dir/<stem>.png``.

    Does what ``teleop-mj estimate --plot`` (figures 7-9) and ``teleop-mj identify --plot`` (10-13) do, by
    the library functions those commands call (:func:`teleop_mj.apps.motor_estimate.estimate`,
    :func:`teleop_mj.apps.motor_identify.identify`; the identification with the seed's pre-processing
    ``--preset seed``, the seed's g = 0.54 and the seed's k, tau as reference lines, :func:`_motor_options`)
    into ``runs_dir/motor_<command>/`` (a temporary directory without ``runs_dir``) and copies the pictures.
    A failing command fails its figures only. ``progress(entry)`` is called after each figure.
    """
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    selected = motor_stems(only)
    entries: list[MotorEntry] = []
    with tempfile.TemporaryDirectory(prefix="teleop_mj_motor_") as tmp:
        for command in ("estimate", "identify"):
            nums = [n for n, (cmd, _) in MOTOR_FIGURES.items() if cmd == command and n in selected]
            if not nums:
                continue
            job_out = (runs_dir if runs_dir is not None else Path(tmp)) / f"motor_{command}"
            shown = "teleop-mj " + " ".join(_motor_argv(command, source, shown=True))
            for num in nums:
                (out_dir / f"{selected[num]}.png").unlink(missing_ok=True)  # never keep a stale picture
            error, user_error, metrics = "", False, {}
            try:
                # the seed preset's fit warnings (R^2 < 0.9) are expected here: valid/warnings are in the json;
                # numerical warnings of a log's estimates are not the gallery's output either
                with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(io.StringIO()):
                    _run_motor_job(command, source, job_out)
                report = json.loads((job_out / ("estimation.json" if command == "estimate"
                                                else "identification.json")).read_text())
                metrics = _motor_metrics(command, report)
            except (ConfigError, InputError) as exc:
                error, user_error = str(exc), True
            except Exception as exc:  # the config figures must still be indexed
                error = f"{type(exc).__name__}: {exc}"
            for num in nums:
                stem = selected[num]
                png = None
                if not error:
                    png = out_dir / f"{stem}.png"
                    shutil.copyfile(job_out / f"{stem}.png", png)
                entry = MotorEntry(figure=num, stem=stem, command=shown, source=source.label, png=png,
                                   metrics=metrics.get(num, {}), error=error, user_error=user_error)
                entries.append(entry)
                if progress is not None:
                    progress(entry)
    return entries


def _rel(path: Path, start: Path) -> str:
    return Path(os.path.relpath(path.resolve(), start.resolve())).as_posix()


def _command_path(path: Path) -> str:
    """A config's path as the index shows it: ``configs/...`` for a shipped one (also from a wheel, where
    ``teleop-mj run configs/NAME.yaml`` finds it by name), else relative to the repository root."""
    from teleop_mj.config.shipped import configs_dir

    for base, prefix in ((configs_dir().resolve(), "configs/"), (ROOT, "")):
        try:
            return prefix + path.resolve().relative_to(base).as_posix()
        except ValueError:
            continue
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
    """Merge this run's entries into ``out_dir/gallery.json`` (config stem -> description, metrics, error;
    motor-figure stem -> command, source, metrics, error); stems not in ``keep`` (configs no longer
    shipped) are dropped."""
    path = out_dir / STORE
    try:
        store = json.loads(path.read_text()) if path.is_file() else {}
    except json.JSONDecodeError:
        store = {}
    for e in entries:
        if isinstance(e, MotorEntry):
            store[e.stem] = {"figure": e.figure, "command": e.command, "source": e.source, "metrics": e.metrics,
                             "error": e.error}
        else:
            store[e.config.stem] = {"figure": e.figure, "description": e.description, "metrics": e.metrics,
                                    "error": e.error}
    store = {k: v for k, v in sorted(store.items()) if k in keep}
    out_dir.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(store, indent=2, default=str) + "\n")
    return store


def _motor_section(num: int, stem: str, stored: dict[str, Any], out_dir: Path) -> list[str]:
    """The index section of a motor figure (none when it was never rendered here)."""
    png = out_dir / f"{stem}.png"
    if not stored and not png.is_file():
        return []
    lines = [f"## Figure {num}: {SEED_FIGURES[num]}", "", f"### `{stem}`", ""]
    if stored.get("source"):
        lines += [f"Data: {stored['source']}.", ""]
    if stored.get("command"):
        lines += ["```bash", stored["command"], "```", ""]
        if "dc_motor_sim.npz" in stored["command"]:
            lines += ["(`dc_motor_sim.npz`: `python -c \"from teleop_mj.apps.gallery import simulated_motor_log; "
                      "simulated_motor_log('dc_motor_sim.npz')\"`.)", ""]
    if stored.get("error"):
        lines += [f"**Failed:** {stored['error']}", ""]
    elif stored.get("metrics"):
        shown = ", ".join(f"`{k}` = {_fmt_list(v)}" for k, v in stored["metrics"].items())
        lines += [f"Numbers: {shown}.", ""]
    if png.is_file():
        lines += [f"![{stem}]({png.name})", ""]
    return lines


def _fmt_list(value: Any) -> str:
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(_fmt(v) for v in value) + "]"
    return _fmt(value)


def write_index(out_dir: str | Path, configs_dir: str | Path, entries: Iterable[Entry | MotorEntry] = ()) -> Path:
    """Write ``out_dir/README.md``: seed figure -> caption, configs, command, picture, metrics.

    Every figure config in ``configs_dir`` is listed; its picture is linked when ``out_dir`` holds it
    (so a partial re-render with ``--only`` keeps a complete index). ``entries`` add this run's metrics
    and errors; they are kept in ``gallery.json`` beside the pictures, so configs not re-rendered keep
    theirs. Seed figures without a config are listed as not reproduced yet, except the motor figures
    7-13 (:data:`MOTOR_FIGURES`), listed with the command that drew them (kept in ``gallery.json``).
    """
    out_dir = Path(out_dir)
    configs_dir = Path(configs_dir)
    groups = discover(configs_dir)
    motor = {num: stem for num, (_, stem) in MOTOR_FIGURES.items()}
    keep = {p.stem for paths in groups.values() for p in paths} | set(motor.values())
    store = _update_store(out_dir, entries, keep)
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
        "Figures 7-13 (Kalman estimation, DC-motor identification) come from a motor log, not a config:",
        "the row gives the `teleop-mj estimate`/`identify` command that draws them (`--motor-log PATH|sim`",
        "chooses the log; the default is `../shared/data/motor_logs/master_slave_500Hz.txt` beside the",
        "repository, else simulated MuJoCo DC-motor data).",
        "",
        "| Seed figure | Seed caption | Config | Picture |",
        "|---:|---|---|---|",
    ]
    for num in numbers:
        caption = SEED_FIGURES.get(num, "(not a figure of the seed report)")
        paths = groups.get(num, [])
        if not paths and num in motor:
            stored = store.get(motor[num], {})
            png = out_dir / f"{motor[num]}.png"
            pic = f"[{png.name}]({png.name})" if png.is_file() else "not rendered"
            what = f"`{stored['command']}`" if stored.get("command") else "— (from a motor log)"
            lines.append(f"| {num} | {caption} | {what} | {pic} |")
            continue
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
        if not paths and num in motor:
            lines += _motor_section(num, motor[num], store.get(motor[num], {}), out_dir)
            continue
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
