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
from teleop_mj.analysis.hybrid_identification import (
    FALSE_ALARM,
    MAX_RESIDUAL,
    NOISE_BINS,
    Excitation,
    Terminations,
    identification_experiments,
    identify,
    noise_threshold,
    periodic_residual,
    port_spectra,
)
from teleop_mj.core.loop import simulate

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


@pytest.mark.parametrize("bad", [dict(hand_stiffness=0.0), dict(hand_damping=-1.0), dict(environment_stiffness=float("nan")),
                                 dict(environment_stiffness=0.0)])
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


def test_periodic_residual_is_the_plain_change_without_noise() -> None:
    """Noise-free signals: nothing in the noise bins, so the criterion is the plain relative change."""
    period, harmonics = 500, (2, 5, 11)
    k = np.arange(6 * period)
    y = sum(np.cos(2 * np.pi * h * k / period + h) for h in harmonics)
    drift = {"v_m": y, "f_e": y, "f_h": y, "v_s": y + 1e-3 * k}
    # Independent form: the ramp adds a P * slope offset per period (2 P slope at DC in the 2/L convention)
    # and nothing else, relative to the last period's coefficients (the ramp's own included).
    last = port_spectra(drift["v_s"][-period:], period=period, skip=0, harmonics=(0, *harmonics))
    plain = 2 * period * 1e-3 / np.linalg.norm(last)
    assert periodic_residual(drift, period=period, harmonics=harmonics) == pytest.approx(plain, rel=1e-9)
    assert periodic_residual(drift, period=period, harmonics=harmonics, noise_bins=0) == pytest.approx(plain, rel=1e-9)


def test_noise_threshold_closed_form_and_false_alarm_rate() -> None:
    """c(n, α) from Rényi's order statistics: n = 1 is P(X > c Y) = 1/(1 + c) for X, Y ~ Exp(1); n = 21
    against a seeded Monte Carlo of complex Gaussian bins, and the DC bound (2 c for a real χ²₁ bin)."""
    assert noise_threshold(1, 0.01) == pytest.approx(99.0, rel=1e-9)
    assert noise_threshold(NOISE_BINS, FALSE_ALARM) == pytest.approx(20.36, abs=0.01)
    rng = np.random.default_rng(5)
    trials, n, alpha = 200_000, 21, 0.01
    noise = rng.normal(size=(trials, n)) + 1j * rng.normal(size=(trials, n))
    test = rng.normal(size=trials) + 1j * rng.normal(size=trials)
    median = np.median(np.abs(noise) ** 2, axis=1)
    c = noise_threshold(n, alpha)
    rate = np.mean(np.abs(test) ** 2 > c * median)
    assert rate == pytest.approx(alpha, abs=4 * np.sqrt(alpha / trials))  # 4 binomial sigmas
    # DC: a real bin with the same mean square (E|D_0|² = E|D_j|²), against 2 c: at most α (here ~0.5 α).
    dc = np.sqrt(2.0) * rng.normal(size=trials)
    assert np.mean(dc ** 2 > 2 * c * median) < alpha
    with pytest.raises(ValueError, match="noise_bins"):
        noise_threshold(20, 0.01)
    with pytest.raises(ValueError, match="false_alarm"):
        noise_threshold(21, 1.0)


_P, _H = 1000, (2, 4, 8, 16, 40)


def _noisy_loop(seed: int) -> tuple[dict[str, np.ndarray], dict[str, np.ndarray], np.ndarray]:
    """A settled loop driven by sensor noise, like figure 6: the periodic response of a damped resonance
    (pole radius 0.98 at 0.05 cycles/sample) to a Schroeder multisine, plus noise through the same
    resonance and raw backward differences of white noise (rising with frequency). Returns the periodic
    part, the noise (each per port signal, 6 periods) and the sample index."""
    from scipy.signal import lfilter

    rng = np.random.default_rng(seed)
    k = np.arange(6 * _P)
    u = sum(np.cos(2 * np.pi * h * k / _P - np.pi * j * (j + 1) / len(_H)) for j, h in enumerate(_H))
    a = [1.0, -2 * 0.98 * np.cos(2 * np.pi * 0.05), 0.98 ** 2]
    y = lfilter([sum(a)], a, u)
    names = ("v_m", "f_e", "f_h", "v_s")
    periodic = {name: (1 + i) * y for i, name in enumerate(names)}
    noise = {name: (1 + i) * (0.1 * lfilter([sum(a)], a, rng.normal(size=k.size))
                              + 6.0 * np.diff(rng.normal(size=k.size), prepend=0.0))
             for i, name in enumerate(names)}
    return periodic, noise, k


@pytest.mark.parametrize("seed", range(6))
def test_noisy_settled_loop_passes_and_the_same_loop_drifting_or_growing_fails(seed: int) -> None:
    """Issue 12.6 (figure 6 with raw differences): two periods of a settled noisy loop differ by noise
    alone, as much as the plain check's limit; the noise-aware residual is 0, while the same loop with
    a slow drift (0.0015 per sample, 1.5 per period, under a sample noise of std 34) or a slow growth (25 % per period)
    is refused, with about the value the noise-free signals give."""
    periodic, noise, k = _noisy_loop(seed)
    noisy = {name: periodic[name] + noise[name] for name in periodic}
    plain = periodic_residual(noisy, period=_P, harmonics=_H, noise_bins=0)
    assert 0.03 < plain < 0.1  # what the noise alone does to the plain criterion (0.05 its limit)
    assert periodic_residual(noisy, period=_P, harmonics=_H) == 0.0
    growth = np.exp(k * np.log(1.25) / _P)
    cases = {"drift": ("v_s", periodic["v_s"] + 1.5e-3 * k), "growth": ("f_h", periodic["f_h"] * growth)}
    for name, (signal, changed) in cases.items():
        clean = periodic_residual(dict(periodic, **{signal: changed}), period=_P, harmonics=_H)
        value = periodic_residual(dict(noisy, **{signal: changed + noise[signal]}), period=_P, harmonics=_H)
        assert value > 2 * MAX_RESIDUAL, name
        assert value == pytest.approx(clean, rel=0.1), name
    assert periodic_residual(dict(periodic, f_h=periodic["f_h"] * growth), period=_P, harmonics=_H) == pytest.approx(
        1 - 1 / 1.25, rel=0.05)  # the growth's own period-to-period change


def test_plain_check_refuses_the_noisy_loop_the_noise_aware_one_accepts() -> None:
    """Over the seeds, the plain (noise-unaware) residual of the settled noisy loop exceeds the limit in
    most: the old check refused a settled run."""
    plain = []
    for seed in range(6):
        periodic, noise, _ = _noisy_loop(seed)
        noisy = {name: periodic[name] + noise[name] for name in periodic}
        plain.append(periodic_residual(noisy, period=_P, harmonics=_H, noise_bins=0))
        assert periodic_residual(noisy, period=_P, harmonics=_H) <= MAX_RESIDUAL
    assert sum(p > MAX_RESIDUAL for p in plain) >= 3


def test_identify_refuses_a_drifting_noisy_run_and_accepts_the_settled_one() -> None:
    """identify() through an injected simulator returning the noisy loop: settled passes the check, the
    drifting one raises naming the residual and the noise."""
    from types import SimpleNamespace

    exp = config.load(CONFIGS / "hybrid_pp.yaml")
    ex = Excitation(period=_P, harmonics=_H, periods=6, transient_periods=3)
    periodic, noise, k = _noisy_loop(1)
    noisy = {name: periodic[name] + noise[name] for name in periodic}
    swap = {"v_m": noisy["f_e"], "f_e": noisy["v_m"], "f_h": noisy["v_s"], "v_s": noisy["f_h"]}  # 2nd run independent
    runs = iter([noisy, swap])
    r = identify(exp, excitation=ex, simulate=lambda e: SimpleNamespace(stable=True, reason="", signals=next(runs)))
    assert r.residual == 0.0 and r.lawrence.shape == (len(_H), 2, 2)
    runs = iter([noisy, dict(swap, v_s=swap["v_s"] + 1.5e-3 * k)])
    with pytest.raises(ValueError, match=r"not periodic .*beyond the noise"):
        identify(exp, excitation=ex, simulate=lambda e: SimpleNamespace(stable=True, reason="", signals=next(runs)))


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
        if exp.master.model is not None:  # MJCF devices: the identification drives the 1-DoF scene only
            continue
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
     (["--hand", "100", "1"], "--hand"), (["--identify", "--hand", "nan", "1"], "--hand"),
     # K_E = 0 was let through and refused later as "architecture: environment.stiffness" (a key not given)
     (["--identify", "--spring", "0", "0"], "--spring")],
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


def test_cli_identification_config_error_is_not_blamed_on_the_architecture(tmp_path: Path, capsys) -> None:
    """A ConfigError of the identification runs (here their memory estimate against sim.max_memory_mb = 1)
    is reported as it names its key, not prefixed ``architecture:`` as a diverging run is."""
    out = tmp_path / "mem"
    assert main(["hybrid", str(CONFIGS / "hybrid_pp.yaml"), "--identify", "--set", "sim.max_memory_mb=1",
                 "--points", "20", "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "sim.max_memory_mb = 1" in err and "architecture" not in err
    assert not out.exists()
