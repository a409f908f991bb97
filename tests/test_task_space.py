"""Articulated MJCF devices in task space (issue 16): the engine in d axes against independent forms.

Fixtures (tests/models/): ``arm3.xml`` (3-DoF spatial arm, gravity on) as master, ``arm4.xml`` (redundant
4-DoF arm, gravity on) as slave, and ``cartesian3_*.xml``: three independent slides each equal to the 1-DoF
scene's device, so a d = 3 ``task: joints`` run must be three 1-DoF runs side by side.
"""
from __future__ import annotations

from pathlib import Path

import mujoco
import numpy as np
import pytest

from teleop_mj import config
from teleop_mj.core import task_space
from teleop_mj.core.loop import simulate
from teleop_mj.errors import ConfigError

MODELS = Path(__file__).parent / "models"
ARM3, ARM4 = str(MODELS / "arm3.xml"), str(MODELS / "arm4.xml")
CART_M, CART_S = str(MODELS / "cartesian3_master.xml"), str(MODELS / "cartesian3_slave.xml")


def arms(**sections) -> dict:
    """A config of the 3-DoF arm driving the 4-DoF arm in a 3-D position task, free motion."""
    d = dict(architecture={"type": "pp"}, sim={"duration": 1.0}, environment={"type": "none"},
             master={"model": ARM3, "end_effector": "ee"}, slave={"model": ARM4, "end_effector": "ee"},
             operator={"type": "force", "profile": {"type": "constant", "value": [0.0, 0.0, 0.0]}})
    for key, value in sections.items():
        d[key] = {**d.get(key, {}), **value} if isinstance(value, dict) and key in ("master", "slave", "sim") else value
    return d


def cartesian(**sections) -> dict:
    d = dict(sim={"duration": 2.0}, environment={"type": "none"},
             master={"model": CART_M, "task": "joints"}, slave={"model": CART_S, "task": "joints"})
    d.update(sections)
    return d


# --------------------------------------------------------------------------------------------------------
# MuJoCo: the split step is the step


@pytest.mark.parametrize("integrator", ["euler", "implicit", "implicitfast"])
def test_step1_then_step2_is_mj_step_bit_for_bit(integrator):
    e = config.load_dict(arms(sim={"integrator": integrator}))
    model = task_space.build_model(e)
    a, b = mujoco.MjData(model), mujoco.MjData(model)
    rng = np.random.default_rng(3)
    for _ in range(200):
        ctrl = rng.normal(0.0, 2.0, model.nu)
        a.ctrl[:] = ctrl
        b.ctrl[:] = ctrl
        mujoco.mj_step(model, a)
        mujoco.mj_step1(model, b)
        mujoco.mj_step2(model, b)
    np.testing.assert_array_equal(a.qpos, b.qpos)
    np.testing.assert_array_equal(a.qvel, b.qvel)
    assert np.ptp(a.qpos) > 1e-3  # it moved: the comparison is not of two resting states


# --------------------------------------------------------------------------------------------------------
# d = 3 decoupled devices are three 1-DoF runs


REFS = [{"type": "sine", "amplitude": 0.3, "frequency": 0.7},
        {"type": "step", "amplitude": -0.2, "start": 0.1},
        {"type": "sine", "amplitude": 0.5, "frequency": 0.3, "phase": 1.0}]


@pytest.mark.parametrize("arch,delay", [("pp", 0), ("pp", 7), ("four_channel", 3), ("pf", 5)])
def test_three_decoupled_axes_equal_three_1dof_runs(arch, delay):
    op = {"type": "pid", "kp": 300.0, "ki": 20.0, "kd": 30.0}
    three = simulate(config.load_dict(cartesian(architecture={"type": arch}, channel={"delay": delay},
                                                operator={**op, "reference": REFS})))
    assert three.signals["x_m"].shape == (2000, 3) and three.signals["tau_s"].shape == (2000, 3)
    for i, ref in enumerate(REFS):
        one = simulate(config.load_dict(dict(sim={"duration": 2.0}, environment={"type": "none"},
                                             architecture={"type": arch}, channel={"delay": delay},
                                             operator={**op, "reference": ref})))
        for name in ("x_m", "x_s", "v_m", "v_s", "f_h", "f_e"):
            np.testing.assert_array_equal(three.signals[name][:, i], one.signals[name], err_msg=f"{name}[{i}]")
        np.testing.assert_array_equal(three.signals["tau_s_task"][:, i], one.signals["tau_s"])
        np.testing.assert_array_equal(three.signals["x_ref"][:, i], one.signals["x_ref"])
        assert three.metrics[f"position_rmse_q{i}"] == one.metrics["position_rmse"]
    assert np.ptp(three.signals["x_s"], axis=0).min() > 0.1  # every axis moved


def test_pp_steady_drift_under_a_constant_force_matches_the_closed_form():
    """Zero delay, constant F on a free pair: both drift at v with K_s e = D_s v and F - K_m e = D_m v, so
    e = x_m - x_s = F / (K_m + D_m K_s / D_s) per axis (PP, K_m = 100, K_s = 400, D_m = 5, D_s = 10)."""
    F = np.array([3.0, -1.5, 0.6])
    room = {"workspace": [-50.0, 50.0]}
    r = simulate(config.load_dict(cartesian(architecture={"type": "pp", "k_m": 100.0, "k_s": 400.0},
                                            sim={"duration": 12.0, "bound": 100.0},
                                            master={"model": CART_M, "task": "joints", **room},
                                            slave={"model": CART_S, "task": "joints", **room},
                                            operator={"type": "force",
                                                      "profile": {"type": "constant", "value": F.tolist()}})))
    assert r.reason == "completed"
    s = r.signals
    e = s["x_m"][-1] - s["x_s"][-1]
    np.testing.assert_allclose(e, F / (100.0 + 5.0 * 400.0 / 10.0), rtol=1e-6)
    np.testing.assert_allclose(s["v_s"][-1], 400.0 * e / 10.0, rtol=1e-6)


# --------------------------------------------------------------------------------------------------------
# Articulated arms


def test_gravity_compensation_holds_every_pose_still():
    e = config.load_dict(arms(sim={"duration": 1.0}))
    r = simulate(e)
    for name in ("q_m", "q_s"):
        q = r.signals[name]
        assert np.max(np.abs(q - q[0])) < 1e-9, name
    assert np.max(np.abs(r.signals["x_s"])) < 1e-9
    # the same model without MuJoCo's gravcomp falls: the test above can fail
    model = task_space.build_model(e)
    assert np.all(model.body_gravcomp[1:] == 1.0)
    model.body_gravcomp[:] = 0.0
    data = mujoco.MjData(model)
    for _ in range(200):
        mujoco.mj_step(model, data)
    assert np.max(np.abs(data.qpos)) > 1e-2


def test_pp_brings_the_slave_to_the_operator_point_exactly():
    """At rest J_m^T (f_h + tau_m) = 0 with J_m invertible and J_s^T tau_s = 0 with J_s^T of full column
    rank, so tau_s = K_s (x_m - x_s) = 0, tau_m = 0, f_h = 0: x_s = x_m = x_ref, whatever the arms'
    kinematics (PD operator, no integral: the zero error is the task-space mapping's, not the PID's)."""
    target = [0.03, -0.02, 0.025]
    e = config.load_dict(arms(sim={"duration": 6.0},
                              architecture={"type": "pp", "b_m": 2.0, "k_m": 200.0, "b_s": 20.0, "k_s": 800.0},
                              operator={"type": "pid", "kp": 100.0, "ki": 0.0, "kd": 2.0,
                                        "reference": {"type": "constant", "value": target}}))
    r = simulate(e)
    s = r.signals
    np.testing.assert_allclose(s["x_m"][-1], target, atol=2e-5)
    np.testing.assert_allclose(s["x_s"][-1], target, atol=2e-5)
    assert r.stable
    # while moving, the slave follows (free-motion tracking of the transparent coupling)
    assert r.metrics["position_rmse"] < 2e-3
    assert np.linalg.norm(s["x_s"][0] - target) > 0.03  # it did travel


def test_recorded_joint_torques_are_the_site_jacobian_transpose_of_the_task_forces():
    e = config.load_dict(arms(sim={"duration": 0.5},
                              operator={"type": "pid", "kp": 50.0, "ki": 0.0, "kd": 1.0,
                                        "reference": [{"type": "sine", "amplitude": 0.03, "frequency": 2.0},
                                                      {"type": "constant", "value": 0.01},
                                                      {"type": "sine", "amplitude": 0.02, "frequency": 1.0,
                                                       "phase": 1.5707963267948966}]}))
    r = simulate(e)
    s = r.signals
    model = task_space.build_model(e)
    data = mujoco.MjData(model)
    for side, nq in (("m", 3), ("s", 4)):
        site = model.site(f"{'master' if side == 'm' else 'slave'}/ee").id
        jnt = [j for j in range(model.njnt) if model.joint(j).name.startswith("master/" if side == "m" else "slave/")]
        adr = [model.jnt_qposadr[j] for j in jnt]
        dof = [model.jnt_dofadr[j] for j in jnt]
        for k in (0, 117, 499):
            data.qpos[adr] = s[f"q_{side}"][k]
            mujoco.mj_kinematics(model, data)
            mujoco.mj_comPos(model, data)
            jacp = np.zeros((3, model.nv))
            mujoco.mj_jacSite(model, data, jacp, None, site)
            expected = jacp[:, dof].T @ s[f"tau_{side}_task"][k]
            np.testing.assert_allclose(s[f"tau_{side}"][k], expected, rtol=1e-12, atol=1e-14)
        assert s[f"tau_{side}"].shape == (500, nq)
    assert np.ptp(s["tau_s"]) > 1e-3


def test_a_one_axis_task_gives_column_signals():
    r = simulate(config.load_dict(arms(master={"task": ["z"]}, slave={"task": ["z"]},
                                       operator={"type": "force", "profile": {"type": "constant", "value": 0.1}})))
    assert r.signals["x_m"].shape == (1000, 1) and r.signals["q_s"].shape == (1000, 4)
    assert r.signals["x_m"][-1, 0] > 1e-3  # pushed up
    assert set(r.metrics) >= {"position_rmse_z", "position_rmse", "contact_force_rmse"}


def test_mass_and_damping_override_the_model_only_where_given():
    base = task_space.build_model(config.load_dict(arms()))
    model = task_space.build_model(config.load_dict(arms(master={"mass": 0.7}, slave={"damping": 1.25})))
    bodies_m = [b for b in range(model.nbody) if model.body(b).name.startswith("master/")]
    assert model.body_mass[bodies_m].sum() == pytest.approx(0.7, rel=1e-12)
    ratio = model.body_mass[bodies_m] / base.body_mass[bodies_m]
    np.testing.assert_allclose(ratio, ratio[0], rtol=1e-12)
    np.testing.assert_allclose(model.body_inertia[bodies_m] / base.body_inertia[bodies_m], ratio[0], rtol=1e-12)
    dofs_s = [model.jnt_dofadr[j] for j in range(model.njnt) if model.joint(j).name.startswith("slave/")]
    dofs_m = [model.jnt_dofadr[j] for j in range(model.njnt) if model.joint(j).name.startswith("master/")]
    assert np.all(model.dof_damping[dofs_s] == 1.25)
    np.testing.assert_array_equal(model.dof_damping[dofs_m], base.dof_damping[dofs_m])  # not set: the MJCF's
    np.testing.assert_array_equal(model.jnt_range, base.jnt_range)


# --------------------------------------------------------------------------------------------------------
# Bad input: one line naming the key, before any work


@pytest.mark.parametrize("sections,key", [
    (dict(slave={"task": ["x", "y"]}), "slave.task"),
    (dict(master={"task": "joints"}, slave={"task": "joints"}), "slave.task"),  # 3 joints vs 4
    (dict(master={"task": "joints"}), "slave.task"),
    (dict(master={"model": "no/such/device.xml"}), "master.model"),
    (dict(slave={"end_effector": "tip"}), "slave.end_effector"),
    (dict(master={"task": ["x", "x", "z"]}), "master.task"),
    (dict(sim={"integrator": "rk4"}), "sim.integrator"),
    (dict(environment={"type": "wall"}), "environment.type"),
    (dict(operator={"type": "force", "profile": {"type": "sine", "value": [1.0, 2.0, 3.0]}}), "operator.profile"),
])
def test_device_config_errors_name_the_key(sections, key):
    with pytest.raises(ConfigError) as err:
        e = config.load_dict(arms(**sections))
        simulate(e)
    assert str(err.value).startswith(key), str(err.value)
    assert "\n" not in str(err.value)


def test_a_model_without_joints_and_a_one_sided_model_are_refused(tmp_path):
    bare = tmp_path / "bare.xml"
    bare.write_text('<mujoco><worldbody><body><geom size="0.1"/><site name="ee"/></body></worldbody></mujoco>')
    with pytest.raises(ConfigError, match=r"^master\.model: .*no joints"):
        config.load_dict(arms(master={"model": str(bare)}))
    one = arms()
    del one["slave"]
    with pytest.raises(ConfigError, match=r"^slave\.model: both devices"):
        config.load_dict(one)


@pytest.mark.parametrize("sections,key", [
    (dict(architecture={"type": "mmt"}), "architecture.type"),
    (dict(architecture={"type": "pp", "k_s": [1.0, 2.0]}), "architecture.k_s"),
    (dict(operator={"type": "pid", "reference": {"type": "sine"}}), "operator.reference"),
    (dict(operator={"type": "force", "profile": {"type": "constant", "value": [1.0, 2.0]}}), "operator.profile.value"),
    (dict(sensors={"slave": {"estimator": {"type": "kf"}}}), "sensors.slave.estimator.type"),
])
def test_what_d_axes_cannot_do_is_refused_with_the_config(sections, key):
    with pytest.raises(ConfigError) as err:
        config.load_dict(arms(**sections))  # teleop-mj validate refuses it: no run needed
    assert str(err.value).startswith(key), str(err.value)


def test_per_axis_gains_are_diagonal_matrices():
    """A list gives one gain per axis: axis i of a d = 3 run equals the 1-DoF run with that axis's gain."""
    ks = [40.0, 120.0, 400.0]
    op = {"type": "pid", "kp": 300.0, "ki": 0.0, "kd": 30.0}
    three = simulate(config.load_dict(cartesian(architecture={"type": "pp", "k_s": ks},
                                                operator={**op, "reference": REFS})))
    for i in (0, 2):
        one = simulate(config.load_dict(dict(sim={"duration": 2.0}, environment={"type": "none"},
                                             architecture={"type": "pp", "k_s": ks[i]},
                                             operator={**op, "reference": REFS[i]})))
        np.testing.assert_array_equal(three.signals["x_s"][:, i], one.signals["x_s"])


def test_a_model_path_is_relative_to_the_config_file(tmp_path):
    cfg = tmp_path / "run.yaml"
    (tmp_path / "m.xml").write_text(Path(ARM3).read_text())
    cfg.write_text("architecture: pp\nenvironment: {type: none}\n"
                   "master: {model: m.xml, end_effector: ee}\n"
                   f"slave: {{model: {ARM4}, end_effector: ee}}\n"
                   "operator: {type: force, profile: {type: constant, value: [0, 0, 0]}}\n")
    e = config.load(cfg)
    assert Path(e.master.model) == tmp_path / "m.xml"
    # not found beside the config, nor absolute: the shipped models folder
    e = config.load_dict(arms(master={"model": "teleop/master.xml", "task": "joints"},
                              slave={"model": "teleop/slave.xml", "task": "joints"},
                              operator={"type": "force", "profile": {"type": "constant", "value": 1.0}}))
    r = simulate(e.model_copy(update={"sim": e.sim.model_copy(update={"duration": 0.01})}))
    assert r.signals["q_s"].shape == (10, 1)


# --------------------------------------------------------------------------------------------------------
# Outputs and the other engines


def test_a_run_directory_of_mjcf_devices_holds_task_and_joint_arrays(tmp_path):
    import json
    import subprocess
    import sys

    import yaml

    from teleop_mj.cli.commands.run import run_experiment

    cfg = tmp_path / "arms.yaml"
    data = arms(sim={"duration": 0.3}, operator={"type": "pid", "kp": 100.0, "ki": 0.0, "kd": 2.0,
                                                 "reference": {"type": "constant", "value": [0.01, 0.0, -0.01]}})
    cfg.write_text(yaml.safe_dump(data))
    result, out, _ = run_experiment(cfg, out=tmp_path / "run")
    trace = np.load(out / "trace.npz")
    assert trace["x_m"].shape == (300, 3) and trace["tau_s"].shape == (300, 4) and trace["q_m"].shape == (300, 3)
    np.testing.assert_array_equal(trace["x_s"], result.signals["x_s"])
    metrics = json.loads((out / "metrics.json").read_text())
    assert {"position_rmse", "position_rmse_x", "position_rmse_y", "position_rmse_z"} <= set(metrics)
    again = config.load(out / "config.yaml")  # the resolved config loads again, and is the same run
    assert again.master.model == ARM3 and "mass" not in again.master.model_fields_set
    np.testing.assert_array_equal(simulate(again).signals["q_s"], result.signals["q_s"])
    rerun = Path(sys.executable).with_name("rerun")
    proc = subprocess.run([str(rerun), "rrd", "print", str(out / "recording.rrd")], capture_output=True, text=True)
    assert proc.returncode == 0
    # one multi-scalar entity per (T, d) signal, its lines named per axis (docs/contract.md)
    for entity in ("/plots/position/x_m", "/plots/position/x_s", "/plots/force/f_h", "/plots/actuator/tau_s"):
        assert entity in proc.stdout, entity
    assert "/plots/position/x_m/x" not in proc.stdout and "/plots/actuator/tau_s/j3" not in proc.stdout


def test_mjcf_devices_are_not_worlds_of_one_model_so_sweeps_run_them_one_by_one():
    from teleop_mj.core.worlds import Worlds

    with pytest.raises(ConfigError, match=r"^master\.model: MJCF devices run one by one"):
        Worlds([config.load_dict(arms())] * 2)


def test_noise_and_quantisation_apply_per_axis_from_the_side_s_own_stream():
    """The measured position of axis i is round((x_i + n_i) / q) q, n the master sensor's own seeded
    stream drawn (d, steps) (SeedSequence(seed).spawn(6)[0], position then force)."""
    sigma, q, seed = 1e-3, 2e-4, 7
    e = config.load_dict(cartesian(architecture={"type": "pp"}, sim={"duration": 0.5, "seed": seed},
                                   sensors={"master": {"position_noise": sigma, "position_resolution": q,
                                                       "force_noise": 0.1}},
                                   operator={"type": "pid", "kp": 300.0, "ki": 0.0, "kd": 30.0, "reference": REFS}))
    s = simulate(e).signals
    rng = np.random.default_rng(np.random.SeedSequence(seed).spawn(6)[0])
    noise = rng.normal(0.0, sigma, (3, 500))
    force = rng.normal(0.0, 0.1, (3, 500))
    expected = np.floor((s["x_m"] + noise.T) / q + 0.5) * q
    np.testing.assert_array_equal(s["x_m_meas"], expected)
    np.testing.assert_array_equal(s["f_h_meas"], s["f_h"] + force.T)
    np.testing.assert_array_equal(s["x_s_meas"], s["x_s"])  # the slave's sensors stay ideal
    assert len(np.unique(np.round(np.diff(s["x_m_meas"][:, 2]) / q))) > 2  # quantised steps, several of them


def test_the_hybrid_analysis_refuses_mjcf_devices():
    from teleop_mj.analysis.hybrid import check_experiment

    with pytest.raises(ConfigError, match=r"^master\.model: the hybrid analysis is of the 1-DoF scene"):
        check_experiment(config.load_dict(arms()))


def test_a_sweep_of_mjcf_devices_runs_its_points_one_by_one_and_says_so(tmp_path):
    import yaml

    from teleop_mj.apps.sweep import run_sweep

    cfg = tmp_path / "arms.yaml"
    cfg.write_text(yaml.safe_dump(arms(sim={"duration": 0.2})))
    s = run_sweep(cfg, grid=["architecture.k_s=40,80"], out=tmp_path / "sweep", workers=1, progress=False)
    assert s.engine == "process" and s.note.startswith("lockstep not used: MJCF devices")
    assert s.ran == 2 and s.errors == 0
    one = simulate(config.load_dict(arms(sim={"duration": 0.2}, architecture={"type": "pp", "k_s": 80.0})))
    text = (tmp_path / "sweep" / "results.csv").read_text()
    assert repr(one.metrics["position_rmse_x"]) in text or f"{one.metrics['position_rmse_x']}" in text


def test_transparent_four_channel_on_arms_reaches_the_point_with_a_consistent_nominal_model():
    """The four-channel's model terms use master/slave.mass and .damping as the task-space model. With the
    joints undamped (damping: 0, so the task-space damping is 0 as the model says) and no mass feed-forward
    (gamma 0), at rest tau_s = K_s (x_m - x_s) + f_h = 0 and (1 + C_mf) f_h = K_m (x_m - x_s) give
    x_s = x_m and f_h = 0: the PD operator's point, exactly."""
    target = [0.03, -0.02, 0.025]
    r = simulate(config.load_dict(arms(
        sim={"duration": 6.0}, master={"damping": 0.0}, slave={"damping": 0.0},
        architecture={"type": "four_channel", "b_m": 2.0, "k_m": 200.0, "b_s": 20.0, "k_s": 800.0, "gamma": 0.0},
        operator={"type": "pid", "kp": 100.0, "ki": 0.0, "kd": 2.0,
                  "reference": {"type": "constant", "value": target}})))
    np.testing.assert_allclose(r.signals["x_s"][-1], target, atol=2e-6)
    np.testing.assert_allclose(r.signals["x_m"][-1], target, atol=2e-6)
    assert r.metrics["position_rmse"] < 2e-3
