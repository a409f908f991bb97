"""Articulated devices from MJCF: one MuJoCo model of both devices, their task space, and how the engine
reads and drives it.

The master's and the slave's MJCF (``master.model``, ``slave.model``) are attached into one ``MjSpec``
under the prefixes ``master/`` and ``slave/`` (:func:`build_spec`), each at its own base frame (the
world origin: task coordinates are each device's own). Per device:

* **Task actuators** (docs/design.md, "Axes"): one motor actuator per task axis. For a position task
  (``task: [x, y, z]`` or a subset) a *site transmission* on the end-effector site with ``refsite`` the
  world-fixed site ``origin`` at the end effector's initial position (so x = 0 at t = 0, as the 1-DoF
  devices start at 0, and ``workspace`` bounds the displacement) and ``gear`` the unit world axis: MuJoCo
  then gives the task coordinate x_i = e_i . (p_site - p_origin) as ``actuator_length`` and its rate as
  ``actuator_velocity``, and maps the task force f_i to the joints by the site Jacobian,
  tau = J_i^T f_i (MuJoCo's ``actuator_moment``), exactly. ``task: joints``: one joint actuator per
  joint (gear 1: length = q, velocity = qdot). ``tau_<axis>`` carry the coupling's force; the master's
  ``f_h_<axis>`` carry the operator's, on the same transmission.
* **Gravity compensation**: every body of both devices has ``gravcomp = 1`` when the combined model has
  gravity (the slave MJCF's ``<option gravity>``): MuJoCo applies the force cancelling each body's weight at
  its centre of mass as a passive force (``qfrc_gravcomp``), exactly, every step; it is not an actuator
  force, so ``tau_m``/``tau_s`` never include it.
* **Joint damping and limits** are the MJCF's; ``master.mass`` / ``master.damping`` (and the slave's)
  override them only where the config sets them (pydantic's ``model_fields_set``): mass scales every
  body's mass and inertia by one factor so the device's total mass is the value; damping sets every joint's.
* Only the slave can touch anything: the master's geoms never collide (contype = conaffinity = 0).

The combined model's options are the slave MJCF's (gravity, solver), with the config's time step,
integrator (not rk4: the engine splits the step into ``mj_step1``/``mj_step2``) and no auto-reset.
The environment is added by :func:`add_environment`, the one place the geometric contact connects.
"""
from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from teleop_mj.config import Experiment
from teleop_mj.config.schema import GEOMETRIC_ENVIRONMENTS
from teleop_mj.config.task import AXES, TIP, device_info, load_spec, task_axes
from teleop_mj.core import contact
from teleop_mj.core.plant import _INTEGRATORS, can_collide
from teleop_mj.errors import ConfigError

__all__ = ["PREFIX", "ORIGIN", "Wiring", "TaskPlant", "build_spec", "build_model", "add_environment",
           "wiring_of"]

#: The name prefix of each device in the combined model.
PREFIX = {"master": "master/", "slave": "slave/"}
#: The world-fixed site at each device's base that the task actuators measure from.
ORIGIN = "origin"


@dataclass(frozen=True)
class Wiring:
    """Where the engine reads and writes a model's devices (:func:`teleop_mj.core.engine.run_block`).

    Attributes:
        index: (W, 8, d) int64, per world, field (:data:`~teleop_mj.core.engine.INDEX_FIELDS`) and axis: the
            address of x in ``xsrc``, v in ``vsrc``, the ctrl of tau_m, tau_s, f_h, the sensordata of f_e
            (-1: none, f_e = 0).
        fe_gain: (W, d) float64, f_e_i = fe_gain * sensordata[address].
        xsrc, vsrc: the MjData arrays x and v are read from (``qpos``/``qvel`` of the 1-DoF scene,
            ``actuator_length``/``actuator_velocity`` of the task actuators).
        fsrc: the MjData array f_e is read from: ``sensordata`` (the environment's force sensor of
            articulated devices), ``qfrc_constraint`` (the 1-DoF wall: minus the slave dof's constraint force,
            exactly the ``jointlimitfrc`` sensor's value, without MuJoCo's per-sensor scan of every
            constraint row, which over N worlds of one model is O(N^2)).
        split: 1: the engine calls mj_step1 before the laws and mj_step2 after (articulated devices).
        vector: the task signals are (T, d) arrays (articulated devices, whatever d), not (T,).
        qadr: (W, nq_m + nq_s) qpos addresses of the joints recorded as q_m, q_s; dof_row: (nv,) the row of
            each dof's torque in the joint table (after the nq rows), -1 for none.
        joints_m, joints_s: the devices' joint names (the columns of q_m/tau_m, q_s/tau_s).
    """

    index: np.ndarray
    fe_gain: np.ndarray
    xsrc: np.ndarray
    vsrc: np.ndarray
    fsrc: np.ndarray
    split: int
    vector: bool
    qadr: np.ndarray
    dof_row: np.ndarray
    joints_m: tuple[str, ...] = ()
    joints_s: tuple[str, ...] = ()


def _task_actuators(spec: mujoco.MjSpec, dev, side: str, info) -> list[str]:
    """Add the side's task actuators (see the module docstring) to its own spec; their names, tau first."""
    names = []
    roles = ("tau", "f_h") if side == "master" else ("tau",)
    axes = info.joints if dev.task == "joints" else dev.task
    for role in roles:
        for i, axis in enumerate(axes):
            name = f"{role}_{axis}"
            act = spec.add_actuator(name=name)
            if dev.task == "joints":
                act.trntype = mujoco.mjtTrn.mjTRN_JOINT
                act.target = axis
                act.gear = [1.0, 0, 0, 0, 0, 0]
            else:
                act.trntype = mujoco.mjtTrn.mjTRN_SITE
                act.target = dev.end_effector
                act.refsite = ORIGIN
                gear = [0.0] * 6
                gear[AXES[axis]] = 1.0
                act.gear = gear
            act.ctrllimited = mujoco.mjtLimited.mjLIMITED_FALSE
            act.forcelimited = mujoco.mjtLimited.mjLIMITED_FALSE
            names.append(name)
    return names


def _device_spec(e: Experiment, side: str, *, gravity: bool) -> tuple[mujoco.MjSpec, list[str]]:
    """One device's spec with the config's overrides, gravity compensation (``gravity``: the combined model
    has gravity) and task actuators."""
    dev = getattr(e, side)
    spec, info = load_spec(dev.model, end_effector=None if dev.task == "joints" else dev.end_effector,
                           key=f"{side}.model")
    bodies = [b for b in spec.bodies if b.name != "world"]
    if "mass" in dev.model_fields_set:
        compiled = spec.compile()  # the masses MuJoCo infers (from geoms where not explicit); sets body.id
        mass, inertia = compiled.body_mass, compiled.body_inertia
        ipos, iquat = compiled.body_ipos, compiled.body_iquat
        total = float(mass[1:].sum())
        if total <= 0:
            raise ConfigError(f"{side}.mass: the model's bodies have no mass to scale")
        scale = dev.mass / total
        for body in bodies:
            i = body.id
            body.explicitinertial = True
            body.mass = mass[i] * scale
            # the compiled principal inertia and its frame replace a file's fullinertia (MuJoCo refuses both)
            body.fullinertia = [float("nan")] * 6
            body.inertia = inertia[i] * scale
            body.ipos = ipos[i]
            body.iquat = iquat[i]
    if "damping" in dev.model_fields_set:
        for j in spec.joints:
            j.damping = [dev.damping, 0.0, 0.0]
    if gravity:
        for body in bodies:
            body.gravcomp = 1.0
    if side == "master":  # the operator's device touches nothing
        for g in spec.geoms:
            g.contype = 0
            g.conaffinity = 0
    origin = [0.0, 0.0, 0.0]
    if dev.task != "joints":  # task coordinates from the end effector's initial position (x = 0 at t = 0)
        model = spec.compile()
        data = mujoco.MjData(model)
        mujoco.mj_kinematics(model, data)
        origin = data.site(dev.end_effector).xpos.tolist()
    spec.worldbody.add_site(name=ORIGIN, pos=origin)
    return spec, _task_actuators(spec, dev, side, info)


def add_environment(spec: mujoco.MjSpec, experiment: Experiment, *, slave_prefix: str) -> None:
    """Add the remote environment to the combined spec: the one place the geometric contact connects.

    ``environment.type`` plane/box: :func:`teleop_mj.core.contact.add_environment` adds the static geom (in
    the world frame, which is the slave's base frame: the slave is attached at the world origin), its
    contact pair with the slave's ``ee_tip`` (named ``slave/ee_tip`` once attached) and the pair's contact
    force sensor ``f_e``, whose sensordata the engine reads through :func:`wiring_of`. The pair's solref is
    set on the compiled model (:func:`build_model`, :func:`teleop_mj.core.contact.set_contact`).
    ``none``: free motion, nothing to add.
    """
    env = experiment.environment
    if env.type in GEOMETRIC_ENVIRONMENTS:
        contact.add_environment(spec, env, tip=f"{slave_prefix}{TIP}")
    elif env.type != "none":  # unreachable: the config refuses the 1-DoF types with MJCF devices
        raise ConfigError(f"environment.type: {env.type} is not available with MJCF devices")


def build_spec(e: Experiment) -> mujoco.MjSpec:
    """The combined spec of both devices and the environment, not compiled (see the module docstring)."""
    gravity = any(g != 0.0 for g in device_info(e.slave.model, key="slave.model").gravity)
    spec_m, _ = _device_spec(e, "master", gravity=gravity)
    spec_s, _ = _device_spec(e, "slave", gravity=gravity)
    parent = mujoco.MjSpec()
    parent.option.timestep = e.sim.dt / e.sim.substeps  # equal before attaching: no option conflict
    parent.option.integrator = _INTEGRATORS[e.sim.integrator]
    for name in ("gravity", "wind", "magnetic", "density", "viscosity", "impratio", "tolerance", "ls_tolerance",
                 "iterations", "ls_iterations", "cone", "jacobian", "solver", "disableflags", "enableflags"):
        value = getattr(spec_s.option, name)
        setattr(parent.option, name, value)
        setattr(spec_m.option, name, value)  # equal options: attach reports no conflict
    for child in (spec_m, spec_s):
        child.option.timestep = e.sim.dt / e.sim.substeps
        child.option.integrator = parent.option.integrator  # the config's, set below; equal: no conflict
    parent.attach(spec_m, prefix=PREFIX["master"], frame=parent.worldbody.add_frame())
    parent.attach(spec_s, prefix=PREFIX["slave"], frame=parent.worldbody.add_frame())
    parent.option.timestep = e.sim.dt / e.sim.substeps
    parent.option.integrator = _INTEGRATORS[e.sim.integrator]
    # A diverging run is a result: keep the non-finite state for the bound check (as the 1-DoF scene).
    parent.option.disableflags |= mujoco.mjtDisableBit.mjDSBL_AUTORESET
    add_environment(parent, e, slave_prefix=PREFIX["slave"])
    return parent


def build_model(e: Experiment) -> mujoco.MjModel:
    """Compile :func:`build_spec`; contact detection off when nothing can collide (as the 1-DoF scene)."""
    spec = build_spec(e)
    try:
        model = spec.compile()
    except ValueError as exc:
        first = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        raise ConfigError(f"master.model: MuJoCo cannot compile the devices ({first})") from None
    if not can_collide(model):
        model.opt.disableflags |= mujoco.mjtDisableBit.mjDSBL_CONTACT
    if e.environment.type in GEOMETRIC_ENVIRONMENTS:
        # The contact's solref divides by MuJoCo's inverse weight at qpos0 (body_invweight0), which the
        # compiler computed for the masses of the spec (the config's mass override included); mj_setConst
        # recomputes it for the compiled model as it is, so a later change of the model's masses would be
        # caught here too (docs/devices.md, "The contact force").
        mujoco.mj_setConst(model, mujoco.MjData(model))
        contact.set_contact(model, e.environment)
    return model


def _joints(model: mujoco.MjModel, prefix: str) -> list[int]:
    return [j for j in range(model.njnt) if model.joint(j).name.startswith(prefix)]


def wiring_of(model: mujoco.MjModel, data: mujoco.MjData, e: Experiment) -> Wiring:
    """The engine's addresses of the experiment's devices in the compiled ``model`` (world 0 of one)."""
    d = task_axes(e)
    axes = {}
    for side in ("master", "slave"):
        dev = getattr(e, side)
        names = device_info(dev.model, key=f"{side}.model").joints if dev.task == "joints" else dev.task
        axes[side] = [f"{PREFIX[side]}{{}}_{a}" for a in names]
    index = np.empty((1, 8, d), dtype=np.int64)
    for i in range(d):
        am = model.actuator(axes["master"][i].format("tau")).id
        a_s = model.actuator(axes["slave"][i].format("tau")).id
        index[0, :, i] = (am, a_s, am, a_s, am, a_s, model.actuator(axes["master"][i].format("f_h")).id, -1)
    fe_gain = np.ones((1, d))
    sid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SENSOR, f"{PREFIX['slave']}f_e")
    if sid < 0:
        sid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SENSOR, "f_e")
    if sid >= 0:  # the environment's force sensor (world frame, 3 values): the task axes' components
        adr = int(model.sensor_adr[sid])
        for i, a in enumerate(e.slave.task if e.slave.task != "joints" else ()):
            index[0, 7, i] = adr + AXES[a]
    jm, js = _joints(model, PREFIX["master"]), _joints(model, PREFIX["slave"])
    qadr = np.array([[model.jnt_qposadr[j] for j in jm + js]], dtype=np.int64)
    nq = qadr.shape[1]
    dof_row = np.full(model.nv, -1, dtype=np.int64)
    for r, j in enumerate(jm + js):
        dof_row[model.jnt_dofadr[j]] = nq + r
    return Wiring(index=index, fe_gain=fe_gain, xsrc=data.actuator_length, vsrc=data.actuator_velocity,
                  fsrc=data.sensordata, split=1,
                  vector=True, qadr=qadr, dof_row=dof_row,
                  joints_m=tuple(model.joint(j).name[len(PREFIX["master"]):] for j in jm),
                  joints_s=tuple(model.joint(j).name[len(PREFIX["slave"]):] for j in js))


class TaskPlant:
    """The articulated plant: the combined model, its data (state at t = 0, after ``mj_forward``) and the
    engine's :class:`Wiring`; the counterpart of :class:`teleop_mj.core.plant.Plant`."""

    def __init__(self, experiment: Experiment) -> None:
        self.model = build_model(experiment)
        self.data = mujoco.MjData(self.model)
        self.nstep = experiment.sim.substeps
        mujoco.mj_forward(self.model, self.data)  # task positions, moments and sensors valid at t = 0
        self.wiring = wiring_of(self.model, self.data, experiment)

    def bad_qacc(self) -> bool:
        """True if MuJoCo flagged a non-finite or huge acceleration (auto-reset is off: the state keeps it)."""
        return bool(self.data.warning[mujoco.mjtWarning.mjWARN_BADQACC].number)
