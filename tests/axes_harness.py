"""A test harness for couplings in d task axes on a real MuJoCo plant, until the d-axis engine lands.

The plant (:data:`CARTESIAN_MJCF`): two 3-axis Cartesian devices in one model, each a body on three slide
joints x, y, z (master 0.5 kg, 5 N s/m per joint; slave 2 kg, 10 N s/m), no gravity, implicitfast at
1 kHz; the slave's x joint has a limit at ``WALL`` m, a stiff wall (solref -KE -BE: stiffness and damping
given directly). The laws are the coupling's compiled kernels, called from Python once per sample as
the engine calls them (world 0 of one, :class:`axes_sides.KernelSide`); the channel is the reference
receiver of ``tests/channel_reference.py`` (seeded delay + jitter, losses, hold, merges). The operator is
a PD on the master towards a 3-D reference (a circle in y-z while x sweeps into the wall).

:func:`run` returns the trace as the engine names it (``x_m, x_s, v_m, v_s, f_h, f_e, tau_m, tau_s``
(T, d), ``t``, and every signal of the coupling's sides, a vector signal (T, d)), so the assertion
functions of ``tests/axes_invariants.py`` can take a :class:`teleop_mj.core.loop.Result`'s signals after
the merge. ``d`` <= 3 uses the first d axes; the others get no force (they stay at rest).
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable

import mujoco
import numpy as np

from teleop_mj.core.couplings import spec_of, tdpa, two_layer
from axes_sides import KernelSide, line, network

#: The slave's wall on x [m] and its stiffness [N/m] and damping [N s/m].
WALL, KE, BE = 0.05, 2000.0, 20.0

CARTESIAN_MJCF = f"""
<mujoco model="cartesian_pair">
  <option timestep="0.001" integrator="implicitfast" gravity="0 0 0"/>
  <worldbody>
    <body name="master" pos="0 0 0">
      <joint name="m_x" type="slide" axis="1 0 0" damping="5"/>
      <joint name="m_y" type="slide" axis="0 1 0" damping="5"/>
      <joint name="m_z" type="slide" axis="0 0 1" damping="5"/>
      <geom type="sphere" size="0.02" mass="0.5" contype="0" conaffinity="0"/>
    </body>
    <body name="slave" pos="0 0.5 0">
      <joint name="s_x" type="slide" axis="1 0 0" damping="10" limited="true" range="-5 {WALL}"
             solreflimit="-{KE} -{BE}"/>
      <joint name="s_y" type="slide" axis="0 1 0" damping="10"/>
      <joint name="s_z" type="slide" axis="0 0 1" damping="10"/>
      <geom type="sphere" size="0.02" mass="2.0" contype="0" conaffinity="0"/>
    </body>
  </worldbody>
</mujoco>
"""


@dataclass
class Line:
    """The channel of one run: base delay [samples] (end to end), uniform jitter and loss, each way."""

    delay: int = 10
    jitter: int = 0
    loss: float = 0.0
    seed: int = 0


@dataclass
class Operator:
    """f_h = kp (x_ref - x_m) - kd v_m per axis, x_ref(t) = centre + amp * (sin(2 pi f_x t), sin(2 pi f_y t),
    cos(2 pi f_z t) - 1) (axes beyond d ignored; amplitudes 0 keep an axis at rest)."""

    kp: float = 300.0
    kd: float = 30.0
    centre: tuple = (0.12, 0.0, 0.0)
    amp: tuple = (0.2, 0.05, 0.03)
    freq: tuple = (0.6, 0.9, 0.7)

    def reference(self, t: float, d: int) -> np.ndarray:
        phase = [np.sin(2 * np.pi * self.freq[0] * t), np.sin(2 * np.pi * self.freq[1] * t),
                 np.cos(2 * np.pi * self.freq[2] * t) - 1.0]
        return np.array([self.centre[i] + self.amp[i] * phase[i] for i in range(d)])


@dataclass
class Trace:
    signals: dict[str, np.ndarray] = field(default_factory=dict)
    d: int = 3
    dt: float = 1e-3


def _plain_pd(k_m, b_m, k_s, b_s):
    """The d-axis plain PP demands (TDPA's transparency law, until the four-channel kernels are d-axis):
    tau_m = K_m (x_s(k-N) - x_m) + B_m (v_s(k-N) - v_m), tau_s likewise."""
    def law(gk, gb):
        def demand(meas, rx, d):
            return gk * (rx[:d] - meas[:d]) + gb * (rx[d:2 * d] - meas[d:2 * d])
        return demand
    return law(k_m, b_m), law(k_s, b_s)


def run(experiment, *, d: int = 3, steps: int = 3000, channel: Line = Line(), operator: Operator = Operator(),
        demands: tuple[Callable, Callable] | None = None, budget_factor: float | None = None) -> Trace:
    """Step the experiment's coupling (its ``architecture``; gains from its config) on the Cartesian plant.

    ``demands``: for TDPA, the plain law's demand per side, ``fn(meas_row, rx_row, d) -> (d,)`` [N], which
    the library's :func:`teleop_mj.core.couplings.tdpa.control` then limits (default: PP with the config's
    gains); other couplings call their own ``act`` kernels. ``budget_factor`` (TDPA): replaces the
    controller's budget factor (the last parameter; 1e30 switches the controller off, for the tests that
    show the invariant failing).
    """
    spec = spec_of(experiment.architecture.type)
    model = mujoco.MjModel.from_xml_string(CARTESIAN_MJCF)
    data = mujoco.MjData(model)
    dt = model.opt.timestep
    jm, js = np.arange(d), 3 + np.arange(d)
    p_m, p_s = spec.params(experiment)
    if budget_factor is not None:
        p_m[-1] = p_s[-1] = budget_factor
    master = KernelSide(spec.master, p_m, spec.packet_ms, d, spec.packet_sm)
    slave = KernelSide(spec.slave, p_s, spec.packet_sm, d, spec.packet_ms)
    is_tdpa = spec.master.act is tdpa.act_master
    if is_tdpa and demands is None:
        a = experiment.architecture
        demands = _plain_pd(a.k_m, a.b_m, a.k_s, a.b_s)
    idle = two_layer.idle_packet(d) if spec.master.emit is two_layer.emit_packet else None
    base = channel.delay - spec.latency
    ms = network(steps, delay=base, jitter=channel.jitter, loss=channel.loss, seed=channel.seed)
    sm = network(steps, delay=base, jitter=channel.jitter, loss=channel.loss, seed=channel.seed + 1)
    line_ms, line_sm = line(spec.packet_ms, d, *ms, idle), line(spec.packet_sm, d, *sm, idle)

    names = {"m": spec.master.signal_layout(d), "s": spec.slave.signal_layout(d)}
    rec = {key: np.zeros((steps, d)) for key in ("x_m", "x_s", "v_m", "v_s", "f_h", "f_e", "tau_m", "tau_s")}
    for tag in "ms":
        for name, where in names[tag].items():
            rec[name] = np.zeros((steps, where.stop - where.start))
    rec["t"] = dt * np.arange(steps)
    f_e = np.zeros(d)
    meas_m, meas_s = np.zeros(4 * d), np.zeros(4 * d)
    for k in range(steps):
        x_m, v_m = data.qpos[jm].copy(), data.qvel[jm].copy()
        x_s, v_s = data.qpos[js].copy(), data.qvel[js].copy()
        f_h = operator.kp * (operator.reference(k * dt, d) - x_m) - operator.kd * v_m
        meas_m[:d], meas_m[d:2 * d], meas_m[3 * d:] = x_m, v_m, f_h
        meas_s[:d], meas_s[d:2 * d], meas_s[3 * d:] = x_s, v_s, f_e
        if k == 0:
            spec.reset(experiment, p_m, p_s, master.s[0], slave.s[0], meas_m.copy(), meas_s.copy())
        rx_s = np.asarray(line_ms.transfer(k, master.emit(k, meas_m)))
        rx_m = np.asarray(line_sm.transfer(k, slave.emit(k, meas_s)))
        out = {}
        for tag, side, meas, rx in (("m", master, meas_m, rx_m), ("s", slave, meas_s, rx_s)):
            if is_tdpa:
                side.meas[0], side.rx[0] = meas, rx
                side.tau[0] = demands[0 if tag == "m" else 1](meas, rx, d)
                tdpa.control(0, side.p, side.s, side.meas, side.rx, side.tau, side.sig)
                tau = side.tau[0].copy()
                sig = {name: side.sig[0, where] for name, where in names[tag].items()}
            else:
                tau, sig = side.act(k, meas, rx)
            out[tag] = tau
            for name, value in sig.items():
                rec[name][k] = value
        for key, value in (("x_m", x_m), ("x_s", x_s), ("v_m", v_m), ("v_s", v_s), ("f_h", f_h), ("f_e", f_e),
                           ("tau_m", out["m"]), ("tau_s", out["s"])):
            rec[key][k] = value
        data.qfrc_applied[:] = 0.0
        data.qfrc_applied[jm] = out["m"] + f_h
        data.qfrc_applied[js] = out["s"]
        mujoco.mj_step(model, data)
        f_e = -data.qfrc_constraint[js].copy()  # the force the slave applies to the wall (> 0 into it)
    vector = spec.master.vector_signals + spec.slave.vector_signals
    for tag in "ms":
        for name in names[tag]:
            if name not in vector:
                rec[name] = rec[name][:, 0]  # a scalar signal is (T,), as the engine records it
    if spec.derive is not None:
        rec.update(spec.derive(rec))
    return Trace(signals=rec, d=d, dt=dt)
