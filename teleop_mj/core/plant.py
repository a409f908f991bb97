"""The physical plant: master, slave and wall as one MuJoCo model, configured from the experiment.

Plants (docs/algorithms.md §0)::

    M_m dv_m/dt + D_m v_m = f_h + tau_m          M_s dv_s/dt + D_s v_s = tau_s - f_e

``f_e`` is MuJoCo's joint-limit force at the wall. With MuJoCo's negative ``solref`` (direct stiffness and
damping, in acceleration units) and a tiny constant impedance, ``solref = (-Ke * w, -Be * w)`` with
``w = dof_invweight0`` (1 / M_s for a prismatic joint) gives a force of ``Ke * penetration + Be * v_s``
(clamped >= 0) to about 0.01 % for every integrator and solver.

Contact detection is switched off (``mjDSBL_CONTACT``) when no pair of geoms can ever touch
(:func:`can_collide`): the scene's geoms are visual only (``contype = conaffinity = 0``) and the wall is a
joint limit, not a contact, so the trace is bit-identical and each ``mj_step`` skips the collision pass.
"""
from __future__ import annotations

import functools
from dataclasses import dataclass
from pathlib import Path

import mujoco
import numpy as np

from teleop_mj.config import Experiment
from teleop_mj.errors import ConfigError
from teleop_mj.config.shipped import models_dir

__all__ = ["MODELS_DIR", "SCENE", "WALL_SOLIMP", "Plant", "build_model", "scene_spec", "set_wall", "can_collide"]

#: The MJCF models: the checkout's ``models/`` or the installed package's (:mod:`teleop_mj.config.shipped`).
MODELS_DIR = models_dir()
SCENE = MODELS_DIR / "teleop" / "scene.xml"

#: Constant, tiny impedance: the constraint then follows solref's stiffness and damping exactly.
WALL_SOLIMP = (1e-4, 1e-4, 1e-3, 0.5, 2.0)

_INTEGRATORS = {
    "euler": mujoco.mjtIntegrator.mjINT_EULER,
    "implicitfast": mujoco.mjtIntegrator.mjINT_IMPLICITFAST,
    "implicit": mujoco.mjtIntegrator.mjINT_IMPLICIT,
    "rk4": mujoco.mjtIntegrator.mjINT_RK4,
}


def can_collide(model: mujoco.MjModel) -> bool:
    """True if the model could ever produce a contact.

    That is: an explicit ``<contact><pair>``, a flex, or two geoms on different bodies whose bitmasks pass
    MuJoCo's filter (``contype_i & conaffinity_j`` or ``contype_j & conaffinity_i`` nonzero). Conservative:
    ``<exclude>`` pairs and the parent-child filter are ignored, so it may say True where MuJoCo would
    find no contact, never the reverse.
    """
    if model.npair or model.nflex:
        return True
    ct = model.geom_contype.astype(np.int64)
    ca = model.geom_conaffinity.astype(np.int64)
    body = model.geom_bodyid
    match = ((ct[:, None] & ca[None, :]) | (ct[None, :] & ca[:, None])) != 0
    return bool(np.any(match & (body[:, None] != body[None, :])))


@functools.lru_cache(maxsize=8)
def _template(scene: str, visual: bool) -> mujoco.MjSpec:
    """The scene parsed once per process (a copy costs 0.01 ms, parsing the XML 0.3 ms); never edited:
    :func:`scene_spec` edits a copy. ``visual=False``: only what MuJoCo integrates, for the worlds of one
    model (:mod:`teleop_mj.core.worlds`): every geom (visual only, ``contype = conaffinity = 0``; the
    bodies' inertia is explicit), site, light and the wall's static body go. MuJoCo would otherwise place
    them in space at every step (measured: 0.07 of 0.39 us per world-step in free motion over 1000
    worlds); the trajectories are the same bit for bit (``tests/test_worlds.py``). Pictures and recordings
    are made from the single run's scene (:mod:`teleop_mj.output.scene`), never from such a model."""
    spec = mujoco.MjSpec.from_file(scene)
    if not visual:
        for kind in (spec.geoms, spec.sites, spec.lights):
            for item in list(kind):
                spec.delete(item)
        spec.delete(spec.body("wall"))
    return spec


def scene_spec(experiment: Experiment, *, scene: Path | str = SCENE, visual: bool = True) -> mujoco.MjSpec:
    """The scene with the experiment's masses, damping and wall (joint range and body), not compiled: the
    one place a config becomes a device model (a single run's model, and each world of
    :mod:`teleop_mj.core.worlds`, ``visual=False``: see :func:`_template`). The wall's solref is set on the
    compiled model (:func:`build_model`)."""
    spec = _template(str(scene), visual).copy()
    for name, dev in (("master", experiment.master), ("slave", experiment.slave)):
        body = spec.body(name)
        body.explicitinertial = True
        body.mass = dev.mass
        spec.joint(f"x_{name[0]}").damping = [dev.damping, 0.0, 0.0]
    op = experiment.operator
    if op.type == "arm":
        # the arm's hand grasps the handle rigidly: its mass moves with the master's body, its damper is
        # the joint's (integrated implicitly by MuJoCo: exactly dissipative, docs/algorithms.md §8.2)
        spec.body("master").mass = experiment.master.mass + op.mass
        spec.joint("x_m").damping = [experiment.master.damping + op.damping, 0.0, 0.0]
    env = experiment.environment
    joint = spec.joint("x_s")
    wall = spec.body("wall") if visual else None
    joint.limited = mujoco.mjtLimited.mjLIMITED_TRUE
    if env.type == "wall":
        joint.range = [env.position - 1.0e6, env.position]
        if wall is not None:
            wall.pos = [env.position, 0.0, 0.0]
    else:
        # Free motion: keep the (never reached) limit so the f_e sensor exists and reads 0.
        joint.range = [-1.0e9, 1.0e9]
        if wall is not None:
            spec.delete(wall)
    return spec


def set_wall(model: mujoco.MjModel, joint: str, env) -> None:
    """Make the limit of slide joint ``joint`` the wall: normal stiffness ``env.stiffness`` [N/m] and damping
    ``env.damping`` [N s/m] exactly, through MuJoCo's direct solref (-K, -B) scaled by the joint's inverse
    weight (the constraint's impedance acts on the acceleration of that dof), and a flat solimp."""
    jid = model.joint(joint).id
    w = model.dof_invweight0[model.jnt_dofadr[jid]]
    model.jnt_solref[jid] = (-env.stiffness * w, -env.damping * w)
    model.jnt_solimp[jid] = WALL_SOLIMP


def build_model(experiment: Experiment, *, scene: Path = SCENE) -> mujoco.MjModel:
    """Compile the scene with the experiment's masses, damping, wall and time step.

    Contact detection is disabled (``mjDSBL_CONTACT``) when :func:`can_collide` is False.
    """
    spec = scene_spec(experiment, scene=scene)
    spec.option.timestep = experiment.sim.dt / experiment.sim.substeps
    spec.option.integrator = _INTEGRATORS[experiment.sim.integrator]
    # A diverging run is a result: keep the non-finite state for the loop's bound check to see, instead
    # of MuJoCo's silent reset to the home pose (which would look like a bounded trace).
    spec.option.disableflags |= mujoco.mjtDisableBit.mjDSBL_AUTORESET
    env = experiment.environment
    try:
        model = spec.compile()
    except ValueError as exc:  # MuJoCo's compiler refuses values the config schema lets through
        first = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        raise ConfigError(f"model: MuJoCo cannot compile this experiment ({first})") from None
    if env.type == "wall":
        set_wall(model, "x_s", env)
    if not can_collide(model):
        # Nothing to detect: the collision pass is pure cost (measured by ``teleop-mj bench``).
        model.opt.disableflags |= mujoco.mjtDisableBit.mjDSBL_CONTACT
    return model


@dataclass(frozen=True)
class _Index:
    qpos_m: int
    qpos_s: int
    dof_m: int
    dof_s: int
    tau_m: int
    tau_s: int
    f_h: int
    f_e: int


class Plant:
    """MuJoCo model + data with name-resolved indices. ``data`` is the only mutable state."""

    def __init__(self, experiment: Experiment) -> None:
        self.model = build_model(experiment)
        self.data = mujoco.MjData(self.model)
        m = self.model
        jm, js = m.joint("x_m").id, m.joint("x_s").id
        self.index = _Index(
            qpos_m=int(m.jnt_qposadr[jm]),
            qpos_s=int(m.jnt_qposadr[js]),
            dof_m=int(m.jnt_dofadr[jm]),
            dof_s=int(m.jnt_dofadr[js]),
            tau_m=m.actuator("tau_m").id,
            tau_s=m.actuator("tau_s").id,
            f_h=m.actuator("f_h").id,
            f_e=int(m.sensor_adr[m.sensor("f_e").id]),
        )
        self.nstep = experiment.sim.substeps
        mujoco.mj_forward(self.model, self.data)  # sensors valid at t = 0

    def step(self) -> None:
        if self.nstep == 1:
            mujoco.mj_step(self.model, self.data)
        else:
            mujoco.mj_step(self.model, self.data, self.nstep)

    def bad_qacc(self) -> bool:
        """True if MuJoCo flagged a non-finite or huge acceleration (auto-reset is off: the state keeps it)."""
        return bool(self.data.warning[mujoco.mjtWarning.mjWARN_BADQACC].number)
