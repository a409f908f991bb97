"""Niemeyer–Slotine wave variables (scattering) over a constant delay: ``scattering_pf`` and ``scattering_pp``.

Sources: G. Niemeyer and J.-J. E. Slotine, "Stable adaptive teleoperation", IEEE J. Oceanic Eng. 16(1),
1991 (and "Telemanipulation with time delays", IJRR 23(9), 2004); the equations used here are the
consistent set of docs/algorithms.md §2.1, not the seed's literal slave formulas (§2.2: read literally they
drive the slave opposite to the master).

Ports and waves (docs/algorithms.md §2.1), characteristic impedance ``b`` [N s/m], both flows along +x::

    master port (xdot_ml, F_m): F_m is the force the channel exerts against the master;
                                power into the channel  P_m = F_m xdot_ml
    slave port  (xdot_sd, F_s): F_s is the force the slave side exerts on the channel;
                                power out of the channel P_s = F_s xdot_sd

    u = (F + b xdot) / sqrt(2 b)   (master -> slave),   v = (F - b xdot) / sqrt(2 b)   (slave -> master)
    F xdot = (u^2 - v^2) / 2,      u_s(k) = u_m(k - N),  v_m(k) = v_s(k - N)          [u, v in sqrt(W)]

Encoders / decoders (docs/algorithms.md §2.1 table)::

    PF master (velocity in):  F_m = b xdot_m + sqrt(2b) v_m,   u_m = sqrt(2b) xdot_m + v_m,   tau_m = -F_m
    PP master (force in):     xdot_md = (F_m - sqrt(2b) v_m)/b, u_m = sqrt(2/b) F_m - v_m,     tau_m = -F_m
    slave (force in):         xdot_sd = (sqrt(2b) u_s - F_s)/b, v_s = sqrt(2/b) F_s - u_s,     tau_s = F_s

The local PD controllers on the desired positions (backward Euler, x_d(k) = x_d(k-1) + Ts xdot_d(k))
close an algebraic loop with the decoders; it is solved in closed form (docs/algorithms.md §2.1)::

    slave:  F_s = B_s (xdot_sd - xdot_s) + K_s (x_sd - x_s),  G_s = B_s + K_s Ts,
            c_s = -B_s xdot_s + K_s (x_sd(k-1) - x_s),        F_s = (G_s sqrt(2b) u_s + b c_s) / (b + G_s)
    PP master: F_m = B_m (xdot_m - xdot_md) + K_m (x_m - x_md), G_m = B_m + K_m Ts,
            c_m = B_m xdot_m + K_m (x_m - x_md(k-1)),         F_m = (b c_m + G_m sqrt(2b) v_m) / (b + G_m)

Mapping to the seed's notation (seed §5, l = master, r = slave): the master formulas are the seed's with
u_l = u_m, v_l = v_m, xdot_l = xdot_m (PF) or xdot_md (PP), F_l = F_m. The seed's slave formulas
``u_r = sqrt(2/b) F_r - v_r``, ``xdot_r = -(F_r - sqrt(2b) v_r)/b`` are ours with the labels swapped: the
seed's v_r is our *received* u_s, its u_r our *sent* v_s, its xdot_r our xdot_sd (physical direction) and
F_r = F_s (docs/algorithms.md §2.2). Niemeyer–Slotine's v = (b xdot - F)/sqrt(2b) only flips the sign of v.

Channel energy (docs/algorithms.md §2.3), computed from the sampled port powers, not from the waves::

    E(k) = Ts sum_{j<=k} (F_m xdot_ml - F_s xdot_sd)(j) = (Ts/2) sum_{j=k-N+1}^{k} (u_m(j)^2 + v_s(j)^2) >= 0

(the equality holds without filtering; the test suite checks it to round-off). It is the energy of the
*digital* two-port between the sampled port variables: a statement about the channel, not about the
devices. The force F(k) is held over [k, k+1), so what the devices really exchange is the work of the held
actuator forces, tau(k) (x(k+1) - x(k)) (docs/algorithms.md §0): the signals ``E_port_m`` (into the
coupling at the master) and ``E_port_s`` (out of it into the slave), computed after the run from the trace
(:func:`port_energies`). The two differ by sum F(k) (x(k+1) - x(k) - xdot(k) Ts); in an unstable sampled
loop E stays >= 0 while the held forces pour energy into the devices (issue 12.4: b = 1100 N s/m).

Sampled-loop bounds on ``b`` (docs/scattering.md): a PF master holds -(b + b_m) v_m(k) over the sample, a
damper that destabilises the master beyond :func:`master_loop_bound` (about 2 M_m/dt + D_m, the operator's
kd included): such configs are rejected (``architecture.b``). Well below that, the round trip of a wave at
Nyquist grows when :func:`nyquist_gain` > 1 (seed scenario: b > ~250 N s/m): reported, not rejected.

Options (``architecture.``; all off by default):

* ``wave_filter_hz``: first-order low-pass on the *received* waves, in the wave domain (docs/algorithms.md §2.4):
  ``w_f(k) = a w_f(k-1) + (1 - a) w(k)``, ``a = exp(-2 pi f_c Ts)``, at rest initially. |G| <= 1, so the
  filter only removes wave energy and the channel stays passive (E(k) >= energy in flight >= 0).
  ``wave_filter_at`` chooses the received waves it acts on (both, slave: u_s, master: v_m).
* ``impedance_matching``: make the terminations look like ``b`` to the arriving waves (docs/algorithms.md §2.4):
  ``slave`` sets the slave velocity damping B_s = b (clamped slave: Gamma = (G_s - b)/(G_s + b) = K_s Ts /
  (2 b + K_s Ts) ~ 0); ``both`` also matches the master: B_m = b in PP (same argument with the master held),
  local damping b_m = b in PF (this lowers but does not cancel the reflection of a mass-dominated master).
* ``drift_gain`` lambda_d [1/s]: the energy-limited position-drift correction (docs/algorithms.md §2.4, fix 2):
  the master also sends x_m; the slave forms ``u_s' = u_s + sqrt(b/2) lambda_d (x_m(k-N) - x_sd(k-1))`` and
  keeps it only within ``[-|u_s|, |u_s|]`` (clipped otherwise), so sum u_s'^2 <= sum u_s^2: still passive.

Compiled form (docs/contract.md; :mod:`teleop_mj.core.couplings.spec`). Each law is one ``@njit`` kernel:
:func:`act_master_pf`, :func:`act_master_pp` and :func:`act_slave` (the decoders with their PD loops, the
filters and the drift correction), built from the plain ``@njit`` helpers :func:`low_pass` and
:func:`limit_correction`; :func:`emit_master` / :func:`emit_slave` send the wave computed by the last ``act``
(``latency = 1``). Each law reads and writes row ``w`` of the (worlds, n) arrays only
(:mod:`teleop_mj.core.signatures`). Layouts of a row (docs/design.md, "Axes"; a name marked [d] takes one
entry per task axis, d read from the arrays: ``d = meas.shape[1] // 4``)::

    master state   (v_f, x_md, u_m, x_m) [d]   filter state of v_m, PP desired position [m], packet to send
    slave state    (u_f, x_sd, v_s) [d]        filter state of u_s, desired position [m], packet to send
    packet m -> s  (u [d], x [d], fresh)       wave [sqrt(W)], master position [m], 1 per packet (summed)
    packet s -> m  (v [d], fresh)

**d task axes** (docs/algorithms.md §2.6): every wave, filter and drift correction is per axis, one b_i
per axis (``b`` one number: b I; or a list), and the port powers are summed over the axes, so E_channel
stays a scalar. The parameter rows (``params``) hold one entry per axis only where a gain is a list.

``fresh`` is the one summed field: a packet re-delivered by ``hold`` arrives with ``fresh = 0`` and its wave
then reads as a zero wave (re-using it would deliver its energy twice; the position, which carries no
energy, is kept); packets merged in one sample keep the newest wave (``fresh`` > 1). With every wave used at
most once the sampled channel stays passive under loss, jitter and reordering: sum_j<=k u_s(j)^2 <=
sum_j<=k u_m(j)^2, and likewise for v, so E(k) >= 0 (docs/channel.md). ``naive_hold`` uses the re-delivered
wave anyway, to show the failure. Before anything arrives the idle packets are zero.

Signals (vectors of d: the waves and port velocities): ``wave_u_m`` (sent by the master), ``wave_v_m``
(used by the master, after filter), ``P_port_m`` (master port power F_m . xdot_ml [W]) and, for PP,
``v_md`` (master port velocity [m/s]); ``wave_u_s`` (used by the slave, after filter and drift
correction), ``wave_v_s`` (sent by the slave), ``v_sd`` (slave port velocity [m/s]), ``P_port_s`` (slave
port power F_s . xdot_sd [W]); derived after the run: ``E_channel`` [J] (it needs both ports' powers of the same sample,
so neither side can form it: :func:`derive`), ``E_port_m``, ``E_port_s`` [J]. Metrics:
``min_channel_energy``, ``min_port_energy``, ``E_port_m``, ``E_port_s`` [J], ``wave_nyquist_gain`` [-].
"""
from __future__ import annotations

import math
from typing import Annotated, ClassVar, Literal

import numpy as np
from numba import types
from pydantic import Field, model_validator

from teleop_mj.config import NonNegative, Positive, Strict, pid_gains
from teleop_mj.errors import ConfigError
from teleop_mj.core.couplings.registry import register
from teleop_mj.core.couplings.spec import CouplingSpec, Packet, Side
from teleop_mj.jit import njit
from teleop_mj.core.signatures import ACT, EMIT

__all__ = [
    "ScatteringPFConfig",
    "ScatteringPPConfig",
    "SCATTERING_PF",
    "SCATTERING_PP",
    "low_pass",
    "limit_correction",
    "emit_master",
    "emit_slave",
    "act_master_pf",
    "act_master_pp",
    "act_slave",
    "params",
    "reset",
    "derive",
    "metrics",
    "filter_coefficient",
    "port_energies",
    "device_step",
    "master_loop_bound",
    "termination_impedances",
    "nyquist_gain",
    "axis_count",
    "axis_configs",
    "check_axes",
]


def filter_coefficient(cutoff_hz: float | None, dt: float) -> float:
    """Pole a = exp(-2 pi f_c Ts) of the first-order wave filter (0: no filter, w_f = w exactly).

    The same pole as :func:`teleop_mj.estimation.estimators.lowpass_coefficient`, written out here because importing
    the estimation module (scipy, filterpy) would add ~1 s to every start-up."""
    return 0.0 if cutoff_hz is None else math.exp(-2.0 * math.pi * cutoff_hz * dt)


def _work_steps(tau: np.ndarray, x: np.ndarray) -> np.ndarray:
    """(n-1,) work of the held forces over each sample, tau(k) . (x(k+1) - x(k)) [J]: tau, x (n,) or (n, d)
    (summed over the axes, in axis order; for (n,) the one product)."""
    step = tau[:-1] * np.diff(x, axis=0)
    return step if step.ndim == 1 else _sum_axes(step)


def _sum_axes(a: np.ndarray) -> np.ndarray:
    """Row sums of (n, d), accumulated left to right from 0.0 as the kernels do (an exact copy for d = 1)."""
    out = np.zeros(a.shape[0])
    for i in range(a.shape[1]):
        out = out + a[:, i]
    return out


def port_energies(tau_m: np.ndarray, x_m: np.ndarray, tau_s: np.ndarray, x_s: np.ndarray
                  ) -> tuple[np.ndarray, np.ndarray]:
    """Exact port energies (E_port_m, E_port_s) [J], each (n,), from actuator forces [N] and positions [m],
    each (n,) or (n, d) (d task axes: the power is summed over the axes).

    The actuator force tau(k) is held over [k, k+1), so its work over that sample is exactly
    tau(k) . (x(k+1) - x(k)) (docs/algorithms.md §0)::

        E_port_m(k) = -sum_{j<k} tau_m(j) . (x_m(j+1) - x_m(j))   energy the master put into the coupling
        E_port_s(k) =  sum_{j<k} tau_s(j) . (x_s(j+1) - x_s(j))   energy the coupling gave the slave

    (0 at k = 0; the last sample's work is not included: its end position is not recorded).
    """
    if np.ndim(tau_m) == 1:
        e_m = np.concatenate([[0.0], np.cumsum(-tau_m[:-1] * np.diff(x_m))])
    else:
        e_m = np.concatenate([[0.0], np.cumsum(-_work_steps(tau_m, x_m))])
    e_s = np.concatenate([[0.0], np.cumsum(_work_steps(tau_s, x_s))])
    return e_m, e_s


def _positions(signals: dict, side: str) -> np.ndarray:
    """The coordinates ``tau_<side>`` acts along: the task positions ``x_<side>`` when the shapes agree, else
    the joint positions ``q_<side>`` (articulated devices record joint torques)."""
    tau, x = signals[f"tau_{side}"], signals[f"x_{side}"]
    if np.shape(tau) == np.shape(x) or f"q_{side}" not in signals:
        return x
    return signals[f"q_{side}"]


def device_step(mass: float, damping: float, dt: float, *, integrator: str = "implicitfast",
                substeps: int = 1) -> tuple[float, float]:
    """(alpha, beta) of a device over one sample: v(k+1) = alpha v(k) + beta tau(k), tau held over dt.

    The device M dv/dt + D v = tau [kg, N s/m] integrated by MuJoCo's ``integrator`` in ``substeps`` steps
    of h = dt/substeps [s] is linear over the sample. Per step,

    * ``euler``, ``implicitfast``, ``implicit`` (joint damping integrated implicitly; for ``euler`` that is
      MuJoCo's default, the ``eulerdamp`` flag): alpha_1 = M/(M + h D), beta_1 = h/(M + h D);
    * ``rk4``: alpha_1 = sum_{i<=4} (-h D/M)^i / i!, beta_1 = (1 - alpha_1)/D (h/M for D = 0);

    and over the sample alpha = alpha_1^n, beta = beta_1 (1 + alpha_1 + ... + alpha_1^(n-1)).
    """
    n = int(substeps)
    h = dt / n
    if integrator in ("euler", "implicitfast", "implicit"):
        a1, b1 = mass / (mass + h * damping), h / (mass + h * damping)
    elif integrator == "rk4":
        z = -h * damping / mass
        a1 = 1.0 + z + z * z / 2.0 + z ** 3 / 6.0 + z ** 4 / 24.0
        b1 = (1.0 - a1) / damping if damping > 0.0 else h / mass
    else:
        raise ValueError(f"unknown integrator {integrator!r}")
    return a1 ** n, b1 * sum(a1 ** i for i in range(n))


def master_loop_bound(mass: float, damping: float, dt: float, *, integrator: str = "implicitfast",
                      substeps: int = 1) -> float:
    """Largest damping d [N s/m] a force held over each sample, tau(k) = -d v(k), may apply to a device.

    With :func:`device_step`'s (alpha, beta), tau(k) = -d v(k) gives v(k+1) = (alpha - beta d) v(k): the
    velocity decays only while alpha - beta d > -1, i.e. d < (1 + alpha)/beta [N s/m] (one step with
    implicit damping: 2M/dt + D). docs/scattering.md, "Sampled-loop bounds on b".
    """
    alpha, beta = device_step(mass, damping, dt, integrator=integrator, substeps=substeps)
    return (1.0 + alpha) / beta


class _Rational:
    """A rational function of z: numerator / denominator coefficient arrays, lowest power first."""

    def __init__(self, num, den=(1.0,)) -> None:
        self.num = np.atleast_1d(np.asarray(num, dtype=float))
        self.den = np.atleast_1d(np.asarray(den, dtype=float))

    def __add__(self, other):
        o = other if isinstance(other, _Rational) else _Rational([other])
        pm, pa = np.polynomial.polynomial.polymul, np.polynomial.polynomial.polyadd
        return _Rational(pa(pm(self.num, o.den), pm(o.num, self.den)), pm(self.den, o.den))

    def __mul__(self, other):
        o = other if isinstance(other, _Rational) else _Rational([other])
        pm = np.polynomial.polynomial.polymul
        return _Rational(pm(self.num, o.num), pm(self.den, o.den))

    def inverse(self):
        return _Rational(self.den, self.num)

    def __call__(self, z):
        pv = np.polynomial.polynomial.polyval
        return pv(z, self.num) / pv(z, self.den)


def _series(a: _Rational, b: _Rational) -> _Rational:
    return (a.inverse() + b.inverse()).inverse()


def termination_impedances(experiment) -> tuple[_Rational, dict[str, _Rational]]:
    """The sampled impedances Z(z) [N s/m] the waves meet at each end: (Z_m, {"free": Z_s, "contact": Z_s}).

    Linear sampled models (one sample: :func:`device_step`, and x(k) = x(k-1) + dt v(k), exact for one
    MuJoCo step with implicit damping), with f = -Z v at the master (the force against the device) and
    F_s = Z_s xdot_sd at the slave (reflection Gamma = (Z - b)/(Z + b), docs/algorithms.md §2.4):

    * device: 1/P(z) = (z - alpha)/beta; position x = I(z) v with I(z) = dt z/(z - 1);
    * operator (``pid``): Z_h = kd + (kp + ki dt/(z - 1)) I(z) (its integral is forward Euler); ``force``: 0;
      ``arm``: K I(z), the hand's mass and damping added to the master device;
    * PF master: Z_m = 1/P_m + Z_h + b_m;  PP master: the PD C_m = B_m + K_m I(z) in series with 1/P_m + Z_h;
    * slave: the PD C_s = B_s + K_s I(z) in series with 1/P_s (+ the wall B_e + K_e I(z) in contact).
    """
    e = experiment
    a, dt = e.architecture, e.sim.dt
    integ = _Rational([0.0, dt], [-1.0, 1.0])  # I(z) = dt z / (z - 1)

    def device(dev, mass: float = 0.0, damping: float = 0.0) -> _Rational:
        alpha, beta = device_step(dev.mass + mass, dev.damping + damping, dt, integrator=e.sim.integrator,
                                  substeps=e.sim.substeps)
        return _Rational([-alpha / beta, 1.0 / beta])

    op = e.operator
    arm = op.type == "arm"  # the hand's mass and damper ride on the master (docs/algorithms.md §8.2)
    y_m = device(e.master, op.mass, op.damping) if arm else device(e.master)
    pid = pid_gains(op)  # a pid, a replayed x_ref, a live device in state mode
    if pid is not None:
        kp, ki, kd = pid
        y_m = y_m + (_Rational([kd]) + (_Rational([kp]) + _Rational([ki * dt], [-1.0, 1.0])) * integ)
    elif arm and op.stiffness:
        y_m = y_m + integ * op.stiffness  # the held spring on the sampled position
    if a.type == "scattering_pf":
        z_m = y_m + a.master_damping()
    else:
        z_m = _series(integ * a.k_m + a.master_damping(), y_m)
    y_s = device(e.slave)
    pd_s = integ * a.k_s + a.slave_damping()
    z_s = {"free": _series(pd_s, y_s)}
    if e.environment.type == "wall":
        z_s["contact"] = _series(pd_s, y_s + (integ * e.environment.stiffness + e.environment.damping))
    return z_m, z_s


def nyquist_gain(experiment) -> float:
    """|L(-1)| = |Gamma_m Gamma_s G_m G_s| at z = -1 (f = 1/(2 dt)): a wave's round-trip gain at Nyquist [-].

    Gamma = (Z - b)/(Z + b) of :func:`termination_impedances` at z = -1 (real there), G the wave filter
    ((1 - a)/(1 + a) at z = -1; 1 without filter). A held force on a sampled device is active at Nyquist:
    1/P_m(-1) = -(1 + alpha)/beta, so a PF master reflects with Gamma_m(-1) = (b_bar + b)/(b_bar - b) > 1,
    b_bar = -Z_m(-1) (about 2 M_m/dt + D_m - b_m - kd). A wave returns to the master after 2N samples
    multiplied by L(z) z^(-2N), and z^(-2N) = 1 at z = -1 for every N, so with L(-1) > 1 the loop has a real
    pole below -1 for every delay; with L(-1) < -1 it has one near z = -1 once N is large enough that L
    barely changes over the phase step pi/(2N) (measured in the seed scenario: every N from 1 to 100).
    PF with Z_s(-1) < b crosses |L(-1)| = 1 at b = sqrt(b_bar Z_s(-1)). |L(-1)| < 1 is necessary for a
    stable loop, not sufficient. docs/scattering.md, "Sampled-loop bounds on b".
    """
    if axis_count(experiment.architecture) is not None:  # per-axis gains: the largest axis's gain
        return max(nyquist_gain(experiment.model_copy(update={"architecture": cfg}))
                   for cfg in axis_configs(experiment.architecture))
    a, dt, b = experiment.architecture, experiment.sim.dt, experiment.architecture.b
    z_m, z_s = termination_impedances(experiment)
    pole = filter_coefficient(a.wave_filter_hz, dt)
    g = (1.0 - pole) / (1.0 + pole)  # the filter's gain at z = -1
    gain = (g if a.wave_filter_at in ("both", "master") else 1.0) * (g if a.wave_filter_at in ("both", "slave") else 1.0)

    def gamma(zt: _Rational) -> float:
        zz = float(np.real(zt(-1.0)))
        return (zz - b) / (zz + b)

    return max(abs(gamma(z_m) * gamma(zs) * gain) for zs in z_s.values())


# --------------------------------------------------------------------------------------------------------
# Configuration


#: A gain given once for every task axis, or as a list of one value per axis.
PerAxisPositive = Positive | Annotated[list[Positive], Field(min_length=1)]
PerAxisNonNegative = NonNegative | Annotated[list[NonNegative], Field(min_length=1)]
#: The keys that may be per-axis lists.
_PER_AXIS_KEYS = ("b", "b_s", "k_s", "b_m", "k_m")


def axis_count(cfg) -> int | None:
    """The length of the config's per-axis lists (all equal: the config checks it), or None when every gain
    is one number for all axes."""
    for key in _PER_AXIS_KEYS:
        value = getattr(cfg, key, None)
        if isinstance(value, list):
            return len(value)
    return None


def axis_configs(cfg) -> list:
    """One config per axis with that axis's gains as numbers (``[cfg]`` when no gain is a list): what the
    per-axis parameter entries and the per-axis sampled-loop checks are computed from."""
    n = axis_count(cfg)
    if n is None:
        return [cfg]
    return [cfg.model_copy(update={key: getattr(cfg, key)[i] for key in _PER_AXIS_KEYS
                                   if isinstance(getattr(cfg, key, None), list)}) for i in range(n)]


def check_axes(experiment, d: int) -> None:
    """ConfigError unless the per-axis lists of ``architecture`` (if any) have the task's d entries (for the
    engine to call once it knows d, before any work)."""
    n = axis_count(experiment.architecture)
    if n is not None and n != d:
        keys = [k for k in _PER_AXIS_KEYS if isinstance(getattr(experiment.architecture, k, None), list)]
        raise ConfigError(f"architecture.{keys[0]}: {n} per-axis values for a task of {d} axes")


class _WaveConfig(Strict):
    """Common keys of ``scattering_pf`` / ``scattering_pp`` (``architecture.``).

    Attributes:
        b: characteristic wave impedance [N s/m] (docs/algorithms.md §0: 25); with d task axes one b for
            every axis (b I), or a list of d values, one per axis (docs/algorithms.md §2.6).
        b_s, k_s: slave PD on the desired position, i.e. velocity PI [N s/m], [N/m] (each a number for every
            axis or a per-axis list, as b; the PP master's b_m, k_m and PF's b_m likewise).
        wave_filter_hz: cutoff [Hz] of the first-order low-pass on received waves; absent: no filter.
        wave_filter_at: which received waves it filters: ``both``, ``slave`` (u_s) or ``master`` (v_m).
        impedance_matching: ``none``, ``slave`` (B_s = b) or ``both`` (also the master; see the module doc).
        drift_gain: lambda_d [1/s] of the energy-limited drift correction; 0: off.
        naive_hold: over a lossy channel, re-use the last wave when none arrived (duplicates wave energy:
            not passive; for demonstration only). Default: a missing wave is a zero wave.
    """


    b: PerAxisPositive = 25.0
    b_s: PerAxisNonNegative = 64.0
    k_s: PerAxisNonNegative = 40.0
    wave_filter_hz: Positive | None = None
    wave_filter_at: Literal["both", "slave", "master"] = "both"
    impedance_matching: Literal["none", "slave", "both"] = "none"
    drift_gain: NonNegative = 0.0
    naive_hold: bool = False

    @model_validator(mode="after")
    def _matching_owns_its_gains(self):
        # With matching on, the matched dampings are b by definition: an explicit value would be ignored.
        owned = {"none": (), "slave": ("b_s",), "both": ("b_s", "b_m")}[self.impedance_matching]
        for key in owned:
            if key in self.model_fields_set:
                raise ValueError(f"{key}: set to b by impedance_matching: {self.impedance_matching}; remove it")
        if self.wave_filter_at != "both" and self.wave_filter_hz is None:
            raise ValueError("wave_filter_at: needs wave_filter_hz")
        lengths = {key: len(getattr(self, key)) for key in _PER_AXIS_KEYS
                   if isinstance(getattr(self, key, None), list)}
        if len(set(lengths.values())) > 1:
            raise ValueError("per-axis lists must have one length (one value per task axis): "
                             + ", ".join(f"{key} has {n}" for key, n in lengths.items()))
        return self

    def slave_damping(self) -> float:
        return self.b if self.impedance_matching != "none" else self.b_s

    def master_held_damping(self, dt: float) -> tuple[float, str]:
        """The coupling's damping on the master's sampled velocity, d tau_m / d v_m(k) [N s/m], and its terms."""
        raise NotImplementedError

    def check_experiment(self, experiment) -> None:
        """Reject a ``b`` for which the master's sampled loop cannot be stable (docs/scattering.md).

        The master's actuator and the operator's PID each hold a force proportional to the sampled velocity
        v_m(k) over the sample; their summed damping d must stay below :func:`master_loop_bound`, or the
        master's velocity grows by |alpha - beta d| >= 1 per sample before any wave returns.
        """
        sim, dev, op = experiment.sim, experiment.master, experiment.operator
        if axis_count(self) is not None:  # each axis is one such loop: check every one
            for cfg in axis_configs(self):
                cfg.check_experiment(experiment)
            return
        d, terms = self.master_held_damping(sim.dt)
        pid = pid_gains(op)  # the operator's own held damping on v_m: a PID's kd, a live coupling's B_c
        if pid is not None and pid[2]:
            key = "operator.damping" if op.type == "udp" else "operator.kd"
            d, terms = d + pid[2], f"{terms} + {key}"
        mass, damping, hand = dev.mass, dev.damping, ""
        if op.type == "arm":  # the hand's mass and damper are the master's too in MuJoCo (§8.2)
            mass, damping = mass + op.mass, damping + op.damping
            hand = f", plus the arm's {op.mass:g} kg and {op.damping:g} N s/m"
        bound = master_loop_bound(mass, damping, sim.dt, integrator=sim.integrator, substeps=sim.substeps)
        if d >= bound:
            raise ValueError(
                f"architecture.b: {terms} = {d:.6g} N s/m must be below {bound:.6g} N s/m, the stability bound "
                f"of a force held over sim.dt = {sim.dt:g} s on the master (master.mass = {dev.mass:g} kg, "
                f"master.damping = {dev.damping:g} N s/m{hand}; about 2 M/dt + D); got b = {self.b:g}"
            )

    def master_damping(self) -> float:
        return self.b if self.impedance_matching == "both" else self.b_m  # type: ignore[attr-defined]


class ScatteringPFConfig(_WaveConfig):
    """``architecture.type: scattering_pf``: master velocity in, reflected force out.

    b_m: local damping at the master [N s/m] outside the channel (tau_m = -F_m - b_m xdot_m); 0 by default.
    """

    type: Literal["scattering_pf"]
    b_m: PerAxisNonNegative = 0.0

    def master_held_damping(self, dt: float) -> tuple[float, str]:
        # tau_m = -(b + b_m) v_m - sqrt(2b) v_m(wave): b and the local damping act on v_m(k).
        if self.impedance_matching == "both":
            return 2.0 * self.b, "2 b (b_m = b, impedance_matching: both)"
        return self.b + self.b_m, "b + b_m" if self.b_m else "b"


class ScatteringPPConfig(_WaveConfig):
    """``architecture.type: scattering_pp``: force in at both ends, velocity PI at both ends.

    b_m, k_m: master PD on its desired position x_md [N s/m], [N/m] (docs/algorithms.md §0: 16, 10).
    """

    type: Literal["scattering_pp"]
    b_m: PerAxisNonNegative = 16.0
    k_m: PerAxisNonNegative = 10.0

    def master_held_damping(self, dt: float) -> tuple[float, str]:
        # F_m = (b c_m + G_m sqrt(2b) v_m)/(b + G_m), c_m = B_m v_m + ...: d F_m / d v_m = b B_m/(b + G_m) < B_m.
        bm = self.master_damping()
        return self.b * bm / (self.b + bm + self.k_m * dt), "b B_m/(b + B_m + K_m dt)"



# --------------------------------------------------------------------------------------------------------
# The per-sample laws (compiled once; helpers first: eager compilation needs them defined)

_F1 = types.float64(types.float64, types.float64, types.float64, types.float64)
_F2 = types.float64(types.float64, types.float64)


@njit(_F1)
def low_pass(a, ca, previous, w):
    """First-order wave filter, w_f(k) = a w_f(k-1) + (1 - a) w(k) (``ca`` = 1 - a; a = 0: w_f = w exactly).

    docs/algorithms.md §2.4: |G| <= 1 and it starts at rest, so it only removes wave energy.
    """
    return a * previous + ca * w


@njit(_F2)
def limit_correction(u, delta):
    """u + delta clipped to [-|u|, |u|] [sqrt(W)]: a correction that never adds wave energy
    (docs/algorithms.md §2.4, fix 2)."""
    w = u + delta
    m = abs(u)
    return m if w > m else (-m if w < -m else w)


# Parameter vectors (params). A name marked [a] has one entry per axis when the config gives a per-axis list
# (nb = d entries) and one entry shared by every axis otherwise (nb = 1); nb is read from the row's width.
# Master (7 nb + 4): b [a], sqrt(2b) [a], sqrt(2/b) [a], Ts, filter pole a_m, 1 - a_m, B_m [a] (PF: the
# local damping b_m), K_m [a] (PF: 0), G_m sqrt(2b) [a], b + G_m [a], naive_hold (0/1).
# Slave (8 nb + 4): b, sqrt(2b), sqrt(2/b) [a], Ts, a_s, 1 - a_s, -B_s, K_s, G_s sqrt(2b), b + G_s,
# sqrt(b/2) lambda_d [a], naive_hold.
_M_VEC, _M_SCALAR = 7, 4
_S_VEC, _S_SCALAR = 8, 4
# State rows (Side.state; every entry one per axis): master (v_f, x_md, u_m, x_m), slave (u_f, x_sd, v_s),
# each name d consecutive entries.


@njit(EMIT)
def emit_master(k, w, p, s, meas, tx):
    """The packet (u_m[d], x_m[d], 1) built by the master's last ``act`` (latency 1)."""
    d = meas.shape[1] // 4
    for i in range(d):
        tx[w, i] = s[w, 2 * d + i]
        tx[w, d + i] = s[w, 3 * d + i]
    tx[w, 2 * d] = 1.0


@njit(EMIT)
def emit_slave(k, w, p, s, meas, tx):
    """The packet (v_s[d], 1) built by the slave's last ``act`` (latency 1)."""
    d = meas.shape[1] // 4
    for i in range(d):
        tx[w, i] = s[w, 2 * d + i]
    tx[w, d] = 1.0


@njit(ACT)
def act_master_pf(k, w, p, s, meas, rx, tau, sig):
    """PF master (velocity in), per axis i: F_i = b_i xdot_i + sqrt(2 b_i) v_i, u_i = sqrt(2 b_i) xdot_i + v_i,
    tau_i = -F_i - b_m,i xdot_i [N] (docs/algorithms.md §2.1, §2.6).

    meas = (x_m, v_m, a_m, f_h), each d axes; rx = (v_s[d], fresh) sent N samples ago (a re-delivered one,
    fresh = 0, is a zero wave unless naive_hold); sig = (wave_u_m[d], wave_v_m[d], P_port_m = sum_i F_i xdot_i
    [W]).
    """
    d = meas.shape[1] // 4
    nb = (p.shape[1] - _M_SCALAR) // _M_VEC
    st = 1 if nb > 1 else 0  # per-axis parameters, or one value for every axis
    o = 3 * nb  # Ts, a, 1 - a, then B_m
    a = p[w, o + 1]
    ca = p[w, o + 2]
    use = rx[w, d] != 0.0 or p[w, 7 * nb + 3] != 0.0
    power = 0.0  # an accumulator from 0.0: with d = 1 it is the one product, exactly
    for i in range(d):
        j = st * i
        x = meas[w, i]
        v = meas[w, d + i]
        w_in = rx[w, i] if use else 0.0
        wf = low_pass(a, ca, s[w, i], w_in)
        s[w, i] = wf
        b = p[w, j]
        r = p[w, nb + j]
        f = b * v + r * wf
        u = r * v + wf
        s[w, 2 * d + i] = u
        s[w, 3 * d + i] = x
        tau[w, i] = -f - p[w, o + 3 + j] * v
        sig[w, i] = u
        sig[w, d + i] = wf
        power += f * v
    sig[w, 2 * d] = power


@njit(ACT)
def act_master_pp(k, w, p, s, meas, rx, tau, sig):
    """PP master (force in), per axis: its PD on x_md closed with the decoder (docs/algorithms.md §2.1),

        c_m = B_m xdot_m + K_m (x_m - x_md(k-1)),  F_m = (b c_m + G_m sqrt(2b) v_m) / (b + G_m),
        xdot_md = (F_m - sqrt(2b) v_m)/b,  x_md(k) = x_md(k-1) + Ts xdot_md,  u_m = sqrt(2/b) F_m - v_m,

    tau_m = -F_m [N]. sig = (wave_u_m[d], wave_v_m[d], P_port_m = sum_i F_i xdot_md,i [W], v_md[d] [m/s]).
    """
    d = meas.shape[1] // 4
    nb = (p.shape[1] - _M_SCALAR) // _M_VEC
    st = 1 if nb > 1 else 0
    o = 3 * nb
    dt = p[w, o]
    a = p[w, o + 1]
    ca = p[w, o + 2]
    use = rx[w, d] != 0.0 or p[w, 7 * nb + 3] != 0.0
    power = 0.0
    for i in range(d):
        j = st * i
        x = meas[w, i]
        v = meas[w, d + i]
        w_in = rx[w, i] if use else 0.0
        wf = low_pass(a, ca, s[w, i], w_in)
        s[w, i] = wf
        b = p[w, j]
        xm = s[w, d + i]
        c = p[w, o + 3 + j] * v + p[w, o + 3 + nb + j] * (x - xm)
        f = (b * c + p[w, o + 3 + 2 * nb + j] * wf) / p[w, o + 3 + 3 * nb + j]
        xd = (f - p[w, nb + j] * wf) / b
        s[w, d + i] = xm + dt * xd
        u = p[w, 2 * nb + j] * f - wf
        s[w, 2 * d + i] = u
        s[w, 3 * d + i] = x
        tau[w, i] = -f
        sig[w, i] = u
        sig[w, d + i] = wf
        power += f * xd
        sig[w, 2 * d + 1 + i] = xd
    sig[w, 2 * d] = power


@njit(ACT)
def act_slave(k, w, p, s, meas, rx, tau, sig):
    """Slave (force in), PF and PP, per axis: the filtered, drift-corrected wave u_s into its PD loop closed
    with the decoder (docs/algorithms.md §2.1, §2.4),

        u_s' = limit_correction(u_s, sqrt(b/2) lambda_d (x_m(k-N) - x_sd(k-1)))   (lambda_d > 0 only)
        c_s = -B_s xdot_s + K_s (x_sd(k-1) - x_s),  F_s = (G_s sqrt(2b) u_s + b c_s) / (b + G_s),
        xdot_sd = (sqrt(2b) u_s - F_s)/b,  x_sd(k) = x_sd(k-1) + Ts xdot_sd,  v_s = sqrt(2/b) F_s - u_s,

    tau_s = F_s [N]. meas = (x_s, v_s, a_s, f_e), each d axes; rx = (u_m[d], x_m[d], fresh);
    sig = (wave_u_s[d], wave_v_s[d], v_sd[d], P_port_s = sum_i F_s,i xdot_sd,i [W]).
    """
    d = meas.shape[1] // 4
    nb = (p.shape[1] - _S_SCALAR) // _S_VEC
    st = 1 if nb > 1 else 0
    o = 3 * nb
    dt = p[w, o]
    a = p[w, o + 1]
    ca = p[w, o + 2]
    use = rx[w, 2 * d] != 0.0 or p[w, 8 * nb + 3] != 0.0
    power = 0.0
    for i in range(d):
        j = st * i
        x = meas[w, i]
        v = meas[w, d + i]
        u_in = rx[w, i] if use else 0.0
        u = low_pass(a, ca, s[w, i], u_in)
        s[w, i] = u
        xs = s[w, d + i]
        drift = p[w, o + 3 + 4 * nb + j]
        if drift != 0.0:
            # x_m(k - N); before the first packet u = 0, so the clip keeps the correction at 0.
            u = limit_correction(u, drift * (rx[w, d + i] - xs))
        b = p[w, j]
        c = p[w, o + 3 + j] * v + p[w, o + 3 + nb + j] * (xs - x)
        f = (p[w, o + 3 + 2 * nb + j] * u + b * c) / p[w, o + 3 + 3 * nb + j]
        xd = (p[w, nb + j] * u - f) / b
        s[w, d + i] = xs + dt * xd
        v_out = p[w, 2 * nb + j] * f - u
        s[w, 2 * d + i] = v_out
        tau[w, i] = f
        sig[w, i] = u
        sig[w, d + i] = v_out
        sig[w, 2 * d + i] = xd
        power += f * xd
    sig[w, 3 * d] = power


# --------------------------------------------------------------------------------------------------------
# Once per run (Python): parameters, initial state, derived signals, metrics


def _side_params(cfg, dt: float) -> tuple[list[float], list[float]]:
    """One axis's (p_m, p_s) entries in the 1-DoF layout (``cfg`` with scalar gains: :func:`axis_configs`)."""
    b = cfg.b
    r = math.sqrt(2.0 * b)  # sqrt(2b)
    ir = math.sqrt(2.0 / b)  # sqrt(2/b)
    a = filter_coefficient(cfg.wave_filter_hz, dt)
    a_s = a if cfg.wave_filter_at in ("both", "slave") else 0.0  # a = 0: the filter passes w exactly
    a_m = a if cfg.wave_filter_at in ("both", "master") else 0.0
    naive = 1.0 if cfg.naive_hold else 0.0
    bm = cfg.master_damping()
    km = cfg.k_m if cfg.type == "scattering_pp" else 0.0
    gm = bm + km * dt  # PP: G_m = B_m + K_m Ts
    bs, ks = cfg.slave_damping(), cfg.k_s
    gs = bs + ks * dt  # G_s = B_s + K_s Ts
    p_m = [b, r, ir, dt, a_m, 1.0 - a_m, bm, km, gm * r, b + gm, naive]
    p_s = [b, r, ir, dt, a_s, 1.0 - a_s, -bs, ks, gs * r, b + gs, math.sqrt(b / 2.0) * cfg.drift_gain, naive]
    return p_m, p_s


#: Which entries of the 1-DoF parameter rows are per axis ([a] in the layout above).
_M_AXIS = (True, True, True, False, False, False, True, True, True, True, False)
_S_AXIS = (True, True, True, False, False, False, True, True, True, True, True, False)


def _assemble(rows: list[list[float]], axis: tuple[bool, ...]) -> np.ndarray:
    """The kernel's row from one 1-DoF row per axis: a per-axis entry takes every axis's value in turn (nb
    consecutive entries), a shared one the first axis's (they are equal)."""
    out: list[float] = []
    for i, per_axis in enumerate(axis):
        out.extend([row[i] for row in rows] if per_axis else [rows[0][i]])
    return np.array(out, dtype=float)


def params(experiment) -> tuple[np.ndarray, np.ndarray]:
    """(p_m, p_s) of the kernels (layouts above) from ``experiment.architecture`` and ``sim.dt``.

    One set of entries per axis when the config gives a per-axis list (:func:`axis_configs`; the engine
    checks that its length is the task's d: :func:`check_axes`), else one shared by every axis (the 1-DoF
    row, whatever d). The products G sqrt(2b) and b + G are formed here once, as the laws' closed forms
    group them.
    """
    dt = experiment.sim.dt
    rows = [_side_params(cfg, dt) for cfg in axis_configs(experiment.architecture)]
    return _assemble([m for m, _ in rows], _M_AXIS), _assemble([s for _, s in rows], _S_AXIS)


def reset(experiment, p_m, p_s, s_m, s_s, meas_m, meas_s) -> None:
    """The desired positions start at the devices (no initial drift); filters at rest; the first packets
    carry zero waves (and the master's position). Rows laid out for d axes (d from the state's length)."""
    d = len(s_s) // 3
    s_m[:] = 0.0
    s_s[:] = 0.0
    s_m[d:2 * d] = meas_m[0:d]
    s_m[3 * d:4 * d] = meas_m[0:d]
    s_s[d:2 * d] = meas_s[0:d]


def derive(signals: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    """``E_channel``, ``E_port_m``, ``E_port_s`` [J] (n,), from the finished trace.

    E_channel(k) = Ts sum_{j<=k} (P_port_m - P_port_s)(j) (docs/algorithms.md §2.3, §2.6), summed in
    sample order from the port powers the laws recorded (each summed over the axes); a trace without
    ``P_port_s`` uses F_s . xdot_sd = ``tau_s`` . ``v_sd`` (the slave applies tau_s = F_s; the same product
    for d = 1). Ts = t[1] (a one-sample trace has no Ts: its E_channel is NaN unless both powers are 0).
    ``E_port_m``, ``E_port_s``: :func:`port_energies` from the true positions, the energy the devices
    really exchanged with the coupling, whatever its sensors measured (the joint positions ``q_*`` when
    the trace's ``tau_*`` are joint torques).
    """
    t, p_m = signals["t"], signals["P_port_m"]
    if "P_port_s" in signals:
        p_s = signals["P_port_s"]
    else:
        p_s = signals["tau_s"] * signals["v_sd"]
        p_s = p_s if p_s.ndim == 1 else _sum_axes(p_s)
    p_net = p_m - p_s
    if len(t) > 1:
        dt = t[1]
    else:
        dt = 0.0 if not np.any(p_net) else float("nan")
    # add.accumulate runs left to right: the same sums as E(k) = E(k-1) + Ts (P_m - P_s)(k), E(-1) = 0.
    energy = np.cumsum(np.concatenate([[0.0], dt * p_net]))[1:]
    e_m, e_s = port_energies(signals["tau_m"], _positions(signals, "m"), signals["tau_s"], _positions(signals, "s"))
    return {"E_channel": energy, "E_port_m": e_m, "E_port_s": e_s}


def metrics(experiment, signals: dict[str, np.ndarray]) -> dict[str, float]:
    """``min_channel_energy``: min over k of the sampled channel energy ``E_channel`` [J].

    ``min_port_energy``: min over k of E_port_m(k) - E_port_s(k), the net energy the coupling took from
    the two devices [J] (:func:`derive`: from the *true* positions of the trace); ``E_port_m``,
    ``E_port_s``: their final values [J]. Below 0 the coupling has given the devices more energy
    than it took from them: the sampled loop generated it. ``wave_nyquist_gain``: :func:`nyquist_gain`
    of the experiment [-] (above 1 a wave grows on each round trip at Nyquist).
    """
    e = signals["E_channel"]
    if not len(e):
        return {"min_channel_energy": float("nan")}
    e_m, e_s = signals["E_port_m"], signals["E_port_s"]
    return {
        "min_channel_energy": float(np.min(e)),
        "min_port_energy": float(np.min(e_m - e_s)),
        "E_port_m": float(e_m[-1]),
        "E_port_s": float(e_s[-1]),
        "wave_nyquist_gain": float(nyquist_gain(experiment)),
    }


_MASTER_STATE = ("v_f", "x_md", "u_m", "x_m")
_SLAVE_STATE = ("u_f", "x_sd", "v_s")
_SLAVE = Side(emit=emit_slave, act=act_slave, state=_SLAVE_STATE,
              signals=("wave_u_s", "wave_v_s", "v_sd", "P_port_s"), vector_state=_SLAVE_STATE,
              vector_signals=("wave_u_s", "wave_v_s", "v_sd"))
_PACKET_MS = Packet(("u", "x", "fresh"), summed=("fresh",), vector=("u", "x"))
_PACKET_SM = Packet(("v", "fresh"), summed=("fresh",), vector=("v",))
_EXAMPLE = {"channel": {"delay": 10}}


def _spec(name: str, config: type, summary: str, master: Side) -> CouplingSpec:
    return CouplingSpec(name=name, config=config, summary=summary, master=master, slave=_SLAVE,
                        packet_ms=_PACKET_MS, packet_sm=_PACKET_SM, params=params, latency=1,
                        loss_policy="hold", reset=reset, derived_signals=("E_channel", "E_port_m", "E_port_s"),
                        derive=derive, metrics=metrics, example=_EXAMPLE)


SCATTERING_PF = register(_spec(
    "scattering_pf", ScatteringPFConfig, "Niemeyer-Slotine wave variables, position-force",
    Side(emit=emit_master, act=act_master_pf, state=_MASTER_STATE, signals=("wave_u_m", "wave_v_m", "P_port_m"),
         vector_state=_MASTER_STATE, vector_signals=("wave_u_m", "wave_v_m"))))
SCATTERING_PP = register(_spec(
    "scattering_pp", ScatteringPPConfig, "Niemeyer-Slotine wave variables, position-position",
    Side(emit=emit_master, act=act_master_pp, state=_MASTER_STATE,
         signals=("wave_u_m", "wave_v_m", "P_port_m", "v_md"), vector_state=_MASTER_STATE,
         vector_signals=("wave_u_m", "wave_v_m", "v_md"))))
