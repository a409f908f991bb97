"""Issue 16's acceptance through the real engine (``Simulation``, the path of ``teleop-mj run``): the
shipped 3-DoF desktop device (phantom3) driving the shipped 7-DoF arm (panda7).

* a constant task-space push of F against a plane of any orientation (seeded random normals), zero delay,
  transparent couplings: steady contact force F along the normal (2 %) and penetration F / Ke (3 %),
  the penetration from the tip's forward kinematics (``contact.tip_penetration``), not from the solver;
* gravity compensation holds the pose of both shipped devices through the engine;
* free-motion tracking of the transparent couplings: bounded, and for PP the quasi-static closed form
  e = tau_s / k_s (the error halves when the coupling's stiffness doubles);
* the wave channel energy, the tank bookkeeping and TDPA's port inequality (``tests/axes_invariants.py``)
  on the engine's signals of 3-D runs onto a plane under delay, jitter and loss, and TDPA's acting laws are
  the d-axis four-channel laws (an idle controller gives the plain coupling's run bit for bit).

The 1-DoF regression values are guarded by ``tests/test_regression.py`` (``tests/regression.json``).
"""
from __future__ import annotations

from pathlib import Path

import mujoco
import numpy as np
import pytest

from axes_invariants import tank_bookkeeping, tdpa_port_inequality, wave_channel_energy
from teleop_mj import config
from teleop_mj.core import contact, task_space
from teleop_mj.core.couplings import tdpa
from teleop_mj.core.loop import simulate
from teleop_mj.errors import ConfigError

CONFIGS = Path(__file__).resolve().parents[1] / "configs"
KE, BE = 2000.0, 50.0


def shipped_pair(**sections) -> dict:
    """phantom3 -> panda7 in a 3-D position task, zero delay, free motion, zero force, 1 kHz."""
    d = dict(architecture={"type": "pp"}, sim={"duration": 1.0, "integrator": "implicitfast"},
             master={"model": "phantom3", "end_effector": "ee"}, slave={"model": "panda7", "end_effector": "ee"},
             environment={"type": "none"}, recording={"rerun": False},
             operator={"type": "force", "profile": {"type": "constant", "value": [0.0, 0.0, 0.0]}})
    d.update(sections)
    return d


def tip_start() -> tuple[np.ndarray, float]:
    """The slave tip sphere's centre at the start pose (qpos0) and its radius, from the slave file alone."""
    spec, _ = config.task.load_spec("panda7", tip="ee_tip")
    model = spec.compile()
    data = mujoco.MjData(model)
    mujoco.mj_kinematics(model, data)
    return data.geom("ee_tip").xpos.copy(), float(model.geom("ee_tip").size[0])


def random_normal(rng: np.random.Generator) -> np.ndarray:
    n = rng.normal(size=3)
    return n / np.linalg.norm(n)


# --------------------------------------------------------------------------------------------------------
# A constant push against a plane of any orientation

PUSH_ARCHS = {
    # equal springs: the master balances k_m e = F, the slave pushes k_s e = F
    "pp": ({"type": "pp", "k_m": 400.0, "b_m": 20.0, "k_s": 400.0, "b_s": 40.0}, {}),
    # transparent four-channel with a nominal model consistent with the undamped joints
    "four_channel": ({"type": "four_channel", "gamma": 0.0}, {"damping": 0.0}),
}


@pytest.mark.parametrize("arch", PUSH_ARCHS)
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_a_constant_push_against_a_plane_of_any_orientation_gives_F_and_F_over_Ke(arch, seed):
    n = random_normal(np.random.default_rng(seed))
    F = 5.0
    centre, r = tip_start()
    plane = {"type": "plane", "position": (centre - (r + 0.002) * n).tolist(), "normal": n.tolist(),
             "stiffness": KE, "damping": BE}
    law, damping = PUSH_ARCHS[arch]
    e = config.load_dict(shipped_pair(
        architecture=law, environment=plane, sim={"duration": 1.5, "integrator": "implicitfast"},
        master={"model": "phantom3", "end_effector": "ee", **damping},
        slave={"model": "panda7", "end_effector": "ee", **damping},
        operator={"type": "force", "profile": {"type": "constant", "value": (-F * n).tolist()}}))
    res = simulate(e)
    s = res.signals
    tail = slice(-250, None)  # the last 0.25 s
    f_e = s["f_e"][tail]
    normal_force = f_e @ -n  # f_e is the force on the environment: along the push, -n
    assert res.metrics["stability"] == "settled"
    assert abs(normal_force.mean() / F - 1.0) < 0.02, normal_force.mean()
    assert np.ptp(normal_force) < 0.01 * F  # steady, not a mean over an oscillation
    # frictionless: the contact force has no tangential part
    tangential = f_e - np.outer(f_e @ n, n)
    assert np.abs(tangential).max() < 1e-9 * F
    depth = contact.tip_penetration(e.environment, "panda7", s["q_s"][tail])
    assert abs(depth.mean() / (F / KE) - 1.0) < 0.03, depth.mean()
    assert res.metrics["max_penetration"] >= depth.max()


def test_the_push_reads_zero_force_before_contact_and_its_sign_is_the_1dof_one():
    """Free until the tip arrives (f_e = 0 exactly), then f_e points along the push (into the plane)."""
    n = np.array([0.0, 0.0, 1.0])
    centre, r = tip_start()
    plane = {"type": "plane", "position": (centre - (r + 0.01) * n).tolist(), "normal": n.tolist(),
             "stiffness": KE, "damping": BE}
    e = config.load_dict(shipped_pair(architecture=PUSH_ARCHS["pp"][0], environment=plane,
                                      operator={"type": "force", "profile": {"type": "constant",
                                                                             "value": [0.0, 0.0, -3.0]}}))
    s = simulate(e).signals
    depth = contact.tip_penetration(e.environment, "panda7", s["q_s"])
    free = depth < 0.0
    assert free[:50].all() and not free[-100:].any()
    assert not s["f_e"][free].any()
    assert (s["f_e"][-100:, 2] < 0).all() and np.abs(s["f_e"][-100:, :2]).max() < 1e-12


def test_the_contact_law_follows_a_mass_override_of_the_slave():
    """slave.mass rescales the arm's bodies before compiling; the contact's solref is computed after it
    (mj_setConst, set_contact), so the push still gives F / Ke, and a heavier arm changes the weights."""
    n = np.array([0.0, 0.0, 1.0])
    F = 4.0
    centre, r = tip_start()
    plane = {"type": "plane", "position": (centre - (r + 0.002) * n).tolist(), "normal": n.tolist(),
             "stiffness": KE, "damping": BE}
    sections = dict(architecture=PUSH_ARCHS["pp"][0], environment=plane, sim={"duration": 1.5},
                    operator={"type": "force", "profile": {"type": "constant", "value": [0.0, 0.0, -F]}})
    light = task_space.TaskPlant(config.load_dict(shipped_pair(**sections)))
    e = config.load_dict(shipped_pair(**sections, slave={"model": "panda7", "end_effector": "ee", "mass": 40.0}))
    heavy = task_space.TaskPlant(e)
    bodies = [b for b in range(heavy.model.nbody) if heavy.model.body(b).name.startswith("slave/")]
    ratio = heavy.model.body_mass[bodies] / light.model.body_mass[bodies]
    assert abs(heavy.model.body_mass[bodies].sum() - 40.0) < 1e-9 and np.ptp(ratio) < 1e-12
    # every body's principal inertia scales by the same factor, its frame kept (the file's fullinertia)
    np.testing.assert_allclose(heavy.model.body_inertia[bodies], light.model.body_inertia[bodies] * ratio[0, None],
                               rtol=1e-12)
    np.testing.assert_allclose(np.abs(heavy.model.body_iquat[bodies]), np.abs(light.model.body_iquat[bodies]),
                               atol=1e-12)
    assert contact.contact_weight(heavy.model) < contact.contact_weight(light.model)
    s = simulate(e).signals
    depth = contact.tip_penetration(e.environment, "panda7", s["q_s"][-250:])
    assert abs((s["f_e"][-250:] @ -n).mean() / F - 1.0) < 0.02
    assert abs(depth.mean() / (F / KE) - 1.0) < 0.03


def test_a_slave_without_the_tip_geom_is_refused_with_the_config(tmp_path):
    arm = tmp_path / "arm.xml"
    arm.write_text('<mujoco><worldbody><body name="l"><joint name="j" type="hinge"/><geom size="0.05"/>'
                   '<site name="ee" pos="0.1 0 0"/></body></worldbody></mujoco>')
    plane = {"type": "plane", "position": [0.0, 0.0, 0.0], "normal": [0.0, 0.0, 1.0]}
    with pytest.raises(ConfigError, match=r"^slave\.model: environment\.type plane .*'ee_tip'") as err:
        config.load_dict(shipped_pair(environment=plane, master={"model": str(arm), "end_effector": "ee",
                                                                   "task": ["x"]},
                                      slave={"model": str(arm), "end_effector": "ee", "task": ["x"]},
                                      operator={"type": "force", "profile": {"type": "constant", "value": 0.0}}))
    assert "\n" not in str(err.value)
    joints = {"type": "plane", "position": [0.3, 0.0, 0.5], "normal": [0.0, 0.0, 1.0]}
    with pytest.raises(ConfigError, match=r"^slave\.task: environment\.type plane needs a position task"):
        config.load_dict(shipped_pair(environment=joints, master={"model": "planar2_master", "task": "joints"},
                                      slave={"model": "planar2_slave", "task": "joints"},
                                      operator={"type": "force", "profile": {"type": "constant",
                                                                             "value": [0.0, 0.0]}}))


# --------------------------------------------------------------------------------------------------------
# Gravity compensation through the engine


def test_gravity_compensation_holds_the_shipped_devices_still_through_the_engine():
    e = config.load_dict(shipped_pair())
    s = simulate(e).signals
    for q in (s["q_m"], s["q_s"]):
        assert np.abs(q - q[0]).max() < 1e-9
    # the same combined model without MuJoCo's gravcomp falls: the test above can fail
    plant = task_space.TaskPlant(e)
    assert plant.model.opt.gravity[2] < 0 and np.all(plant.model.body_gravcomp[1:] == 1.0)
    plant.model.body_gravcomp[:] = 0.0
    q0 = plant.data.qpos.copy()
    for _ in range(200):
        mujoco.mj_step(plant.model, plant.data)
    assert np.abs(plant.data.qpos - q0).max() > 1e-2


# --------------------------------------------------------------------------------------------------------
# Free-motion tracking of the transparent couplings

CIRCLE = {"type": "pid", "kp": 200.0, "ki": 0.0, "kd": 5.0, "reference": [
    {"type": "sine", "amplitude": 0.02, "frequency": 0.5, "phase": float(np.pi / 2), "offset": -0.02},
    {"type": "sine", "amplitude": 0.02, "frequency": 0.5},
    {"type": "constant", "value": 0.0}]}


def _track(arch: dict, **sections) -> dict:
    e = config.load_dict(shipped_pair(architecture=arch, operator=CIRCLE, sim={"duration": 2.0}, **sections))
    return simulate(e).signals


@pytest.mark.parametrize("arch, devices", [
    ({"type": "pp", "k_m": 400.0, "b_m": 20.0, "k_s": 400.0, "b_s": 40.0}, {}),
    ({"type": "four_channel", "gamma": 0.0}, {"damping": 0.0}),
], ids=["pp", "four_channel"])
def test_free_motion_tracking_of_the_transparent_couplings_is_bounded(arch, devices):
    dev = lambda name: {"model": name, "end_effector": "ee", **devices}  # noqa: E731
    s = _track(arch, master=dev("phantom3"), slave=dev("panda7"))
    err = np.linalg.norm(s["x_m"] - s["x_s"], axis=1)
    travelled = np.linalg.norm(s["x_m"] - s["x_m"][0], axis=1).max()
    assert travelled > 0.02  # the circle was driven
    # measured: pp 5.2 mm max, 3.9 mm RMS; four-channel 3.4 mm, 2.6 mm, on a 41 mm circle
    assert err.max() < 0.15 * travelled and np.sqrt(np.mean(err ** 2)) < 0.1 * travelled


def test_pp_free_motion_error_is_the_slave_force_over_k_s():
    """PP's slave law tau_s = k_s e + b_s de/dt (b_s / k_s fixed): the slave needs about the same force to
    follow the same circle whatever the coupling's stiffness, so e ~ tau_s / k_s and doubling k_m = k_s
    (and the dampings) halves the tracking error."""
    rms = []
    for k in (400.0, 800.0):
        s = _track({"type": "pp", "k_m": k, "b_m": k / 20, "k_s": k, "b_s": k / 10})
        err = s["x_m"] - s["x_s"]
        rms.append(np.sqrt(np.mean(np.sum(err[500:] ** 2, axis=1))))
    assert abs(rms[0] / rms[1] - 2.0) < 0.3, rms


# --------------------------------------------------------------------------------------------------------
# Passivity invariants in 3-D under delay, jitter and loss, on the engine's signals

BAD_CHANNEL = ["sim.duration=2.0", "channel.delay=10", "channel.jitter={type: uniform, max: 6}", "channel.loss=0.2",
               "sim.seed=3"]


def _plane_run(arch: str, *sets: str):
    e = config.load(CONFIGS / f"mdof_{arch}_plane_delay10.yaml", [*BAD_CHANNEL, *sets])
    res = simulate(e)
    s = res.signals
    assert np.isfinite(s["x_s"]).all() and res.metrics["contact_samples"] > 50  # it touched the plane
    assert (np.ptp(s["x_s"], axis=0) > 1e-3).all()  # every axis moved
    return e, s


@pytest.mark.parametrize("arch", ["scattering_pf", "scattering_pp"])
def test_wave_channel_energy_in_3d_through_the_engine(arch):
    _, s = _plane_run(arch)
    wave_channel_energy(s)


@pytest.mark.parametrize("arch", ["two_layer_pf", "two_layer_pp"])
@pytest.mark.parametrize("saturation", ["strict", "predictive"])
def test_tank_bookkeeping_in_3d_through_the_engine(arch, saturation):
    e, s = _plane_run(arch, f"architecture.saturation={saturation}")
    tank_bookkeeping(s, e.architecture.h_m0, e.architecture.h_s0, strict=saturation == "strict")


@pytest.mark.parametrize("arch", ["tdpa_pf", "tdpa_pp"])
def test_tdpa_port_inequality_in_3d_through_the_engine(arch):
    e, s = _plane_run(arch)
    # the predictive controller's overshoot is within its prediction-excess bound (tdpa's docstring)
    bound = max(tdpa.prediction_excess(s[f"tau_{j}_task"], s[f"x_{j}"], s[f"v_{j}"], dt=e.sim.dt, eps=0.0)[-1]
                for j in "ms")
    tdpa_port_inequality(s, tol=bound + 1e-12)


def test_tdpa_pf_acts_through_the_d_axis_four_channel_laws():
    """On this run the PF's controller never acts, and the run is the plain PF's bit for bit: TDPA's act
    calls four_channel's d-axis laws with the same gains."""
    plain = simulate(config.load(CONFIGS / "mdof_pf_plane_delay10.yaml", ["sim.duration=1.5"])).signals
    s = simulate(config.load(CONFIGS / "mdof_tdpa_pf_plane_delay10.yaml", ["sim.duration=1.5"])).signals
    np.testing.assert_array_equal(s["tau_s_task"], s["tau_s_tl"])
    np.testing.assert_array_equal(s["tau_m_task"], s["tau_m_tl"])
    for name in ("x_m", "x_s", "tau_m_task", "tau_s_task", "f_e", "q_s"):
        np.testing.assert_array_equal(s[name], plain[name], err_msg=name)


def test_tdpa_pp_demands_are_the_per_axis_pp_law_of_the_delayed_states():
    """TDPA-PP's transparent-layer demands (before its controller, which acts on this run) are PP's law
    per axis with per-axis gains, on the states the other side sent N = 10 samples earlier (ideal channel
    and sensors): tau_m,tl = -(B_m v_m + K_m x_m) + B_m v_s(k-N) + K_m x_s(k-N), and the slave's mirror."""
    km, bm, ks, bs = [300.0, 250.0, 200.0], [10.0, 12.0, 8.0], [300.0, 350.0, 400.0], [30.0, 25.0, 35.0]
    arch = f"{{type: tdpa_pp, k_m: {km}, b_m: {bm}, k_s: {ks}, b_s: {bs}}}"
    e = config.load(CONFIGS / "mdof_tdpa_pp_plane_delay10.yaml", ["sim.duration=2.0", f"architecture={arch}"])
    s = simulate(e).signals
    n = e.channel.delay
    x_m, v_m, x_s, v_s = s["x_m"], s["v_m"], s["x_s"], s["v_s"]
    km, bm, ks, bs = (np.array(g) for g in (km, bm, ks, bs))
    tau_m = -(bm * v_m[n:] + km * x_m[n:]) + bm * v_s[:-n] + km * x_s[:-n]
    tau_s = -(bs * v_s[n:] + ks * x_s[n:]) + bs * v_m[:-n] + ks * x_m[:-n]
    np.testing.assert_allclose(s["tau_m_tl"][n:], tau_m, rtol=0, atol=1e-12)
    np.testing.assert_allclose(s["tau_s_tl"][n:], tau_s, rtol=0, atol=1e-12)
    assert np.abs(s["tau_s_task"] - s["tau_s_tl"]).max() > 1e-3  # and the controller did act
    assert (np.ptp(s["x_s"], axis=0) > 1e-3).all()
