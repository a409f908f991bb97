"""Hybrid two-port analysis, identification through the simulator, and the ``hybrid`` command.

References: docs/algorithms.md §1.2-1.6 (closed forms verified there with sympy, the Llewellyn reference table,
the identification procedure), the seed's §2.2/§2.3 formulas, an independent per-frequency linear solve of
the loop equations, and a pure-Python sampled loop written from the time-domain control laws.
"""
from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from teleop_mj.analysis import hybrid as A
from teleop_mj import config
from teleop_mj.core.couplings.four_channel import FourChannelGains, Impedance, gains_of
from teleop_mj.cli import main
from teleop_mj.analysis.hybrid_identification import (
    Excitation,
    estimate_hybrid,
    identification_experiments,
    identify,
    relative_errors,
)

ROOT = Path(__file__).resolve().parents[1]
CONFIGS = ROOT / "configs"

# docs/algorithms.md §0 reference parameters.
ZM, ZS = Impedance(0.5, 0.3), Impedance(2.0, 1.2)
CM, CS = Impedance(0.0, 16.0, 10.0), Impedance(0.0, 64.0, 40.0)
PP = FourChannelGains(ZM, ZS, CM, CS, c1=CS, c2=0.0, c3=0.0, c4=-CM)
PF = FourChannelGains(ZM, ZS, CM, CS, c1=CS, c2=1.0, c3=0.0, c4=Impedance())
FOUR = FourChannelGains(ZM, ZS, CM, CS, c1=CS, c2=1.0, c3=1.0, c4=-CM)
# The reference grid of the table, w in [0.1, 1e3] rad/s.
REF_F = np.geomspace(0.1, 1.0e3, 2000) / (2 * np.pi)


def transparent(zm: Impedance, zs: Impedance, cm: Impedance, cs: Impedance, cmf: float, csf: float) -> FourChannelGains:
    """Perfect-transparency gains (docs/algorithms.md §1.2)."""
    c1 = Impedance(zs.mass + cs.mass, zs.damping + cs.damping, zs.stiffness + cs.stiffness)
    c4 = -Impedance(zm.mass + cm.mass, zm.damping + cm.damping, zm.stiffness + cm.stiffness)
    return FourChannelGains(zm, zs, cm, cs, c1=c1, c2=1.0 + cmf, c3=1.0 + csf, c4=c4, c_mf=cmf, c_sf=csf)


def random_gains(rng: np.random.Generator) -> FourChannelGains:
    def imp(mass: bool = False) -> Impedance:
        return Impedance(rng.uniform(0.1, 3.0) if mass else 0.0, rng.uniform(0.0, 80.0), rng.uniform(0.0, 50.0))

    zm = Impedance(rng.uniform(0.1, 3.0), rng.uniform(0.0, 5.0))
    zs = Impedance(rng.uniform(0.1, 3.0), rng.uniform(0.0, 5.0))
    return FourChannelGains(
        zm, zs, imp(), imp(), c1=imp(True), c2=rng.uniform(-2, 2), c3=rng.uniform(-2, 2),
        c4=-imp(True), c_mf=rng.uniform(-0.5, 2), c_sf=rng.uniform(-0.5, 2),
    )


# --------------------------------------------------------------------------------------------------------
# Closed forms


def test_transparency_conditions_give_the_ideal_matrices_and_zt_equals_ze() -> None:
    rng = np.random.default_rng(1)
    f = np.geomspace(0.01, 500.0, 300)
    for _ in range(20):
        g0 = random_gains(rng)
        g = transparent(g0.z_m, g0.z_s, g0.c_m, g0.c_s, g0.c_mf, g0.c_sf)
        r = A.analyze(g, f, environment=(rng.uniform(0, 200), rng.uniform(1, 5000)))
        np.testing.assert_allclose(r.lawrence, np.broadcast_to(A.LAWRENCE_IDEAL, r.lawrence.shape), atol=1e-9)
        np.testing.assert_allclose(r.hannaford, np.broadcast_to(A.CHAIN_IDEAL, r.hannaford.shape), atol=1e-9)
        np.testing.assert_allclose(r.zt, r.ze, rtol=1e-9)
        assert np.max(r.zt_error) < 1e-9
        assert np.max(r.lawrence_error) < 1e-9 and np.max(r.hannaford_error) < 1e-9


def test_the_chain_ideal_is_not_the_lawrence_ideal() -> None:
    r = A.analyze(transparent(ZM, ZS, CM, CS, 0.0, 0.0), [1.0])
    assert not np.allclose(r.hannaford[0], A.LAWRENCE_IDEAL)


def test_force_conditions_alone_give_h22_zero() -> None:
    rng = np.random.default_rng(2)
    f = np.geomspace(0.01, 100.0, 50)
    for _ in range(50):
        g = random_gains(rng)
        g = FourChannelGains(g.z_m, g.z_s, g.c_m, g.c_s, c1=g.c1, c2=1.0 + g.c_mf, c3=1.0 + g.c_sf, c4=g.c4,
                             c_mf=g.c_mf, c_sf=g.c_sf)
        h = A.analyze(g, f).lawrence
        assert np.max(np.abs(h[:, 1, 1])) <= 1e-12 * max(1.0, np.max(np.abs(h)))
        assert np.min(np.abs(h[:, 0, 0])) > 0  # and only H̄22 (the velocity conditions are not met)


def test_velocity_conditions_alone_give_h11_zero() -> None:
    g0 = transparent(ZM, ZS, CM, CS, 0.3, -0.2)
    g = FourChannelGains(ZM, ZS, CM, CS, c1=g0.c1, c2=0.4, c3=0.7, c4=g0.c4, c_mf=0.3, c_sf=-0.2)
    h = A.analyze(g, np.geomspace(0.01, 100.0, 40)).lawrence
    np.testing.assert_allclose(h[:, 0, 0], 0.0, atol=1e-9)
    assert np.min(np.abs(h[:, 1, 1])) > 1e-6


def _seed_chain(g: FourChannelGains, s: np.ndarray, d: np.ndarray) -> np.ndarray:
    """The seed's §2.3 formulas, typed in as written (channels times the delay factor d)."""
    zcm, zcs = g.z_m(s) + g.c_m(s), g.z_s(s) + g.c_s(s)
    c1, c2, c3, c4 = d * g.c1(s), d * g.c2, d * g.c3, d * g.c4(s)
    den = c1 * (1 + g.c_mf) + c3 * zcm
    h = np.empty(s.shape + (2, 2), dtype=complex)
    h[:, 0, 0] = (zcs * zcm + c4 * c1) / den
    h[:, 0, 1] = (-(1 + g.c_sf) * zcm - c2 * c1) / den
    h[:, 1, 0] = ((1 + g.c_mf) * zcs - c3 * c4) / den
    h[:, 1, 1] = (c2 * c3 - (1 + g.c_mf) * (1 + g.c_sf)) / den
    return h


def _loop_solve(g: FourChannelGains, s: np.ndarray, d: np.ndarray) -> np.ndarray:
    """H̄ by solving plant + control-law equations per frequency, unknowns [f_h, v_s, tau_m, tau_s].

    Z_m v_m = f_h + tau_m;  tau_m = -C_m v_m - d C_4 v_s + C_mf f_h - d C_2 f_e;
    Z_s v_s = tau_s - f_e;  tau_s = -C_s v_s + d C_1 v_m + d C_3 f_h - C_sf f_e.
    """
    out = np.empty(s.shape + (2, 2), dtype=complex)
    for i, (si, di) in enumerate(zip(s, d)):
        zm, zs, cm, cs = g.z_m(si), g.z_s(si), g.c_m(si), g.c_s(si)
        c1, c2, c3, c4 = di * g.c1(si), di * g.c2, di * g.c3, di * g.c4(si)
        a = np.array([
            [-1, 0, -1, 0],
            [-g.c_mf, c4, 1, 0],
            [0, zs, 0, -1],
            [-c3, cs, 0, 1],
        ], dtype=complex)
        rhs = np.array([[-zm, 0], [-cm, -c2], [0, -1], [c1, -g.c_sf]], dtype=complex)  # columns: v_m = 1, f_e = 1
        sol = np.linalg.solve(a, rhs)
        out[i] = np.array([sol[0], -sol[1]])
    return out


@pytest.mark.parametrize("delay", [0, 7])
def test_closed_form_matches_an_independent_linear_solve_and_the_seed_chain(delay: int) -> None:
    rng = np.random.default_rng(3 + delay)
    f = np.geomspace(0.05, 200.0, 60)
    s = 2j * np.pi * f
    dt = 1e-3
    d = np.exp(-s * delay * dt)
    for _ in range(10):
        g = random_gains(rng)
        r = A.analyze(g, f, dt=dt, delay_samples=delay)
        np.testing.assert_allclose(r.lawrence, _loop_solve(g, s, d), rtol=1e-9, atol=1e-12)
        np.testing.assert_allclose(r.hannaford, _seed_chain(g, s, d), rtol=1e-9, atol=1e-12)


def test_conversion_identities_and_round_trip() -> None:
    rng = np.random.default_rng(4)
    f = np.geomspace(0.05, 200.0, 40)
    g = random_gains(rng)
    hb = A.analyze(g, f).lawrence
    h = A.chain_from_lawrence(hb)
    det = hb[:, 0, 0] * hb[:, 1, 1] - hb[:, 0, 1] * hb[:, 1, 0]
    np.testing.assert_allclose(h[:, 0, 0], -hb[:, 0, 0] / hb[:, 1, 0])
    np.testing.assert_allclose(h[:, 0, 1], det / hb[:, 1, 0])
    np.testing.assert_allclose(h[:, 1, 0], -1.0 / hb[:, 1, 0])
    np.testing.assert_allclose(h[:, 1, 1], hb[:, 1, 1] / hb[:, 1, 0])
    np.testing.assert_allclose(A.lawrence_from_chain(h), hb, rtol=1e-10)


def test_pp_and_pf_sanity_forms() -> None:
    f = np.geomspace(0.05, 100.0, 30)
    s = 2j * np.pi * f
    zm, zs, cm, cs = ZM(s), ZS(s), CM(s), CS(s)
    pp = A.analyze(PP, f).lawrence
    np.testing.assert_allclose(pp[:, 0, 0], (cm * zs + cs * zm + zm * zs) / (cs + zs))
    np.testing.assert_allclose(pp[:, 0, 1], cm / (cs + zs))
    np.testing.assert_allclose(pp[:, 1, 0], -cs / (cs + zs))
    np.testing.assert_allclose(pp[:, 1, 1], 1 / (cs + zs))
    pf = A.analyze(PF, f).lawrence
    np.testing.assert_allclose(pf[:, 0, 0], zm + cm)
    np.testing.assert_allclose(pf[:, 0, 1], 1.0)


def test_zt_of_the_free_slave_is_h11_and_grows_with_the_environment() -> None:
    f = np.geomspace(0.05, 10.0, 20)
    free = A.analyze(FOUR, f)
    np.testing.assert_array_equal(free.zt, free.lawrence[:, 0, 0])
    wall = A.analyze(FOUR, f, environment=(100.0, 200.0))
    assert np.all(np.abs(wall.zt[:3]) > np.abs(free.zt[:3]))


# --------------------------------------------------------------------------------------------------------
# Llewellyn


def test_llewellyn_ideal_is_exactly_marginal() -> None:
    r = A.analyze(transparent(ZM, ZS, CM, CS, 0.0, 0.0), REF_F)
    np.testing.assert_allclose(r.llewellyn.eta, 1.0, atol=1e-9)
    assert r.llewellyn.absolutely_stable and r.llewellyn.marginal


@pytest.mark.parametrize(
    ("gains", "table", "tol", "stable"),
    [(PP, 1.0019, 5e-5, True), (PF, 0.049, 5e-4, False), (FOUR, 0.80, 5e-3, False)],
    ids=["pp", "pf", "4ch"],
)
def test_llewellyn_reference_table(gains: FourChannelGains, table: float, tol: float, stable: bool) -> None:
    """docs/algorithms.md §1.4, continuous time, no delay, w in [0.1, 1e3] rad/s; tol = the table's rounding."""
    lw = A.analyze(gains, REF_F).llewellyn
    assert abs(lw.eta_min - table) <= tol, lw.eta_min
    assert lw.absolutely_stable is stable
    assert lw.poles is not None and lw.poles.ok  # the verdicts come from η, not from unstable poles
    if stable:
        assert lw.eta_min >= 1.0 and not lw.marginal


def test_pf_integrator_pole_is_a_boundary_pole_with_positive_residue() -> None:
    p = A.pole_check(PF)
    assert p.ok and p.boundary_ok
    np.testing.assert_allclose(p.poles_h11, [0.0], atol=1e-12)  # H̄11 = Z_m + C_m = ... + K_m/s


def test_unstable_h22_fails_the_pole_condition() -> None:
    bad = FourChannelGains(ZM, ZS, CM, Impedance(0.0, -5.0, 40.0), c1=CS, c2=0.0, c3=0.0, c4=-CM)
    r = A.analyze(bad, REF_F)
    p = r.llewellyn.poles
    assert not p.ok and p.unstable.size > 0 and np.all(p.unstable.real > 0)
    assert np.sum(p.poles_h22.real > 0) == 2  # Z_s + C_s with negative damping: a RHP pair
    assert not r.llewellyn.absolutely_stable


def test_a_boundary_pole_with_negative_residue_fails() -> None:
    neg = FourChannelGains(ZM, ZS, Impedance(0.0, 16.0, -10.0), CS, c1=CS, c2=1.0, c3=0.0, c4=Impedance())
    p = A.pole_check(neg)
    assert p.unstable.size == 0 and not p.boundary_ok and not p.ok


def test_discrete_time_pole_check_sees_delays_and_unit_circle() -> None:
    for delay in (0, 10):
        p = A.pole_check(PP, domain="discrete", dt=1e-3, delay_samples=delay)
        assert p.ok and p.unstable.size == 0
    assert not A.pole_check(
        FourChannelGains(ZM, ZS, CM, Impedance(0.0, -5.0, 40.0), c1=CS, c2=0.0, c3=0.0, c4=-CM),
        domain="discrete", dt=1e-3,
    ).ok


# --------------------------------------------------------------------------------------------------------
# Discrete time


def test_discrete_pp_reproduces_the_continuous_eta_on_mean_velocity_ports() -> None:
    d = A.analyze(PP, REF_F, domain="discrete", dt=1e-3).llewellyn
    assert abs(d.eta_min - 1.0019) <= 1e-4 and d.absolutely_stable
    # On sampled-velocity ports the half-sample misalignment makes even PP look active near Nyquist.
    s = A.analyze(PP, REF_F, domain="discrete", dt=1e-3, port_velocity="sample").llewellyn
    assert s.eta_min < 0 and not s.absolutely_stable


def test_discrete_converges_to_continuous_as_dt_shrinks() -> None:
    f = np.array([0.3, 1.0, 3.0])
    cont = A.analyze(FOUR, f).lawrence
    errs = []
    for dt in (1e-3, 1e-4, 1e-5):
        disc = A.analyze(FOUR, f, domain="discrete", dt=dt, port_velocity="sample").lawrence
        errs.append(np.max(relative_errors(disc, cont)[1]))
    assert errs[0] > errs[1] > errs[2] and errs[2] < 2e-4
    assert errs[0] / errs[1] == pytest.approx(10.0, rel=0.05)  # first order in dt
    assert errs[1] / errs[2] == pytest.approx(10.0, rel=0.05)


def test_mujoco_plant_map_matches_mj_step() -> None:
    import mujoco

    xml = """<mujoco><option timestep="0.00025" integrator="{mj}" gravity="0 0 0"/><worldbody><body>
      <joint name="x" type="slide" axis="1 0 0" damping="1.2"/><inertial pos="0 0 0" mass="2" diaginertia="1 1 1"/>
      </body></worldbody><actuator><motor joint="x"/></actuator></mujoco>"""
    for integ, mj in (("implicitfast", "implicitfast"), ("euler", "Euler"), ("implicit", "implicit"), ("rk4", "RK4")):
        m = mujoco.MjModel.from_xml_string(xml.format(mj=mj))
        d = mujoco.MjData(m)
        d.qpos[0], d.qvel[0], d.ctrl[0] = 0.1, 0.7, 3.0
        mujoco.mj_step(m, d, 4)
        p = A.PlantDiscretization.mujoco(2.0, 1.2, 1e-3, substeps=4, integrator=integ)
        assert d.qvel[0] == pytest.approx(p.e * 0.7 + p.b * 3.0, abs=1e-14)
        assert d.qpos[0] == pytest.approx(0.1 + p.alpha * 0.7 + p.beta * 3.0, abs=1e-14)


def _reference_loop(g: FourChannelGains, plants, f_h: np.ndarray, f_e: np.ndarray, *, dt: float, delay: int):
    """The sampled loop written from the time-domain laws (docs/algorithms.md §1.1), in plain Python.

    Remote (x, v, a, f) packets arrive ``delay`` samples late; accelerations are backward differences of
    the sampled velocity; the slave's force sensor reads the previous sample's f_e; forces are held.
    """
    pm, ps = plants
    n = f_h.size
    xm = vm = xs = vs = vm_prev = vs_prev = fe_meas = 0.0
    qm: list = [(0.0, 0.0, 0.0, 0.0)] * delay
    qs: list = [(0.0, 0.0, 0.0, 0.0)] * delay
    out = {k: np.empty(n) for k in ("v_m", "v_s", "f_h", "f_e")}
    for k in range(n):
        meas_m = (xm, vm, (vm - vm_prev) / dt, f_h[k])
        meas_s = (xs, vs, (vs - vs_prev) / dt, fe_meas)
        vm_prev, vs_prev = vm, vs
        qm.append(meas_m)
        qs.append(meas_s)
        rx_s, rx_m = qm.pop(0), qs.pop(0)  # what the slave / master receive now
        tau_m = (-(g.c_m.damping * vm + g.c_m.stiffness * xm)
                 - (g.c4.mass * rx_m[2] + g.c4.damping * rx_m[1] + g.c4.stiffness * rx_m[0])
                 + g.c_mf * f_h[k] - g.c2 * rx_m[3])
        tau_s = (-(g.c_s.damping * vs + g.c_s.stiffness * xs)
                 + (g.c1.mass * rx_s[2] + g.c1.damping * rx_s[1] + g.c1.stiffness * rx_s[0])
                 + g.c3 * rx_s[3] - g.c_sf * fe_meas)
        out["v_m"][k], out["v_s"][k], out["f_h"][k], out["f_e"][k] = vm, vs, f_h[k], f_e[k]
        um, us = tau_m + f_h[k], tau_s - f_e[k]
        xm, vm = xm + pm.alpha * vm + pm.beta * um, pm.e * vm + pm.b * um
        xs, vs = xs + ps.alpha * vs + ps.beta * us, ps.e * vs + ps.b * us
        fe_meas = f_e[k]
    return out


def test_discrete_model_matches_a_reference_sampled_loop() -> None:
    """Time-domain loop (independent of the z-domain algebra) -> DFT estimate -> discrete analytic H̄."""
    dt, delay, period = 1e-3, 3, 1000
    g = FourChannelGains(ZM, ZS, CM, CS, c1=Impedance(0.5, 64.0, 40.0), c2=1.2, c3=0.8,
                         c4=Impedance(-0.1, -16.0, -10.0), c_mf=0.5, c_sf=0.3)
    plants = (A.PlantDiscretization.zoh(0.5, 0.3, dt), A.PlantDiscretization.zoh(2.0, 1.2, dt))
    harmonics = (1, 2, 5, 10, 20, 50, 100)
    k = np.arange(24 * period)
    phases = -np.pi * np.arange(len(harmonics)) * (np.arange(len(harmonics)) + 1) / len(harmonics)
    u = sum(np.cos(2 * np.pi * h * k / period + p) for h, p in zip(harmonics, phases))
    zero = np.zeros_like(u)
    e1 = _reference_loop(g, plants, u, zero, dt=dt, delay=delay)
    e2 = _reference_loop(g, plants, zero, u, dt=dt, delay=delay)
    assert np.all(np.isfinite(e1["v_m"])) and np.max(np.abs(e1["v_m"])) < 100
    h, cond = estimate_hybrid(e1, e2, period=period, skip=20, harmonics=harmonics)
    f = np.asarray(harmonics) / (period * dt)
    ref = A.analyze(g, f, domain="discrete", dt=dt, delay_samples=delay, port_velocity="sample", plants=plants)
    assert np.all(cond < 10)
    assert np.max(relative_errors(h, ref.lawrence)[1]) < 1e-7  # exact up to the transient's residue


# --------------------------------------------------------------------------------------------------------
# Identification through the simulator


def test_identification_experiments_excite_one_port_each() -> None:
    exp = config.load(CONFIGS / "hybrid_4ch.yaml")
    e1, e2 = identification_experiments(exp, Excitation())
    assert e1.operator.reference.type == "multisine" and e1.environment.profile.type == "constant"
    assert e2.operator.reference.type == "constant" and e2.environment.profile.type == "multisine"
    assert e1.sim.steps == e2.sim.steps == 6 * 4000
    assert e1.architecture == exp.architecture and e1.master == exp.master and e1.channel == exp.channel


def test_environment_force_rejects_a_profile_on_a_wall() -> None:
    from teleop_mj.errors import ConfigError

    with pytest.raises(ConfigError, match=r"environment\.profile"):
        config.load(CONFIGS / "hybrid_4ch.yaml", ["environment.profile.type=constant"])


def test_identified_hybrid_matrix_matches_the_analytic_one() -> None:
    """Non-ideal 4CH (C1 = Cs, C4 = -Cm, C2 = C3 = 1), no delay, through MuJoCo (docs/algorithms.md §1.6)."""
    exp = config.load(CONFIGS / "hybrid_4ch.yaml")
    r = identify(exp)
    assert r.stable and np.all(r.condition < 10)
    low = r.frequency_hz <= 3.0
    assert np.max(r.error[low]) < 0.02  # continuous time: sampling, hold and the force-sensor latency
    assert np.all(np.diff(r.error) > 0)  # ... which grow with frequency
    assert np.max(r.error_discrete) < 1e-3  # the sampled-loop model: the transient's residue only
    # H̄22 = 0 at the force conditions in continuous time; the sampled loop's sensor latency breaks it
    # slightly, and the identified value follows the discrete model.
    assert np.all(r.analytic[:, 1, 1] == 0)
    np.testing.assert_allclose(r.lawrence[:, 1, 1], r.analytic_discrete[:, 1, 1], rtol=1e-3)
    assert np.max(np.abs(r.lawrence[:, 1, 1])) < 1e-3


def test_identification_with_delay_follows_the_delayed_model() -> None:
    exp = config.load(CONFIGS / "hybrid_pp.yaml", ["channel.delay=5"])
    ex = Excitation(period=2000, harmonics=(2, 4, 8, 16, 40), periods=12, transient_periods=9)
    r = identify(exp, excitation=ex)
    assert np.max(r.error_discrete) < 1e-4
    nodelay = A.analyze(gains_of(exp), r.frequency_hz).lawrence
    assert np.max(relative_errors(r.lawrence, nodelay)[1]) > 5 * np.max(r.error_discrete)


# --------------------------------------------------------------------------------------------------------
# Configs and the command line


@pytest.mark.parametrize(
    ("name", "eta_min", "tol", "stable"),
    [("hybrid_pp", 1.0019, 5e-5, True), ("hybrid_pf", 0.049, 5e-4, False), ("hybrid_4ch", 0.80, 5e-3, False),
     ("hybrid_4ch_transparent", 1.0, 1e-9, True)],
)
def test_shipped_configs_reproduce_the_table(name: str, eta_min: float, tol: float, stable: bool) -> None:
    exp = config.load(CONFIGS / f"{name}.yaml")
    lw = A.analyze_experiment(exp, REF_F).llewellyn
    assert abs(lw.eta_min - eta_min) <= tol and lw.absolutely_stable is stable


def test_cli_writes_exactly_the_contract_keys(tmp_path: Path) -> None:
    out = tmp_path / "pp"
    assert main(["hybrid", str(CONFIGS / "hybrid_pp.yaml"), "--points", "50", "--out", str(out), "--quiet"]) == 0
    doc = json.loads((out / "hybrid.json").read_text())
    assert set(doc) == {"frequency_hz", "lawrence", "hannaford", "zt", "llewellyn"}
    assert len(doc["frequency_hz"]) == 50
    for form in ("lawrence", "hannaford"):
        assert set(doc[form]) == {"h11", "h12", "h21", "h22"}
        for entry in doc[form].values():
            assert set(entry) == {"re", "im"} and len(entry["re"]) == len(entry["im"]) == 50
    assert set(doc["zt"]) == {"re", "im"}
    assert set(doc["llewellyn"]) == {"eta", "eta_min", "absolutely_stable"}
    assert doc["llewellyn"]["absolutely_stable"] is True
    assert doc["llewellyn"]["eta_min"] == pytest.approx(1.0019, abs=5e-5)
    assert (out / "hybrid.png").stat().st_size > 10_000
    # Frequencies as requested by default: w in [0.1, 1e3] rad/s.
    assert doc["frequency_hz"][0] == pytest.approx(0.1 / (2 * math.pi))


def test_cli_identify(tmp_path: Path) -> None:
    out = tmp_path / "id"
    code = main(["hybrid", str(CONFIGS / "hybrid_4ch.yaml"), "--points", "40", "--identify", "--out", str(out),
                 "--quiet", "--fmin", "0.1", "--fmax", "30"])
    assert code == 0
    doc = json.loads((out / "hybrid.json").read_text())
    ident = doc["identified"]
    assert {"h11", "h12", "h21", "h22"} <= set(ident)
    assert set(ident["h11"]) == {"re", "im"}
    assert len(ident["frequency_hz"]) == len(ident["h11"]["re"]) == 12
    low = np.array(ident["frequency_hz"]) <= 3.0
    assert max(np.array(ident["error_continuous"])[low]) < 0.02


@pytest.mark.parametrize(
    ("args", "names"),
    [
        (["--fmin", "-1"], "--fmin"),
        (["--fmin", "10", "--fmax", "1"], "--fmin"),
        (["--points", "1"], "--points"),
        (["--domain", "discrete", "--fmax", "600"], "--fmax"),
        # The swap gives scattering_pf's defaults (issue 12.2: not "k_m: unknown key"); with no delay it is invalid.
        (["--set", "architecture.type=scattering_pf"], "channel.delay: scattering_pf needs a delay"),
        (["--set", "master.mass=-1"], "master.mass"),
    ],
)
def test_cli_bad_input_exits_2_with_one_line(tmp_path: Path, capsys, args: list[str], names: str) -> None:
    out = tmp_path / "bad"
    code = main(["hybrid", str(CONFIGS / "hybrid_pp.yaml"), "--out", str(out), *args])
    err = capsys.readouterr().err
    assert code == 2
    assert err.count("\n") == 1 and names in err and "Traceback" not in err
    assert not out.exists()


def test_cli_rejects_architectures_without_a_hybrid_model(tmp_path: Path, capsys) -> None:
    """Every registered architecture outside four_channel/pp/pf is refused, naming architecture.type."""
    from teleop_mj.config.registry import models

    others = sorted(set(models()) - {"four_channel", "pp", "pf"})  # every type a config can name
    if not others:
        pytest.skip("no other architecture registered yet")
    for name in others:
        code = main(["hybrid", str(CONFIGS / "hybrid_pp.yaml"), "--out", str(tmp_path / name),
                     "--set", f"architecture={{type: {name}}}", "--set", "channel.delay=10"])
        err = capsys.readouterr().err
        assert code == 2 and "architecture.type" in err and not (tmp_path / name).exists()


def test_cli_missing_config_exits_2(tmp_path: Path, capsys) -> None:
    assert main(["hybrid", str(tmp_path / "nope.yaml"), "--out", str(tmp_path / "o")]) == 2
    assert capsys.readouterr().err.count("\n") == 1
