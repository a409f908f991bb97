"""The per-axis hybrid analysis of MJCF devices (issue 16, item 7): a decoupled task space is d 1-DoF
two-ports with each axis's effective mass and damping; a coupled one is refused before any output.

Fixtures: ``tests/models/cartesian3_*.xml`` (three independent slides, each the 1-DoF scene's device) and
the shipped ``phantom3`` / ``panda7`` (their task-space inertias are not diagonal).
"""
from __future__ import annotations

import json
from pathlib import Path

import mujoco
import numpy as np
import pytest
import yaml

from teleop_mj import config
from teleop_mj.analysis import hybrid, task_hybrid
from teleop_mj.core import task_space
from teleop_mj.errors import ConfigError

MODELS = Path(__file__).parent / "models"
CART_M, CART_S = str(MODELS / "cartesian3_master.xml"), str(MODELS / "cartesian3_slave.xml")
FREQ = hybrid.frequency_grid(fmin=0.05, fmax=100.0, points=60)


def cartesian(**sections) -> dict:
    d = dict(sim={"duration": 1.0}, environment={"type": "none"}, architecture={"type": "pp"},
             master={"model": CART_M, "task": "joints"}, slave={"model": CART_S, "task": "joints"},
             operator={"type": "force", "profile": {"type": "constant", "value": [0.0, 0.0, 0.0]}})
    for key, value in sections.items():
        d[key] = {**d.get(key, {}), **value} if isinstance(value, dict) else value
    return d


def one_dof(master: tuple[float, float], slave: tuple[float, float], **sections) -> config.Experiment:
    d = dict(sim={"duration": 1.0}, environment={"type": "none"}, architecture={"type": "pp"},
             master={"mass": master[0], "damping": master[1]}, slave={"mass": slave[0], "damping": slave[1]})
    d.update(sections)
    return config.load_dict(d)


def assert_same_two_port(a: hybrid.HybridAnalysis, b: hybrid.HybridAnalysis) -> None:
    np.testing.assert_allclose(a.lawrence, b.lawrence, rtol=1e-12, atol=1e-300)
    np.testing.assert_allclose(a.llewellyn.eta, b.llewellyn.eta, rtol=1e-10)
    assert a.llewellyn.absolutely_stable == b.llewellyn.absolutely_stable


@pytest.mark.parametrize("domain", ["continuous", "discrete"])
def test_each_axis_of_a_decoupled_cartesian_device_is_the_1dof_hybrid_of_its_mass_and_damping(domain):
    """Master scaled to 3 kg over its three bodies (1 kg per axis), slave damping 7 N s/m, per-axis slave
    stiffness, delay 6: axis i equals the 1-DoF analysis of (1 kg, 5 N s/m) / (2 kg, 7 N s/m) with k_s[i]."""
    k_s = [250.0, 400.0, 900.0]
    e = config.load_dict(cartesian(master={"mass": 3.0}, slave={"damping": 7.0}, channel={"delay": 6},
                                   architecture={"type": "pp", "k_s": k_s}))
    res = task_hybrid.analyze_axes(e, FREQ, domain=domain)
    assert res.axes == ("q0", "q1", "q2") and res.coupling == 0.0
    np.testing.assert_allclose(res.master.mass, np.eye(3) * 1.0, rtol=1e-12)
    np.testing.assert_allclose(res.slave.damping, np.eye(3) * 7.0, rtol=1e-12)
    for i, k in enumerate(k_s):
        ref = hybrid.analyze_experiment(one_dof((1.0, 5.0), (2.0, 7.0), channel={"delay": 6},
                                                architecture={"type": "pp", "k_s": k}), FREQ, domain=domain)
        assert_same_two_port(res.results[i], ref)
    assert not np.allclose(res.results[0].lawrence, res.results[2].lawrence)  # the axes differ: k_s is theirs


def test_the_task_space_inertia_is_mujocos_response_to_a_task_force():
    """Lambda^-1 = J M^-1 J^T against MuJoCo's forward dynamics: a task force f applied as J^T f changes
    the site's acceleration by J qacc (the bias of a zero-force call subtracted), on the shipped phantom3
    (whose task axes are coupled at its initial pose)."""
    e = config.load_dict(dict(sim={"duration": 1.0}, environment={"type": "none"}, architecture={"type": "pp"},
                              master={"model": "devices/phantom3.xml", "end_effector": "ee"},
                              slave={"model": "devices/panda7.xml", "end_effector": "ee"},
                              operator={"type": "force", "profile": {"type": "constant", "value": [0.0, 0.0, 0.0]}}))
    model = task_space.build_model(e)
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    imp = task_hybrid.task_impedance(model, data, e, "master")
    dofs = [model.jnt_dofadr[j] for j in range(model.njnt) if model.joint(j).name.startswith("master/")]
    jacp = np.zeros((3, model.nv))
    mujoco.mj_jacSite(model, data, jacp, None, model.site("master/ee").id)
    base = data.qacc.copy()
    mobility = np.empty((3, 3))
    for i in range(3):
        data.qfrc_applied[:] = 0.0
        data.qfrc_applied[dofs] = jacp[i, dofs]  # J^T e_i
        mujoco.mj_forward(model, data)
        mobility[:, i] = jacp @ (data.qacc - base)
    np.testing.assert_allclose(np.linalg.inv(imp.mass), mobility, rtol=1e-9, atol=1e-12)
    r, where = task_hybrid.coupling(imp.mass)
    assert r > 1e-3 and where is not None  # this arm's axes are coupled


def test_a_coupled_task_space_is_refused_in_one_line_and_nothing_is_written(tmp_path: Path, capsys):
    from teleop_mj.cli import main

    cfg = tmp_path / "arms.yaml"
    cfg.write_text(yaml.safe_dump(dict(
        architecture={"type": "pp"}, sim={"duration": 1.0}, environment={"type": "none"},
        master={"model": "devices/phantom3.xml", "end_effector": "ee"},
        slave={"model": "devices/panda7.xml", "end_effector": "ee"},
        operator={"type": "force", "profile": {"type": "constant", "value": [0.0, 0.0, 0.0]}})))
    assert main(["hybrid", str(cfg), "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "coupled axes" in err and err.startswith("teleop-mj: error: master.task"), err
    assert not (tmp_path / "out").exists()


def test_the_cli_writes_one_document_per_axis_and_refuses_identify(tmp_path: Path, capsys):
    from teleop_mj.cli import main

    cfg = tmp_path / "cart.yaml"
    cfg.write_text(yaml.safe_dump(cartesian(channel={"delay": 3})))
    out = tmp_path / "out"
    assert main(["hybrid", str(cfg), "--out", str(out), "--points", "20", "--quiet"]) == 0
    doc = json.loads((out / "hybrid.json").read_text())
    assert sorted(doc["axes"]) == ["q0", "q1", "q2"] and len(doc["frequency_hz"]) == 20
    assert doc["task_space"]["master"]["mass"] == [[0.5, 0.0, 0.0], [0.0, 0.5, 0.0], [0.0, 0.0, 0.5]]
    assert sorted(p.name for p in out.iterdir()) == ["hybrid.json", "hybrid_q0.png", "hybrid_q1.png", "hybrid_q2.png"]
    ref = hybrid.analyze_experiment(one_dof((0.5, 5.0), (2.0, 10.0), channel={"delay": 3}),
                                    np.array(doc["frequency_hz"]))
    np.testing.assert_allclose(doc["axes"]["q1"]["lawrence"]["h12"]["re"], ref.lawrence[:, 0, 1].real, rtol=1e-12)
    assert main(["hybrid", str(cfg), "--out", str(tmp_path / "id"), "--identify"]) == 2
    assert "--identify" in capsys.readouterr().err and not (tmp_path / "id").exists()


def test_the_1dof_check_still_refuses_mjcf_devices_unless_asked():
    e = config.load_dict(cartesian())
    with pytest.raises(ConfigError, match=r"^master\.model: the hybrid analysis is of the 1-DoF scene"):
        hybrid.analyze_experiment(e, FREQ)
    hybrid.check_experiment(e, mjcf=True)  # the per-axis path's checks of architecture and channel pass
    with pytest.raises(ConfigError, match=r"^architecture\.type"):
        scattering = cartesian(architecture={"type": "scattering_pf"}, channel={"delay": 2})
        task_hybrid.analyze_axes(config.load_dict(scattering), FREQ)


def test_a_task_the_device_cannot_move_in_is_refused_as_singular():
    """The planar 2-DoF arms in a 3-D task: the site cannot move along z (a zero Jacobian row), so
    J M^-1 J^T is singular and there is no task-space inertia to analyse."""
    e = config.load_dict(dict(
        sim={"duration": 1.0}, architecture={"type": "pp"}, environment={"type": "none"},
        master={"model": "devices/planar2_master.xml", "end_effector": "ee", "task": ["x", "y", "z"]},
        slave={"model": "devices/planar2_slave.xml", "end_effector": "ee", "task": ["x", "y", "z"]},
        operator={"type": "force", "profile": {"type": "constant", "value": [0.0, 0.0, 0.0]}}))
    with pytest.raises(ConfigError, match=r"^master\.task: the task Jacobian is singular at the initial pose"):
        task_hybrid.analyze_axes(e, FREQ)


@pytest.mark.parametrize("off,decoupled", [(0.0, True), (0.99e-6, True), (1.01e-6, False), (1e-2, False)])
def test_the_criterion_flips_at_its_tolerance(off, decoupled):
    """|A_01| / sqrt(A_00 A_11) against DECOUPLED_TOL: the 1 kg and 4 kg axes with an off-diagonal of
    off * 2 kg are decoupled just below the tolerance and coupled just above it."""
    a = np.array([[1.0, 2.0 * off, 0.0], [2.0 * off, 4.0, 0.0], [0.0, 0.0, 9.0]])
    r, where = task_hybrid.coupling(a)
    assert r == pytest.approx(off, rel=1e-12)
    assert (r <= task_hybrid.DECOUPLED_TOL) == decoupled
    assert where == ((0, 1) if off else None)


GANTRY_M, GANTRY_S = str(MODELS / "gantry3_master.xml"), str(MODELS / "gantry3_slave.xml")
#: The gantries' task-space masses and dampings per axis x, y, z (tests/models/gantry3_*.xml).
GANTRY = {"master": ((0.9, 3.0), (0.6, 4.0), (0.3, 5.0)), "slave": ((2.0, 10.0), (1.0, 12.0), (0.5, 14.0))}


def gantry_on_plane(normal, **sections) -> dict:
    d = dict(sim={"duration": 1.0}, architecture={"type": "pp"}, channel={"delay": 5},
             environment={"type": "plane", "position": [0.0, 0.0, 0.24], "normal": normal,
                          "stiffness": 3000.0, "damping": 25.0},
             master={"model": GANTRY_M, "end_effector": "ee"}, slave={"model": GANTRY_S, "end_effector": "ee"},
             operator={"type": "force", "profile": {"type": "constant", "value": [0.0, 0.0, 0.0]}})
    for key, value in sections.items():
        d[key] = {**d.get(key, {}), **value}
    return d


@pytest.mark.parametrize("domain", ["continuous", "discrete"])
@pytest.mark.parametrize("normal,axis", [([0.0, 0.0, 1.0], 2), ([0.0, 0.0, -1.0], 2), ([1.0, 0.0, 0.0], 0),
                                         ([0.0, -1.0, 0.0], 1)])
def test_an_axis_aligned_plane_is_the_1dof_wall_on_its_axis_and_free_motion_on_the_others(normal, axis, domain):
    """A frictionless plane whose normal is task axis i (either sign: f_e_i = Ke dx_i + Be v_i both ways) on
    the decoupled gantries: axis i is the 1-DoF analysis of a wall of the same Ke, Be with that axis's
    masses and dampings, the other axes the 1-DoF free-motion analysis of theirs (Z_t there is Z_e's
    absence: no environment), per-axis gains k_s included."""
    k_s = [250.0, 400.0, 900.0]
    e = config.load_dict(gantry_on_plane(normal, architecture={"k_s": k_s}))
    res = task_hybrid.analyze_axes(e, FREQ, domain=domain)
    assert res.axes == ("x", "y", "z") and res.coupling == 0.0
    np.testing.assert_allclose(res.slave.mass, np.diag([2.0, 1.0, 0.5]), rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(res.master.damping, np.diag([3.0, 4.0, 5.0]), rtol=1e-12, atol=1e-15)
    for i in range(3):
        wall = {"type": "wall", "position": 0.0, "stiffness": 3000.0, "damping": 25.0} if i == axis else \
            {"type": "none"}
        ref = hybrid.analyze_experiment(one_dof(GANTRY["master"][i], GANTRY["slave"][i], channel={"delay": 5},
                                                architecture={"type": "pp", "k_s": k_s[i]}, environment=wall),
                                        FREQ, domain=domain)
        assert_same_two_port(res.results[i], ref)
        assert (res.results[i].ze is None) == (i != axis)
        if i == axis:
            np.testing.assert_allclose(res.results[i].ze, ref.ze, rtol=1e-12)
            np.testing.assert_allclose(res.results[i].zt, ref.zt, rtol=1e-10)
            # Z_e = Be + Ke / (j w) in continuous time, the closed form
            if domain == "continuous":
                w = 2 * np.pi * FREQ
                np.testing.assert_allclose(res.results[i].ze, 25.0 + 3000.0 / (1j * w), rtol=1e-12)


@pytest.mark.parametrize("env,match", [
    ({"normal": [0.0, 0.6, 0.8]}, r"^environment\.type: plane"),
    ({"friction": 0.5}, r"^environment\.type: plane"),
])
def test_an_oblique_or_rough_plane_is_refused_on_the_decoupled_gantries(env, match):
    """The same decoupled devices: a plane whose normal is not a task axis, or with friction, couples the
    axes through the contact, and the per-axis analysis refuses it in one line."""
    e = config.load_dict(gantry_on_plane([0.0, 0.0, 1.0], environment=env))
    with pytest.raises(ConfigError, match=match):
        task_hybrid.analyze_axes(e, FREQ)
