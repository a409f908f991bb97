"""The delayed architectures tuned as the seed describes them (issue 12.7; teleop_mj.analysis.seed_behaviour).

The tuned configs must give the seed's stated behaviour ("minimal delay" tracking, the wall rendered as by
the undelayed four-channel of figure 3, f_h ~ f_e at the operator) with their passivity guarantees
intact, and the shipped ones must not (so that the thresholds are not vacuous).
"""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from teleop_mj import config
from teleop_mj.analysis.seed_behaviour import SEED_PAIRS, behaviour, contact_figures, measure_pair, table, tracking_lag
from teleop_mj.core.loop import simulate

ROOT = Path(__file__).resolve().parents[1]
CONFIGS = ROOT / "configs"

# Thresholds of the tuned configs (10-sample delay each way at 1 kHz).
MAX_LAG_MS = 15.0          # slave behind master in free motion
MAX_TRACKING_ERROR = 0.015  # m, max |x_m - x_s| in free motion
MAX_CONTACT_GAP = 0.02     # m, mean x_m - x_s in contact
RATIO_TOL = 0.08           # |f_h / f_e - 1| in contact
PEAK_RANGE = (0.85, 1.3)   # peak f_e relative to the undelayed four-channel's (seed figure 3)


def test_tracking_lag_recovers_a_known_delay() -> None:
    dt = 1e-3
    t = np.arange(20000) * dt
    x = np.sin(2 * np.pi * 0.1 * t) + 0.3 * np.sin(2 * np.pi * 0.37 * t)
    for shift in (0, 1, 17, 130):
        y = np.concatenate([np.zeros(shift), x[: x.size - shift]])
        assert tracking_lag(x, y, dt=dt) == pytest.approx(shift * dt)
    assert tracking_lag(x, 2.0 * x, dt=dt) == 0.0  # a gain is not a lag


def test_contact_figures_on_a_synthetic_run() -> None:
    f_e = np.array([0.0, 0.0, 10.0, 30.0, 20.0, 0.0])
    s = {"f_e": f_e, "f_h": np.array([1.0, 2.0, 5.0, 15.0, 10.0, 0.0]),
         "x_m": np.array([0.0, 0.5, 0.9, 1.0, 0.95, 0.7]), "x_s": np.array([0.0, 0.5, 0.85, 0.9, 0.9, 0.7])}
    gap, peak, ratio = contact_figures(s)
    assert gap == pytest.approx((0.05 + 0.1 + 0.05) / 3) and peak == 30.0 and ratio == pytest.approx(0.5)
    gap, peak, ratio = contact_figures(dict(s, f_e=np.zeros(6)))
    assert np.isnan(gap) and peak == 0.0 and np.isnan(ratio)


@pytest.fixture(scope="module")
def reference_peak() -> float:
    """Peak wall force of the undelayed transparent four-channel in the seed's contact scenario (~31 N)."""
    s = simulate(config.load(CONFIGS / "fig03_four_channel_contact_sine.yaml", ["recording.rerun=false"])).signals
    return float(np.max(s["f_e"]))


@pytest.mark.parametrize(("label", "free", "contact"), SEED_PAIRS, ids=[p[0] for p in SEED_PAIRS])
def test_tuned_configs_reproduce_the_seeds_behaviour(label: str, free: str, contact: str, reference_peak: float) -> None:
    assert 30.0 < reference_peak < 32.5
    b = measure_pair(CONFIGS / f"tuned_{free}.yaml", CONFIGS / f"tuned_{contact}.yaml")
    assert b.lag_ms <= MAX_LAG_MS and b.tracking_error <= MAX_TRACKING_ERROR
    assert 0.0 <= b.contact_gap <= MAX_CONTACT_GAP
    assert abs(b.force_ratio - 1.0) <= RATIO_TOL
    assert PEAK_RANGE[0] * reference_peak <= b.peak_force <= PEAK_RANGE[1] * reference_peak
    # ... which the shipped (soft) local controllers do not: the thresholds can fail.
    s = measure_pair(CONFIGS / f"{free}.yaml", CONFIGS / f"{contact}.yaml")
    assert s.lag_ms > 5 * MAX_LAG_MS and s.contact_gap > 5 * MAX_CONTACT_GAP
    assert s.peak_force < 0.5 * reference_peak


@pytest.mark.parametrize("path", sorted(CONFIGS.glob("tuned_*.yaml")), ids=lambda p: p.stem)
def test_tuned_configs_keep_their_guarantees_and_only_change_gains(path: Path) -> None:
    exp = config.load(path)
    parent = config.load(CONFIGS / f"{path.stem.removeprefix('tuned_')}.yaml")
    # Same scenario as the seed figure: only the local controllers (and the tanks' initial energy) differ.
    for section in ("sim", "master", "slave", "environment", "operator", "channel", "sensors"):
        assert getattr(exp, section) == getattr(parent, section), section
    changed = {k for k, v in exp.architecture.model_dump().items() if v != getattr(parent.architecture, k)}
    assert changed <= {"b", "b_m", "k_m", "b_s", "k_s", "h_m0", "h_s0"}
    if exp.architecture.type.startswith("two_layer"):
        a, p = exp.architecture, parent.architecture
        assert (a.alpha, a.beta, a.h_d, a.saturation, a.tau_max) == (p.alpha, p.beta, p.h_d, p.saturation, p.tau_max)
    m = simulate(config.load(path, ["recording.rerun=false"])).metrics
    assert m["stable"]
    if "min_channel_energy" in m:
        assert m["min_channel_energy"] >= -1e-12  # the wave channel stays passive
    if "min_tank_s" in m:
        assert min(m["min_tank_m"], m["min_tank_s"]) > 0.0  # the tanks never ran dry


def test_table_lists_shipped_and_tuned(monkeypatch) -> None:
    """The README table comes from table(): one row per config pair, shipped then tuned, in README units."""
    from teleop_mj.analysis import seed_behaviour
    from teleop_mj.analysis.seed_behaviour import Behaviour

    seen = []

    def fake(free, contact):
        seen.append((Path(free).name, Path(contact).name))
        assert Path(free).is_file() and Path(contact).is_file()
        return Behaviour(lag_ms=12.4, tracking_error=0.0123, contact_gap=0.004, peak_force=30.04, force_ratio=0.987)

    monkeypatch.setattr(seed_behaviour, "measure_pair", fake)
    rows = table(CONFIGS).splitlines()[2:]
    assert len(rows) == len(seen) == 2 * len(SEED_PAIRS)
    assert seen[1] == ("tuned_fig14_scattering_pf_free_sine.yaml", "tuned_fig15_scattering_pf_contact_sine.yaml")
    assert rows[1].startswith("| scattering PF (tuned) |") and rows[1].endswith("| 12 | 1.2 | 0.4 | 30.0 | 0.99 |")


def test_behaviour_is_computed_from_signals_not_configs() -> None:
    dt = 1e-3
    t = np.arange(4000) * dt
    x_m = np.sin(2 * np.pi * 0.5 * t)
    x_s = np.concatenate([np.zeros(20), x_m[:-20]])
    free = {"x_m": x_m, "x_s": x_s}
    contact = {"x_m": x_m, "x_s": x_s, "f_e": np.maximum(200 * (x_s - 0.8), 0), "f_h": np.maximum(200 * (x_s - 0.8), 0)}
    b = behaviour(free, contact, dt=dt)
    assert b.lag_ms == pytest.approx(20.0) and b.force_ratio == pytest.approx(1.0)
    assert b.peak_force == pytest.approx(200 * (x_s.max() - 0.8))
