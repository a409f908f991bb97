"""Hybrid identification with passive terminations (docs/algorithms.md §1.5(a); issue 12, point 6).

The two experiments hold the master with a spring-damper hand and the slave against a bilateral
spring-damper, each adding one multisine; Ĥ = Y X⁻¹ from the measured port variables must not depend on
the terminations, must match the sampled-loop model, and must exist for every shipped config that is
stable in its own scenario (the near-transparent four-channel and the seed's figures 2 and 3 included,
which diverge with open-loop, zero-impedance terminations).
"""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from teleop_mj import config
from teleop_mj.cli import main
from teleop_mj.hybrid_identification import (
    Excitation,
    Terminations,
    identification_experiments,
    identify,
    periodic_residual,
    port_spectra,
)
from teleop_mj.sim import simulate

ROOT = Path(__file__).resolve().parents[1]
CONFIGS = ROOT / "configs"
HYBRID_ARCHITECTURES = ("four_channel", "pp", "pf")


def _no_recording(exp: config.Experiment) -> config.Experiment:
    return config.load_dict(dict(exp.model_dump(mode="json"), recording={"rerun": False}), name=exp.name)


# --------------------------------------------------------------------------------------------------------
# The spring environment and the hand


def test_spring_environment_applies_its_law_exactly() -> None:
    """environment.type spring: f_e(k) = Ke (x_s(k) - x0) + Be v_s(k) + profile(t_k), held over the sample,
    and it pulls as well as pushes (no wall)."""
    ke, be, x0 = 300.0, 7.0, 0.05
    exp = config.load_dict({
        "sim": {"dt": 0.001, "duration": 2.0},
        "operator": {"type": "pid", "reference": {"type": "sine", "amplitude": 0.2, "frequency": 1.0}},
        "environment": {"type": "spring", "position": x0, "stiffness": ke, "damping": be,
                        "profile": {"type": "sine", "amplitude": 3.0, "frequency": 2.0}},
        "architecture": {"type": "pp"},
        "recording": {"rerun": False},
    })
    s = simulate(exp).signals
    profile = 3.0 * np.sin(2 * np.pi * 2.0 * s["t"])
    np.testing.assert_allclose(s["f_e"], ke * (s["x_s"] - x0) + be * s["v_s"] + profile, rtol=0, atol=1e-12)
    assert s["f_e"].min() < -10 and s["f_e"].max() > 10  # bilateral
    # The slave's momentum balance with MuJoCo's implicit damping (v+ = v + dt (u - D v+)/M, x+ = x + dt v+):
    # M (v_n - v_0) = dt sum(tau_s - f_e) - D (x_n - x_0): the spring force is what acted on the slave.
    n, m, d = 1500, exp.slave.mass, exp.slave.damping
    impulse = np.sum(s["tau_s"][:n] - s["f_e"][:n]) * 0.001
    assert m * (s["v_s"][n] - s["v_s"][0]) == pytest.approx(impulse - d * (s["x_s"][n] - s["x_s"][0]), abs=1e-9)


def test_profile_is_refused_on_a_wall_and_accepted_on_a_spring() -> None:
    from teleop_mj.errors import ConfigError

    with pytest.raises(ConfigError, match=r"environment\.profile: only with environment.type force or spring"):
        config.load(CONFIGS / "hybrid_4ch.yaml", ["environment.profile.type=constant"])
    exp = config.load(CONFIGS / "hybrid_4ch.yaml", ["environment.type=spring", "environment.profile.type=constant"])
    assert exp.environment.type == "spring"


def test_experiments_use_a_hand_and_a_spring_with_one_excitation_each() -> None:
    exp = config.load(CONFIGS / "hybrid_4ch.yaml")
    term = Terminations(hand_stiffness=250.0, hand_damping=12.0, environment_stiffness=150.0, environment_damping=3.0)
    ex = Excitation(amplitude_h=2.0, amplitude_e=0.5)
    e1, e2 = identification_experiments(exp, ex, term)
    for e in (e1, e2):
        assert (e.operator.type, e.operator.kp, e.operator.ki, e.operator.kd) == ("pid", 250.0, 0.0, 12.0)
        env = e.environment
        assert (env.type, env.position, env.stiffness, env.damping) == ("spring", 0.0, 150.0, 3.0)
        assert e.architecture == exp.architecture and e.master == exp.master and e.channel == exp.channel
    # The hand's rest point carries the operator excitation: f_h* = K_h x_ref has amplitude_h per cosine.
    assert e1.operator.reference.type == "multisine" and e1.operator.reference.amplitude == pytest.approx(2.0 / 250.0)
    assert e2.operator.reference.type == "constant" and e2.operator.reference.value == 0.0
    assert e1.environment.profile.type == "constant" and e2.environment.profile.type == "multisine"
    assert e2.environment.profile.amplitude == 0.5


@pytest.mark.parametrize("bad", [dict(hand_stiffness=0.0), dict(hand_damping=-1.0), dict(environment_stiffness=float("nan"))])
def test_terminations_validate(bad: dict) -> None:
    with pytest.raises(ValueError, match=next(iter(bad))):
        Terminations(**bad)


def test_periodic_residual_separates_steady_state_from_drift() -> None:
    period, harmonics = 500, (2, 5, 11)
    k = np.arange(6 * period)
    y = sum(np.cos(2 * np.pi * h * k / period + h) for h in harmonics)
    steady = {name: y for name in ("v_m", "f_e", "f_h", "v_s")}
    assert periodic_residual(steady, period=period, harmonics=harmonics) < 1e-12
    drift = dict(steady, v_s=y + 1e-3 * k)  # a slow ramp (drifting integrator)
    assert periodic_residual(drift, period=period, harmonics=harmonics) > 0.1
    growing = dict(steady, f_h=y * np.exp(k / (2 * period)))  # a slowly diverging loop
    assert periodic_residual(growing, period=period, harmonics=harmonics) > 0.3
    assert port_spectra(y, period=period, skip=0, harmonics=harmonics) == pytest.approx(
        np.exp(1j * np.asarray(harmonics, dtype=float)))


# --------------------------------------------------------------------------------------------------------
# Identification


@pytest.mark.parametrize("gamma", [0.9, 0.5])
def test_near_transparent_four_channel_is_identified(gamma: float) -> None:
    """The implementable transparent 4CH (issue 12.6: it diverged at 2.8 s / 18 s with open-loop ports)."""
    exp = config.load(CONFIGS / "hybrid_4ch_transparent.yaml", [f"architecture.gamma={gamma}"])
    r = identify(exp)
    assert r.stable and r.residual < 1e-6 and np.all(r.condition < 5)
    assert np.max(r.error_discrete) < 1e-5  # the sampled-loop model
    # Near transparency: H̄12 ~ 1, H̄21 ~ -1 at the lowest bin (0.5 Hz), within the mass feed-forward's reach.
    assert abs(r.lawrence[0, 0, 1] - 1) < 0.05 and abs(r.lawrence[0, 1, 0] + 1) < 0.05
    # H̄22 = 0 at the force conditions in continuous time; sampled, it follows the discrete model.
    np.testing.assert_allclose(r.lawrence[:, 1, 1], r.analytic_discrete[:, 1, 1], rtol=1e-4)


def test_full_mass_feedforward_still_fails_and_says_why() -> None:
    """γ = 1 diverges in the sampled loop (docs/algorithms.md §1.1) whatever the terminations."""
    with pytest.raises(ValueError, match="diverged"):
        identify(config.load(CONFIGS / "hybrid_4ch_transparent.yaml"))


def test_identified_matrix_does_not_depend_on_the_terminations() -> None:
    """Two very different passive terminations give the same Ĥ (it comes from the measured port variables)."""
    exp = config.load(CONFIGS / "fig03_four_channel_contact_sine.yaml")
    ex = Excitation(period=2000, harmonics=(2, 4, 8, 20, 40), periods=6, transient_periods=3)
    a = identify(exp, excitation=ex, terminations=Terminations(400.0, 40.0, 200.0, 10.0))
    b = identify(exp, excitation=ex, terminations=Terminations(60.0, 5.0, 500.0, 2.0))
    rel = np.abs(a.lawrence - b.lawrence) / np.maximum(np.abs(a.lawrence), 1e-9)
    assert np.nanmax(np.where(np.abs(a.lawrence) > 1e-6, rel, 0.0)) < 1e-5
    # ... while the port signals themselves differ a lot (the terminations did change the experiment).
    assert not np.allclose(a.condition, b.condition, rtol=0.05)


def test_a_destabilising_termination_is_reported() -> None:
    """The hybrid configs' wall damping (100 N s/m) as the spring's destabilises γ = 0.9: a ValueError
    naming the terminations, not a silent wrong Ĥ."""
    exp = config.load(CONFIGS / "hybrid_4ch_transparent.yaml", ["architecture.gamma=0.9"])
    with pytest.raises(ValueError, match=r"B_e = 100 N s/m"):
        identify(exp, terminations=Terminations(400.0, 40.0, 200.0, 100.0))


def _hybrid_configs() -> list[Path]:
    out = []
    for path in sorted(CONFIGS.glob("*.yaml")):
        exp = config.load(path)
        if exp.architecture.type in HYBRID_ARCHITECTURES and exp.channel.ideal and exp.channel.delay_back in (None, exp.channel.delay):
            out.append(path)
    return out


@pytest.mark.slow
@pytest.mark.parametrize("path", _hybrid_configs(), ids=lambda p: p.stem)
def test_every_config_stable_in_its_scenario_is_identifiable(path: Path) -> None:
    exp = config.load(path)
    own = simulate(_no_recording(exp))
    if not own.stable:
        pytest.skip(f"{path.stem} is not stable in its own scenario ({own.reason})")
    ex = Excitation(period=2000, harmonics=(2, 4, 8, 16, 40), periods=6, transient_periods=3)
    r = identify(exp, excitation=ex)
    assert r.stable and np.all(r.condition < 10)
    if exp.sensors.master.ideal and exp.sensors.slave.ideal:
        assert r.residual < 1e-6 and np.max(r.error_discrete) < 1e-4
    else:  # noisy sensors and estimators: settled, but the (ideal-sensor) model does not apply
        assert r.residual < 0.05


# --------------------------------------------------------------------------------------------------------
# Command line


def test_cli_identify_writes_the_terminations(tmp_path: Path) -> None:
    out = tmp_path / "id"
    code = main(["hybrid", str(CONFIGS / "hybrid_4ch_transparent.yaml"), "--set", "architecture.gamma=0.9",
                 "--points", "20", "--identify", "--hand", "300", "30", "--spring", "250", "5", "--out", str(out),
                 "--quiet"])
    assert code == 0
    ident = json.loads((out / "hybrid.json").read_text())["identified"]
    assert ident["terminations"] == {"hand_stiffness": 300.0, "hand_damping": 30.0,
                                     "environment_stiffness": 250.0, "environment_damping": 5.0}
    assert 0 <= ident["residual"] < 1e-6
    assert set(ident["h12"]) == {"re", "im"} and len(ident["h12"]["re"]) == 12
    assert max(ident["error_discrete"]) < 1e-5


@pytest.mark.parametrize(
    ("args", "name"),
    [(["--identify", "--hand", "0", "1"], "--hand"), (["--identify", "--spring", "1", "-2"], "--spring"),
     (["--hand", "100", "1"], "--hand"), (["--identify", "--hand", "nan", "1"], "--hand")],
)
def test_cli_bad_terminations_exit_2(tmp_path: Path, capsys, args: list[str], name: str) -> None:
    out = tmp_path / "bad"
    assert main(["hybrid", str(CONFIGS / "hybrid_pp.yaml"), "--out", str(out), *args]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and name in err and "Traceback" not in err and not out.exists()


def test_cli_unidentifiable_config_exits_2_and_writes_nothing(tmp_path: Path, capsys) -> None:
    out = tmp_path / "g1"
    assert main(["hybrid", str(CONFIGS / "hybrid_4ch_transparent.yaml"), "--identify", "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "diverged" in err and not out.exists()
