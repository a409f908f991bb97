"""A DC motor simulated in MuJoCo, with an encoder, for testing estimation and identification.

Physics (``models/dc_motor/dc_motor.xml``): a rotor of inertia J on a hinge with viscous damping b, driven by
a ``motor`` actuator of gear G with ctrl = V [V]:

.. math::

    J\\dot\\omega + b\\,\\omega = G V \\iff \\tau\\dot\\omega + \\omega = k V,\\qquad \\tau = J/b,\\ k = G/b

(seed §4 model). :func:`load_dc_motor` picks b (``damping``) and sets J = tau b and G = k b through
``mujoco.MjSpec``. The model integrates with RK4: V is held over each step, so the samples are the continuous
motor's under a zero-order hold, w(i+1) = a w(i) + k (1 - a) V(i) with a = exp(-h/tau), to ~1e-10 (Euler, implicit
in damping and semi-implicit in position, is off by ~h/tau: 0.4 % at h = 2 ms, tau = 0.27 s).

The encoder reads ``round((theta + n) / res) * res`` with Gaussian noise n ~ N(0, noise_std^2) from a seeded
``numpy.random.Generator`` and resolution ``res = 2 pi / counts_per_rev`` (the motor logs step by
3.19579e-5 rad = 2 pi / 196608).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import mujoco
import numpy as np

from teleop_mj.config.shipped import models_dir

__all__ = [
    "MODEL_PATH",
    "DCMotorParameters",
    "MotorRecording",
    "load_dc_motor",
    "simulate_dc_motor",
    "random_steps",
    "prbs",
]

#: The MJCF file (``models/dc_motor/dc_motor.xml``, in the checkout or the installed package).
MODEL_PATH = models_dir() / "dc_motor" / "dc_motor.xml"


@dataclass(frozen=True)
class DCMotorParameters:
    """Motor constants.

    Args:
        k: steady-state gain [rad/s per V] (seed: 15.226487).
        tau: time constant [s] (seed: 1.212946).
        damping: viscous friction b [N m s/rad]; with k and tau it fixes J = tau b and G = k b.
    """

    k: float = 15.226487
    tau: float = 1.212946
    damping: float = 1e-3

    def __post_init__(self) -> None:
        for name in ("k", "tau", "damping"):
            v = float(getattr(self, name))
            if not (math.isfinite(v) and v > 0.0):
                raise ValueError(f"{name} must be a finite number > 0, got {v!r}")
            object.__setattr__(self, name, v)

    @property
    def inertia(self) -> float:
        """J = tau b [kg m^2]."""
        return self.tau * self.damping

    @property
    def gear(self) -> float:
        """G = k b [N m/V]."""
        return self.k * self.damping


@dataclass(frozen=True)
class MotorRecording:
    """A simulated motor log, one row per sample t_i = i dt.

    Attributes:
        t: (n,) [s].
        position: (n,) encoder reading [rad] (quantised, noisy).
        velocity: (n,) true angular velocity [rad/s].
        acceleration: (n,) true angular acceleration [rad/s^2] at t_i under V(i) (MuJoCo's qacc, right-hand
            derivative).
        voltage: (n,) applied V(i), held over [t_i, t_i + dt) [V].
        true_position: (n,) noiseless angle [rad].
        parameters: the motor constants used.
    """

    t: np.ndarray
    position: np.ndarray
    velocity: np.ndarray
    acceleration: np.ndarray
    voltage: np.ndarray
    true_position: np.ndarray
    parameters: DCMotorParameters

    def as_arrays(self) -> dict[str, np.ndarray]:
        """Named arrays, as a ``trace.npz`` holds them (``t, position, velocity, acceleration, voltage``)."""
        return {"t": self.t, "position": self.position, "velocity": self.velocity,
                "acceleration": self.acceleration, "voltage": self.voltage}


def load_dc_motor(parameters: DCMotorParameters, *, dt: float = 1e-3) -> mujoco.MjModel:
    """Compile ``dc_motor.xml`` with J, b, G set from ``parameters`` and timestep ``dt`` [s]."""
    if not (math.isfinite(dt) and dt > 0.0):
        raise ValueError(f"dt must be a finite number > 0, got {dt!r}")
    spec = mujoco.MjSpec.from_file(str(MODEL_PATH))
    spec.option.timestep = dt
    J = parameters.inertia
    spec.body("rotor").inertia = [J, J, J]
    joint = spec.joint("shaft")
    damping = np.array(joint.damping, dtype=float)  # MuJoCo 4 stores a short vector; entry 0 is linear
    damping[:] = 0.0
    damping[0] = parameters.damping
    joint.damping = damping
    gear = np.zeros(6)
    gear[0] = parameters.gear
    spec.actuator("motor").gear = gear
    return spec.compile()


def random_steps(n: int, *, dt: float, amplitude: float, hold_s: float, rng: np.random.Generator) -> np.ndarray:
    """Piecewise-constant voltage, uniform levels in [-amplitude, amplitude] held ``hold_s`` seconds, (n,).

    Like the motor logs' VOLT_REF: persistent excitation of both the DC gain and the time constant.
    """
    hold = max(1, int(round(hold_s / dt)))
    levels = rng.uniform(-amplitude, amplitude, size=n // hold + 1)
    return np.repeat(levels, hold)[:n]


def prbs(n: int, *, dt: float, amplitude: float, min_hold_s: float, rng: np.random.Generator) -> np.ndarray:
    """Random binary +-amplitude signal switching with probability 1/2 every ``min_hold_s`` seconds, (n,)."""
    hold = max(1, int(round(min_hold_s / dt)))
    signs = np.where(rng.random(n // hold + 1) < 0.5, -1.0, 1.0)
    levels = np.cumprod(signs) * amplitude  # a flip with probability 1/2 at each slot
    return np.repeat(levels, hold)[:n]


def simulate_dc_motor(
    voltage: np.ndarray,
    *,
    dt: float = 1e-3,
    parameters: DCMotorParameters = DCMotorParameters(),
    counts_per_rev: int | None = 196608,
    noise_std: float = 0.0,
    rng: np.random.Generator | None = None,
) -> MotorRecording:
    """Drive the MuJoCo motor with ``voltage`` (n,) [V], one MuJoCo step per sample.

    At sample i the state (theta_i, w_i) is read, V(i) is applied and ``mj_step`` advances to t_{i+1}.

    Args:
        voltage: (n,) input [V], within the actuator's ctrlrange (+-24 V).
        dt: sample time = MuJoCo timestep [s].
        parameters: motor constants.
        counts_per_rev: encoder counts per revolution; None for no quantisation.
        noise_std: Gaussian position noise before quantisation [rad].
        rng: required when ``noise_std > 0``.
    """
    v = np.asarray(voltage, dtype=float)
    if v.ndim != 1 or v.size < 1 or not np.all(np.isfinite(v)):
        raise ValueError(f"voltage must be a finite 1-D array, got shape {v.shape}")
    if np.max(np.abs(v)) > 24.0:
        raise ValueError(f"voltage beyond the actuator range +-24 V: max |V| = {np.max(np.abs(v)):g}")
    if noise_std < 0.0 or (noise_std > 0.0 and rng is None):
        raise ValueError(f"noise_std={noise_std!r} needs to be >= 0, and > 0 needs an rng")
    if counts_per_rev is not None and counts_per_rev < 1:
        raise ValueError(f"counts_per_rev must be >= 1 or None, got {counts_per_rev!r}")
    model = load_dc_motor(parameters, dt=dt)
    data = mujoco.MjData(model)
    n = v.size
    theta = np.empty(n)
    omega = np.empty(n)
    acc = np.empty(n)
    for i in range(n):
        theta[i] = data.qpos[0]
        omega[i] = data.qvel[0]
        data.ctrl[0] = v[i]
        mujoco.mj_forward(model, data)
        acc[i] = data.qacc[0]  # at (theta_i, w_i, V_i); after an RK4 step qacc holds a later stage's
        mujoco.mj_step(model, data)
    measured = theta + (rng.normal(0.0, noise_std, n) if noise_std > 0.0 else 0.0)
    if counts_per_rev is not None:
        res = 2.0 * math.pi / counts_per_rev
        measured = np.round(measured / res) * res
    return MotorRecording(t=np.arange(n) * dt, position=measured, velocity=omega, acceleration=acc,
                          voltage=v.copy(), true_position=theta, parameters=parameters)
