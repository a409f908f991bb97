"""Hybrid analysis of MJCF devices per task axis, where the task space is decoupled (issue 16, item 7).

The two-port analysis (:mod:`teleop_mj.analysis.hybrid`, docs/algorithms.md §1.4) is of a 1-DoF device
Z(s) = M s + D. An articulated device, linearised at rest at its operating point (the run's initial pose:
the compiled model's ``qpos0``, where the run starts; gravity is compensated exactly, the velocity
products vanish to first order), obeys in its joints

    M_q q'' + D_q q' + K_q q = J^T f                      M_q: ``mj_fullM`` (armature included),
                                                          D_q, K_q: ``dof_damping``, joint stiffness

with J (d x n) the task Jacobian: the rows ``master.task`` of ``mj_jacSite`` at the end-effector site (a
position task), or the identity (``task: joints``). Seen from its d task axes the device is

    Lambda x'' + B x' + K x = f,   Lambda = (J M_q^-1 J^T)^-1,
                                   B = Lambda J M_q^-1 D_q M_q^-1 J^T Lambda,   K likewise with K_q

(the dynamically consistent task-space inertia, Khatib 1987; for a square J these are J^-T M_q J^-1, ...,
exactly). **Criterion**: the task space is decoupled when, for both devices, Lambda, B and K are diagonal:
every off-diagonal entry within :data:`DECOUPLED_TOL` of the geometric mean of its two diagonal entries
(relative), evaluated numerically at the operating point. Then each axis i is a 1-DoF device of mass
Lambda_ii [kg], damping B_ii [N s/m] and stiffness K_ii [N/m], and its two-port is the 1-DoF one with
those impedances and axis i's gains (:func:`teleop_mj.core.couplings.four_channel.axis_gains`; the
controllers' nominal masses stay the config's, as the laws use them). Elsewhere the analysis is refused
with one line naming the coupled axes (``ConfigError``, exit 2).

The environment: ``none`` leaves every axis free; a frictionless ``plane`` whose normal is a task axis gives
that axis Z_e = damping + stiffness / s (the contact linearised in contact, as the 1-DoF wall) and leaves
the others free; any other plane (oblique, with friction) or a ``box`` couples the axes and is refused.
"""
from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Any

import mujoco
import numpy as np

from teleop_mj.analysis.discrete import PlantDiscretization
from teleop_mj.analysis.hybrid import HybridAnalysis, analyze, check_experiment
from teleop_mj.config.task import AXES, articulated, axis_labels
from teleop_mj.core.couplings.four_channel import Impedance, axis_gains
from teleop_mj.errors import ConfigError

__all__ = ["DECOUPLED_TOL", "TaskImpedance", "task_impedance", "coupling", "AxisAnalysis", "analyze_axes"]

#: Largest relative off-diagonal entry |A_ij| / sqrt(|A_ii A_jj|) of a decoupled task-space matrix.
DECOUPLED_TOL = 1e-6


@dataclass(frozen=True)
class TaskImpedance:
    """One device seen from its d task axes at the operating point.

    Attributes:
        mass: (d, d) Lambda [kg]. damping: (d, d) B [N s/m]. stiffness: (d, d) K [N/m] (joints task: the
            joint units, kg m^2, N m s/rad, N m/rad, for hinges).
    """

    mass: np.ndarray
    damping: np.ndarray
    stiffness: np.ndarray


def _device_dofs(model: mujoco.MjModel, prefix: str) -> np.ndarray:
    return np.array([model.jnt_dofadr[j] for j in range(model.njnt) if model.joint(j).name.startswith(prefix)],
                    dtype=int)


def task_impedance(model: mujoco.MjModel, data: mujoco.MjData, experiment: Any, side: str) -> TaskImpedance:
    """Lambda, B, K of ``side`` (``master``/``slave``) in the combined ``model`` at ``data``'s pose (after
    ``mj_forward``): see the module docstring.

    Raises:
        ConfigError: the task Jacobian is rank-deficient there (a singular pose: no task-space inertia).
    """
    dev = getattr(experiment, side)
    dofs = _device_dofs(model, f"{side}/")
    full = np.zeros((model.nv, model.nv))
    mujoco.mj_fullM(model, data, full)
    m_q = full[np.ix_(dofs, dofs)]
    d_q = np.diag(model.dof_damping[dofs])
    k_q = np.zeros(len(dofs))
    for j in range(model.njnt):  # stiffness is the joint's; hinge/slide joints have one dof each
        if model.jnt_dofadr[j] in dofs:
            k_q[list(dofs).index(model.jnt_dofadr[j])] = model.jnt_stiffness[j]
    k_q = np.diag(k_q)
    if dev.task == "joints":
        jac = np.eye(len(dofs))
    else:
        jacp = np.zeros((3, model.nv))
        site = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, f"{side}/{dev.end_effector}")
        mujoco.mj_jacSite(model, data, jacp, None, site)
        jac = jacp[[AXES[a] for a in dev.task]][:, dofs]
    m_inv = np.linalg.inv(m_q)
    mobility = jac @ m_inv @ jac.T
    if np.linalg.matrix_rank(mobility, tol=1e-12 * max(np.abs(mobility).max(), 1e-300)) < jac.shape[0]:
        raise ConfigError(f"{side}.task: the task Jacobian is singular at the initial pose; the task-space "
                          "inertia (and the hybrid analysis) is undefined there")
    lam = np.linalg.inv(mobility)
    proj = lam @ jac @ m_inv  # (d, n): the dynamically consistent map of joint forces to the task
    return TaskImpedance(mass=lam, damping=proj @ d_q @ proj.T, stiffness=proj @ k_q @ proj.T)


def coupling(matrix: np.ndarray) -> tuple[float, tuple[int, int] | None]:
    """(largest |A_ij| / sqrt(|A_ii A_jj|) over i != j, its (i, j)); (0, None) for d = 1 or a zero matrix."""
    a = np.asarray(matrix, dtype=float)
    worst, where = 0.0, None
    for i in range(a.shape[0]):
        for j in range(i + 1, a.shape[0]):
            scale = np.sqrt(abs(a[i, i] * a[j, j]))
            off = max(abs(a[i, j]), abs(a[j, i]))
            r = off / scale if scale > 0 else (np.inf if off > 0 else 0.0)
            if r > worst:
                worst, where = r, (i, j)
    return worst, where


def _environment(experiment: Any, labels: tuple[str, ...]) -> list[tuple[float, float] | None]:
    """Per axis (B_e, K_e) or None (free), or a ConfigError where the environment couples the axes."""
    env = experiment.environment
    d = len(labels)
    if env.type == "none":
        return [None] * d
    if env.type == "plane" and not getattr(env, "friction", None):
        n = np.asarray(env.normal, dtype=float)
        axis = int(np.argmax(np.abs(n)))
        named = [a for a in labels if a in AXES]
        if np.isclose(abs(n[axis]), 1.0, atol=1e-12) and len(named) == d and "xyz"[axis] in labels:
            out: list[tuple[float, float] | None] = [None] * d
            out[labels.index("xyz"[axis])] = (env.damping, env.stiffness)
            return out
    raise ConfigError(f"environment.type: {env.type} (its normal, friction or faces) couples the task axes; the "
                      "per-axis hybrid analysis takes none, or a frictionless plane whose normal is a task axis")


@dataclass(frozen=True)
class AxisAnalysis:
    """The per-axis analysis of MJCF devices.

    Attributes:
        axes: the task axes' names (``x``, ``y``, ``z`` or ``q0``, ...).
        master, slave: each device's :class:`TaskImpedance`.
        results: one :class:`~teleop_mj.analysis.hybrid.HybridAnalysis` per axis, in ``axes`` order.
        coupling: the largest relative off-diagonal entry found (<= :data:`DECOUPLED_TOL`).
    """

    axes: tuple[str, ...]
    master: TaskImpedance
    slave: TaskImpedance
    results: tuple[HybridAnalysis, ...]
    coupling: float


def analyze_axes(experiment: Any, frequency_hz: np.ndarray, *, domain: str = "continuous") -> AxisAnalysis:
    """The hybrid analysis of each task axis of MJCF devices (see the module docstring).

    Raises:
        ConfigError: not MJCF devices; an architecture or channel the analysis does not model
            (:func:`~teleop_mj.analysis.hybrid.check_experiment`); coupled axes (one line naming the device,
            the matrix and the axes); an environment that couples them; joint stiffness in discrete time.
    """
    from teleop_mj.core.task_space import build_model

    if not articulated(experiment):
        raise ConfigError("master.model: the per-axis analysis is of MJCF devices (use hybrid.analyze_experiment)")
    check_experiment(experiment, mjcf=True)
    labels = axis_labels(experiment)
    model = build_model(experiment)
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    devices = {side: task_impedance(model, data, experiment, side) for side in ("master", "slave")}
    worst = 0.0
    for side, imp in devices.items():
        for what in ("mass", "damping", "stiffness"):
            r, where = coupling(getattr(imp, what))
            if r > DECOUPLED_TOL:
                i, j = where
                raise ConfigError(f"{side}.task: coupled axes {labels[i]} and {labels[j]} (task-space {what} "
                                  f"off-diagonal {r:.3g} of its diagonal, above {DECOUPLED_TOL:g} at the initial "
                                  f"pose); the per-axis hybrid analysis needs a decoupled task space")
            worst = max(worst, r)
    envs = _environment(experiment, labels)
    sim = experiment.sim
    results = []
    for i, g in enumerate(axis_gains(experiment, len(labels))):
        z = {side: Impedance(float(d.mass[i, i]), float(d.damping[i, i]), float(d.stiffness[i, i]))
             for side, d in devices.items()}
        g = replace(g, z_m=z["master"], z_s=z["slave"])
        plants = None
        if domain == "discrete":
            if z["master"].stiffness or z["slave"].stiffness:
                raise ConfigError("master.model: joint stiffness in the task space; the discrete analysis "
                                  "models a mass and a damper per axis (use --domain continuous)")
            plants = tuple(PlantDiscretization.mujoco(zz.mass, zz.damping, sim.dt, substeps=sim.substeps,
                                                      integrator=sim.integrator) for zz in (g.z_m, g.z_s))
        results.append(analyze(g, frequency_hz, domain=domain, dt=sim.dt, delay_samples=experiment.channel.delay,
                               plants=plants, environment=envs[i]))
    return AxisAnalysis(axes=labels, master=devices["master"], slave=devices["slave"], results=tuple(results),
                        coupling=worst)
