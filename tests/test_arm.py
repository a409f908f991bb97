"""operator.type: arm (docs/algorithms.md §8.2): the arm never generates energy (seeded runs against a wall,
beyond the Z-width boundary and in free motion), its energy balance closes exactly, its rest force is the
closed form of springs in series, its step response that of a mass-spring-damper (exact discrete map and
continuous closed form)."""
from __future__ import annotations

import math

import numpy as np
import pytest

from teleop_mj import config
from teleop_mj.config import ARM_DEFAULTS
from teleop_mj.core.loop import simulate
from teleop_mj.core.worlds import simulate_worlds
from teleop_mj.errors import ConfigError
from conftest import CONFIGS, experiment

DT = 1e-3
#: the energy balance holds to rounding: |error| <= REL * (initial energy + the largest energy moved) [J]
REL = 1e-9


def _arm(x0=0.3, **arm):
    return {"type": "arm", "reference": {"type": "constant", "value": x0}, **arm}


def _energy_identity(r, arm: dict) -> np.ndarray:
    """E_arm(0) - E_arm(k) - E_arm_out(k) - D(k), which the premise makes 0: D(k) = sum_{j<k} h v(j+1)^2
    (B - K h / 2) is the energy the implicit damper takes minus what the held spring makes (§8.2).
    Computed from x_m, v_m alone, independently of the arm's own signals."""
    K, B = arm["stiffness"], arm["damping"]
    x, v = r.signals["x_m"], r.signals["v_m"]
    x0 = arm["reference"]["value"]
    e = 0.5 * K * (x - x0) ** 2
    d = np.zeros(len(x))
    np.cumsum(DT * v[1:] ** 2 * (B - K * DT / 2), out=d[1:])
    return e[0] - e - r.signals["E_arm_out"] - d, e


def _seeded_arms(seed: int, n: int) -> list[dict]:
    """n arms of a seeded draw across the published ranges (§8.2): 0.01-2 kg, 1-30 N s/m, 50-1000 N/m,
    intention points 0.1-0.5 m (inside a wall at 0.05 m or out in free space)."""
    rng = np.random.default_rng(seed)
    return [_arm(x0=float(rng.uniform(0.1, 0.5)), mass=float(rng.uniform(0.01, 2.0)),
                 damping=float(rng.uniform(1.0, 30.0)), stiffness=float(rng.uniform(50.0, 1000.0)))
            for _ in range(n)]


@pytest.mark.parametrize("arch,env,delay", [
    ("pf", {"type": "wall", "position": 0.05, "stiffness": 400.0, "damping": 10.0}, 5),
    ("pf", {"type": "wall", "position": 0.05, "stiffness": 3000.0, "damping": 0.0}, 10),  # past the Z-width
    ("pp", {"type": "wall", "position": 0.05, "stiffness": 2000.0, "damping": 10.0}, 10),
    ("four_channel", {"type": "none"}, 3),
    ("pf", {"type": "none"}, 0),
], ids=["pf-wall", "pf-wall-unstable", "pp-wall", "4ch-free", "pf-free"])
def test_the_arm_never_generates_energy(arch, env, delay):
    """With a constant intention the energy the arm delivered to the master up to every sample stays below
    its initial stored energy (to REL), whatever the rest of the loop does, also when the coupling is
    unstable and bounces the master (a limit cycle); and the exact balance closes."""
    arms = _seeded_arms(17 + delay, 6)
    exps = [experiment(architecture={"type": arch}, environment=env, channel={"delay": delay}, operator=a,
                       sim={"duration": 3.0, "seed": 3}, sensors={"slave": {"force_noise": 0.1}}) for a in arms]
    results = simulate_worlds(exps)
    classes = set()
    for a, r in zip(arms, results):
        classes.add(r.stability)
        e0 = r.signals["E_arm"][0]
        assert e0 == pytest.approx(0.5 * a["stiffness"] * a["reference"]["value"] ** 2, rel=1e-12)
        out = r.signals["E_arm_out"]
        tol = REL * (e0 + np.max(np.abs(out)))
        assert np.all(out <= e0 + tol), (a, float(np.max(out - e0)))
        assert np.max(out) > 0.1 * e0  # it did deliver energy: the bound is not met by doing nothing
        residual, e = _energy_identity(r, a)
        np.testing.assert_allclose(residual, 0.0, rtol=0, atol=tol)
        np.testing.assert_allclose(r.signals["E_arm"], e, rtol=1e-12, atol=1e-15)
    # a world is its single run (each world's hand mass and damper in its own body), bit for bit in free
    # motion and on a wall (tests/test_worlds.py)
    alone = simulate(exps[-1])
    for name, values in alone.signals.items():
        np.testing.assert_array_equal(values, results[-1].signals[name], err_msg=name)
    if env.get("stiffness") == 3000.0:
        assert "oscillating" in classes  # a master that bounces for good: the arm still takes energy out


def test_the_sampled_spring_bound_is_checked_at_its_boundary():
    """damping >= stiffness dt / 2 (Colgate & Schenkel): exactly at it is accepted, just below refused."""
    k = 1000.0
    experiment(operator=_arm(stiffness=k, damping=k * DT / 2))
    with pytest.raises(ConfigError, match=r"^operator.damping: .* >= stiffness \* sim.dt / 2 = 0.5 N s/m"):
        experiment(operator=_arm(stiffness=k, damping=k * DT / 2 * (1 - 1e-9)))
    with pytest.raises(ConfigError, match=r"^sim.integrator: the arm operator needs"):
        experiment(operator=_arm(), sim={"integrator": "rk4"})
    with pytest.raises(ConfigError, match=r"^sim.substeps: "):
        experiment(operator=_arm(), sim={"substeps": 2})


def test_the_arm_rest_force_is_the_closed_form_of_springs_in_series():
    """Pushing into the wall through PF at rest: the arm's spring K, the slave's position gain k_s and the
    wall Ke in series, f = (x_0 - x_w) / (1/K + 1/k_s + 1/Ke); the arm's force equals f_e (PF reflects it),
    and f_arm = K (x_0 - x_m)."""
    x0, xw, K, ke, k_s = 0.3, 0.05, 300.0, 200.0, 40.0
    r = simulate(experiment(architecture={"type": "pf"}, operator=_arm(x0=x0, stiffness=K), sim={"duration": 15.0},
                            environment={"type": "wall", "position": xw, "stiffness": ke, "damping": 10.0}))
    assert r.stability == "settled"
    f = (x0 - xw) / (1 / K + 1 / k_s + 1 / ke)
    s = r.signals
    assert s["f_arm"][-1] == pytest.approx(f, rel=1e-4)
    assert s["f_e"][-1] == pytest.approx(f, rel=1e-4)
    assert s["f_arm"][-1] == pytest.approx(K * (x0 - s["x_m"][-1]), rel=1e-6)
    assert s["E_arm"][-1] == pytest.approx(f * f / (2 * K), rel=2e-4)


def test_the_step_response_is_the_mass_spring_damper():
    """Free motion through PF (no wall: tau_m = 0): the master plus the hand, (M + m) a = K (A - x) - (D + B) v.
    The trace is MuJoCo's semi-implicit map of it to 1e-12 and the continuous closed form to 1 % of A."""
    a, m, b, k = 0.2, 0.3, 4.0, 500.0
    arm = {"type": "arm", "mass": m, "damping": b, "stiffness": k, "reference": {"type": "step", "amplitude": a}}
    r = simulate(experiment(architecture={"type": "pf"}, environment={"type": "none"}, operator=arm,
                            sim={"duration": 2.0}))
    s = r.signals
    assert np.all(s["tau_m"] == 0.0)
    mt, dt_ = 0.5 + m, 5.0 + b  # the seed master: 0.5 kg, 5 N s/m
    x, v = np.zeros(len(s["t"])), np.zeros(len(s["t"]))
    for j in range(len(x) - 1):  # implicit damping, semi-implicit position (docs/algorithms.md §1)
        v[j + 1] = (mt * v[j] + DT * k * (a - x[j])) / (mt + DT * dt_)
        x[j + 1] = x[j] + DT * v[j + 1]
    np.testing.assert_allclose(s["x_m"], x, rtol=0, atol=1e-12)
    np.testing.assert_allclose(s["v_m"], v, rtol=0, atol=1e-11)
    wn = math.sqrt(k / mt)
    zeta = dt_ / (2 * math.sqrt(k * mt))
    wd = wn * math.sqrt(1 - zeta ** 2)
    t = s["t"]
    closed = a * (1 - np.exp(-zeta * wn * t) * (np.cos(wd * t) + zeta * wn / wd * np.sin(wd * t)))
    assert np.max(np.abs(s["x_m"] - closed)) < 0.01 * a
    assert np.max(s["x_m"]) > a * (1 + 0.5 * math.exp(-zeta * math.pi / math.sqrt(1 - zeta ** 2)))  # it overshoots
    np.testing.assert_allclose(s["x_ref"], np.where(t >= 0, a, 0.0))
    np.testing.assert_allclose(s["f_h"], k * (a - s["x_m"]), rtol=0, atol=1e-12)


def test_the_intention_force_shifts_the_rest_point():
    """A constant intention force f_0 with intention point x_0 is the spring toward x_0 + f_0 / K: the arm's
    stored energy is measured from there and the master comes to rest there (free motion)."""
    arm = _arm(x0=0.1, stiffness=200.0)
    arm["profile"] = {"type": "constant", "value": 20.0}
    r = simulate(experiment(architecture={"type": "pf"}, environment={"type": "none"}, operator=arm,
                            sim={"duration": 6.0}))
    assert r.signals["x_m"][-1] == pytest.approx(0.2, rel=1e-6)
    assert r.signals["E_arm"][0] == pytest.approx(0.5 * 200.0 * 0.2 ** 2)
    assert np.all(r.signals["E_arm_out"] <= r.signals["E_arm"][0] * (1 + REL))
    np.testing.assert_array_equal(r.signals["f_int"], 20.0)


def test_defaults_and_the_shipped_arm_configs():
    e = experiment(operator={"type": "arm"})
    assert (e.operator.mass, e.operator.damping, e.operator.stiffness) == (
        ARM_DEFAULTS["mass"], ARM_DEFAULTS["damping"], ARM_DEFAULTS["stiffness"])
    r = simulate(config.load(CONFIGS / "arm_pf_wall_delay10.yaml"))
    assert r.stability == "settled" and r.signals["f_e"][-1] > 0.0
    k0 = int(np.searchsorted(r.signals["t"], 0.5))  # the intention steps at 0.5 s, then holds
    assert r.signals["E_arm"][k0] == pytest.approx(150.0)  # K/2 (1 m)^2, the master still at 0
    assert np.all(r.signals["E_arm_out"] <= r.signals["E_arm"][k0] * (1 + REL))


def test_the_run_command_records_the_arm_and_the_replay(tmp_path):
    """Real outputs: the shipped arm and replay configs through ``teleop-mj run``, each a recording that
    ``rerun rrd verify`` accepts and a trace with the operator's signals."""
    import os
    import subprocess
    import sys

    from conftest import ROOT, rrd_verify

    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    for name, extra in (("arm_pf_wall_delay10", {"f_arm", "E_arm", "E_arm_out", "f_int", "x_ref"}),
                        ("replay_pf_contact", set())):
        out = tmp_path / name
        p = subprocess.run([sys.executable, "-m", "teleop_mj.cli", "run", str(CONFIGS / f"{name}.yaml"), "--out",
                            str(out), "--quiet"], capture_output=True, text=True, cwd=ROOT, timeout=300, env=env)
        assert p.returncode == 0, p.stderr
        v = rrd_verify(out / "recording.rrd")
        assert v.returncode == 0, v.stderr
        with np.load(out / "trace.npz") as z:
            assert extra <= set(z.files) and ("x_ref" in z.files) == ("x_ref" in extra)


def test_the_wave_b_bound_counts_the_hand_on_the_master():
    """scattering_pf's bound on b (2 M/dt + D for a held damping) is the master's with the hand on it:
    b = 1200 N s/m lies between the bare master's 1005 and the master-with-hand's 1410 N s/m."""
    arch = {"type": "scattering_pf", "b": 1200.0}
    experiment(architecture=arch, channel={"delay": 10}, operator=_arm())  # 0.5 + 0.2 kg, 5 + 5 N s/m
    with pytest.raises(ConfigError, match=r"^architecture.b: b = 1200 N s/m must be below 1005 N s/m"):
        experiment(architecture=arch, channel={"delay": 10}, operator={"type": "force"})


def test_without_the_implicit_damper_the_held_spring_generates_energy():
    """The bound can fail: the same arm with B = 0 (below K dt / 2, which the config refuses; built here
    past the check) delivers more than it stored, by the held spring's K dx^2 / 2 per sample (the balance
    with D(k) < 0 still closes)."""
    e = experiment(architecture={"type": "pf"}, environment={"type": "none"}, operator=_arm(x0=0.3, stiffness=1000.0),
                   sim={"duration": 1.0}, master={"damping": 0.0})
    e = e.model_copy(update={"operator": e.operator.model_copy(update={"damping": 0.0})})
    r = simulate(e)
    e0, out = r.signals["E_arm"][0], r.signals["E_arm_out"]
    assert np.max(out) > e0 * (1 + 1e-3)  # generated energy, far above the tolerance of the passive test
    residual, _ = _energy_identity(r, {"stiffness": 1000.0, "damping": 0.0, "reference": {"value": 0.3}})
    np.testing.assert_allclose(residual, 0.0, rtol=0, atol=REL * (e0 + np.max(np.abs(out))))
