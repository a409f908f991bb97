"""The wall law as MuJoCo produces it: stiffness, damping, unilateral, and the device parameters."""
from __future__ import annotations

import math

import mujoco
import numpy as np
import pytest

from teleop_mj.core.plant import Plant
from conftest import experiment


def _push(plant: Plant, force: np.ndarray):
    """Apply tau_s = force[k] to the slave; return penetration(k), v_s(k), f_e(k) (force over [k, k+1))."""
    d, ix = plant.data, plant.index
    pos = plant.model.jnt_range[plant.model.joint("x_s").id][1]
    pen, vel, fe = np.empty(len(force)), np.empty(len(force)), np.empty(len(force))
    for k, f in enumerate(force):
        pen[k], vel[k] = d.qpos[ix.qpos_s] - pos, d.qvel[ix.dof_s]
        d.ctrl[ix.tau_s] = f
        plant.step()
        fe[k] = d.sensordata[ix.f_e]
    return pen, vel, fe


@pytest.mark.parametrize("ke", [200.0, 2.0e4])
@pytest.mark.parametrize("integrator", ["implicitfast", "euler", "rk4"])
def test_constant_push_gives_f_over_ke(ke, integrator):
    exp = experiment(environment={"stiffness": ke, "position": 0.0}, sim={"integrator": integrator})
    plant = Plant(exp)
    f = 20.0
    pen, vel, fe = _push(plant, np.full(20000, f))
    assert pen[-1] == pytest.approx(f / ke, rel=5e-3)
    assert fe[-1] == pytest.approx(f, rel=5e-3)


def test_sinusoidal_push_fits_ke_and_be():
    ke, be = 200.0, 10.0
    exp = experiment(environment={"stiffness": ke, "damping": be, "position": 0.0})
    plant = Plant(exp)
    t = np.arange(8000) * exp.sim.dt
    pen, vel, fe = _push(plant, 30.0 + 15.0 * np.sin(2 * np.pi * 2.0 * t))
    sel = slice(2000, None)  # in permanent contact after the transient
    assert np.all(fe[sel] > 0)
    X = np.column_stack([pen[sel], vel[sel]])
    (ke_fit, be_fit), *_ = np.linalg.lstsq(X, fe[sel], rcond=None)
    assert ke_fit == pytest.approx(ke, rel=1e-2)
    assert be_fit == pytest.approx(be, rel=1e-2)


def test_wall_never_pulls():
    """Pull away from the wall fast: the force stays >= 0 and is zero where Ke*pen + Be*v < 0."""
    ke, be = 200.0, 50.0
    exp = experiment(environment={"stiffness": ke, "damping": be, "position": 0.0})
    plant = Plant(exp)
    force = np.concatenate([np.full(3000, 40.0), np.full(3000, -200.0)])
    pen, vel, fe = _push(plant, force)
    assert fe.min() >= 0.0
    kelvin_voigt = ke * pen + be * vel
    pulling = (kelvin_voigt < -1e-6) & (pen > 0)
    assert pulling.any(), "the test must reach the separating phase in which a spring-damper would pull"
    assert np.all(fe[pulling] < 1e-3)
    assert np.all(fe[pen < -1e-9] == 0.0)  # no force out of contact


def test_free_motion_device_obeys_m_and_d():
    """v(t) under a constant force: v = F/D (1 - exp(-D t / M)) (ZOH-exact, so to integrator accuracy)."""
    exp = experiment(environment={"type": "none"}, slave={"mass": 2.0, "damping": 10.0})
    plant = Plant(exp)
    d, ix = plant.data, plant.index
    for _ in range(1000):
        d.ctrl[ix.tau_s] = 5.0
        plant.step()
    t = 1000 * exp.sim.dt
    assert d.qvel[ix.dof_s] == pytest.approx(5.0 / 10.0 * (1 - math.exp(-10.0 * t / 2.0)), rel=1e-3)
    assert d.sensordata[ix.f_e] == 0.0


def test_config_overrides_mjcf():
    exp = experiment(master={"mass": 0.7, "damping": 3.0}, slave={"mass": 4.0, "damping": 1.0},
                     environment={"position": 0.3})
    m = Plant(exp).model
    assert m.body("master").mass[0] == 0.7 and m.body("slave").mass[0] == 4.0
    assert m.dof_damping[m.joint("x_m").dofadr[0]] == 3.0
    assert m.dof_damping[m.joint("x_s").dofadr[0]] == 1.0
    assert m.jnt_range[m.joint("x_s").id][1] == 0.3
    w = m.dof_invweight0[m.joint("x_s").dofadr[0]]
    assert w == pytest.approx(1 / 4.0)
    assert m.jnt_solref[m.joint("x_s").id] == pytest.approx([-200.0 * w, -10.0 * w])
    assert m.opt.timestep == exp.sim.dt
    assert m.opt.integrator == mujoco.mjtIntegrator.mjINT_IMPLICITFAST


@pytest.mark.parametrize("integrator", ["implicitfast", "implicit", "euler", "rk4"])
@pytest.mark.parametrize("substeps", [1, 3])
def test_the_constraint_force_is_the_wall_sensor_bit_for_bit(integrator, substeps):
    """The engine reads the 1-DoF f_e as -qfrc_constraint of the slave dof (core.loop.reads_constraint_force):
    on and off the wall, loading and unloading, it is the jointlimitfrc sensor's value exactly, except under
    RK4, whose later stages overwrite qfrc_constraint (there the engine reads the sensor)."""
    from teleop_mj.core.loop import reads_constraint_force, scene_wiring

    exp = experiment(environment={"stiffness": 2000.0, "damping": 30.0, "position": 0.0},
                     sim={"integrator": integrator, "substeps": substeps})
    plant = Plant(exp)
    d, ix = plant.data, plant.index
    index = np.array([[ix.qpos_m, ix.qpos_s, ix.dof_m, ix.dof_s, ix.tau_m, ix.tau_s, ix.f_h, ix.f_e]])
    wiring = scene_wiring(plant.model, d, index)
    via_constraint, differ, active = reads_constraint_force(plant.model), 0, 0
    for k in range(3000):
        d.ctrl[ix.tau_s] = 20.0 * math.sin(0.01 * k) + 5.0  # in and out of the wall
        plant.step()
        sensor = d.sensordata[ix.f_e]
        engine = wiring.fe_gain[0, 0] * wiring.fsrc[wiring.index[0, 7, 0]]
        assert engine == sensor, (k, engine, sensor)
        active += sensor != 0.0
        differ += -d.qfrc_constraint[ix.dof_s] != sensor
    assert 500 < active < 2500  # both sides of the wall were visited
    assert via_constraint == (integrator != "rk4")
    assert (differ == 0) == via_constraint  # RK4 would have read the wrong force
