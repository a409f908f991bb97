"""Hybrid two-port analysis of the four-channel family (four_channel, pp, pf).

Everything is evaluated with plain numpy at s = jω (continuous time) or z = exp(jω T_s) (discrete time,
the simulator's sampled loop); no python-control.

**Loop equations** (docs/algorithms.md §0, §1.1). Plants ``Z_m v_m = f_h + tau_m`` and
``Z_s v_s = tau_s - f_e`` with ``Z = M s + D``; control laws with the remote quantities delayed by the
channel, ``d = exp(-s T)``, ``T = channel.delay * sim.dt`` (each way)::

    tau_m = -C_m v_m - d C_4 v_s + C_mf f_h - d C_2 f_e
    tau_s = -C_s v_s + d C_1 v_m + d C_3 f_h - C_sf f_e

so the delay enters exactly as ``C_1..C_4 -> d C_1..d C_4`` (the four channels, i.e. the remote quantities
of each side's law); ``Z``, ``C_m``, ``C_s``, ``C_mf``, ``C_sf`` are local and undelayed. These effective
operators are collected in :class:`ChannelOperators`, and every matrix below is a closed form in them.

**Lawrence hybrid (immittance) matrix** (seed §2.2, docs/algorithms.md §1.3, verified there with sympy)::

    [f_h; -v_s] = H̄ [v_m; f_e],   Δ = (1+C_mf) Z_cs - C_3 C_4,   Z_cm = Z_m + C_m, Z_cs = Z_s + C_s
    H̄11 = (Z_cm Z_cs + C_1 C_4)/Δ          H̄12 = (C_2 Z_cs - C_4 (1+C_sf))/Δ
    H̄21 = -(C_1 (1+C_mf) + C_3 Z_cm)/Δ     H̄22 = ((1+C_sf)(1+C_mf) - C_2 C_3)/Δ

Ideal (perfect transparency): H̄ = [[0, 1], [-1, 0]].

**The seed's "Hannaford" matrix** (seed §2.3) ``[f_h; v_m] = H [v_s; -f_e]`` is a *chain* (ABCD) form,
ideal ``[[0, -1], [1, 0]]``; it follows from H̄ by (docs/algorithms.md §1.3)::

    H11 = -H̄11/H̄21,  H12 = det H̄/H̄21,  H21 = -1/H̄21,  H22 = H̄22/H̄21

**Transmitted impedance** with an environment ``f_e = Z_e v_s``, ``Z_e = B_e + K_e/s``::

    Z_t = f_h / v_m = (H̄11 + det H̄ Z_e) / (1 + H̄22 Z_e)

**Llewellyn's absolute stability** (Llewellyn 1952; Hashtrudi-Zaad & Salcudean 2001; docs/algorithms.md §1.4)
on H̄ (never on the chain form): (1) H̄11, H̄22 have no poles in the open right half plane (discrete: outside
the unit disc) and boundary poles are simple with real positive residue (discrete: residue r at p with
r/p real positive, the image of the continuous condition under the bilinear map); (2) Re H̄11 >= 0,
Re H̄22 >= 0; (3) ``η = (2 Re H̄11 Re H̄22 - Re(H̄12 H̄21)) / |H̄12 H̄21| >= 1`` for every ω.
Condition (1) is checked on the rational function itself: numerator and denominator polynomials of H̄11
and H̄22 (in s, or in z) are built exactly from the gains, common roots are cancelled, and the remaining
denominator roots are the poles (:class:`PoleCheck`). Conditions (2), (3) are checked on the frequency grid.
In continuous time with a delay the entries are not rational (exp(-sT)); the pole condition is then taken
from the discrete-time model of the same loop, where the delay is the exact z^-N (``PoleCheck.domain``).

**Discrete time** (the simulator's loop, docs/algorithms.md §0): each device is integrated exactly under a
zero-order hold, so with ``e = exp(-D T_s / M)``, ``b = (1 - e)/D`` the held force u(k) gives
``v(k+1) = e v(k) + b u(k)`` and ``x(k+1) = x(k) + α v(k) + β u(k)`` (``α = M(1-e)/D``,
``β = (T_s - α)/D``; ``D = 0``: ``b = T_s/M``, ``α = T_s``, ``β = T_s²/2M``). Hence, on velocity,
``Z^d(z) = (z - e)/b`` and the position operator ``Q(z) = X/V = (α + β (z - e)/b)/(z - 1)``; accelerations
are backward differences ``(1 - z^-1)/T_s``. :meth:`PlantDiscretization.mujoco` gives the map of the
simulator's MuJoCo integrator instead (implicit joint damping, semi-implicit position; checked against
``mj_step``), which :func:`analyze_experiment` uses. An operator ``mass s + damping + stiffness/s`` acting on a
side's velocity becomes ``mass (1 - z^-1)/T_s + damping + stiffness Q(z)``. The remote quantities are
delayed ``z^-N`` and the slave's force sensor delivers the previous sample (``z^-1`` on every f_e the
controllers read: C_2 and C_sf). The port variables are the sampled sequences (forces held over a sample).

Sources: Lawrence, "Stability and transparency in bilateral teleoperation", IEEE TRA 9(5), 1993;
Hashtrudi-Zaad & Salcudean, IJRR 20(6), 2001; Llewellyn, Proc. IRE 40(3), 1952; the seed report §1-2.3.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Literal

import numpy as np

from teleop_mj.analysis.discrete import PlantDiscretization
from teleop_mj.analysis.rational import _Rational
from teleop_mj.core.couplings.four_channel import FourChannelGains, Impedance, gains_of
from teleop_mj.config.schema import pid_gains
from teleop_mj.errors import ConfigError

__all__ = [
    "LAWRENCE_IDEAL",
    "CHAIN_IDEAL",
    "Domain",
    "PortVelocity",
    "PlantDiscretization",
    "ChannelOperators",
    "PoleCheck",
    "Llewellyn",
    "HybridAnalysis",
    "frequency_grid",
    "HYBRID_ARCHITECTURES",
    "check_experiment",
    "channel_operators",
    "lawrence_matrix",
    "chain_from_lawrence",
    "lawrence_from_chain",
    "transmitted_impedance",
    "environment_impedance",
    "pole_check",
    "llewellyn",
    "analyze",
    "analyze_experiment",
    "contact_loop_poles",
]

Domain = Literal["continuous", "discrete"]
PortVelocity = Literal["sample", "mean"]

#: Ideal Lawrence hybrid matrix [f_h; -v_s] = H̄ [v_m; f_e] (perfect transparency).
LAWRENCE_IDEAL = np.array([[0.0, 1.0], [-1.0, 0.0]])
#: Ideal seed "Hannaford" chain matrix [f_h; v_m] = H [v_s; -f_e].
CHAIN_IDEAL = np.array([[0.0, -1.0], [1.0, 0.0]])

_ROOT_TOL = 1e-6  # relative distance under which a numerator root cancels a denominator root
_BOUNDARY_TOL = 1e-9  # |Re p| (continuous) or ||p| - 1| (discrete) under which a pole is on the boundary
_ETA_TOL = 1e-9  # η >= 1 - tol counts as η >= 1 (the ideal two-port is exactly marginal)


# --------------------------------------------------------------------------------------------------------
# Operators


@dataclass(frozen=True)
class ChannelOperators:
    """The effective operators of the loop at each frequency, delays and latencies included.

    ``c1..c4`` carry the channel delay (continuous ``exp(-jωT)``, discrete ``z^-N``); in discrete time the
    controllers' f_e terms (``c2``, ``c_sf``) also carry the force-sensor latency. Every array is complex,
    shape (n,). Units: impedances [N s/m]; c2, c3, c_mf, c_sf dimensionless.

    Attributes:
        omega: angular frequency [rad/s], shape (n,).
        domain: ``continuous`` (s = jω) or ``discrete`` (z = exp(jω dt)).
        dt: sample time [s] (discrete) or None.
        delay: one-way channel delay [s].
        port_velocity: ``sample`` (the port flows are v(k)) or ``mean`` ((x(k+1) - x(k))/dt); continuous: ``sample``.
        w_m, w_s: V/V̄ of each side (ones unless ``mean``); H̄ is mapped to the mean-velocity ports by
            H̄11 W_m, H̄12, H̄21 W_m/W_s, H̄22/W_s.
    """

    omega: np.ndarray
    domain: Domain
    dt: float | None
    delay: float
    z_m: np.ndarray
    z_s: np.ndarray
    c_m: np.ndarray
    c_s: np.ndarray
    c1: np.ndarray
    c2: np.ndarray
    c3: np.ndarray
    c4: np.ndarray
    c_mf: np.ndarray
    c_sf: np.ndarray
    port_velocity: PortVelocity = "sample"
    w_m: np.ndarray | None = None
    w_s: np.ndarray | None = None


def _imp_s(c: Impedance) -> _Rational:
    """mass s + damping + stiffness/s as a rational function of s."""
    return _Rational([c.mass, c.damping, c.stiffness], [1.0, 0.0])


def _imp_z(c: Impedance, q: _Rational, dt: float) -> _Rational:
    """mass (1 - z^-1)/dt + damping + stiffness Q(z) as a rational function of z."""
    return _Rational([c.mass / dt, -c.mass / dt], [1.0, 0.0]) + c.damping + c.stiffness * q


def _shift(n: int) -> _Rational:
    """z^-n."""
    return _Rational([1.0], np.r_[1.0, np.zeros(n)])


def _rational_operators(
    gains: FourChannelGains,
    *,
    domain: Domain,
    dt: float | None = None,
    delay_samples: int = 0,
    slave_force_latency: int = 1,
    port_velocity: PortVelocity = "sample",
    plants: tuple[PlantDiscretization, PlantDiscretization] | None = None,
) -> dict[str, Any]:
    """The loop operators as exact rational functions of s (no delay) or z (delay z^-N)."""
    g = gains
    if domain == "continuous":
        if delay_samples:
            raise ValueError("continuous-time operators are rational only without delay")
        ops = {k: _imp_s(getattr(g, k)) for k in ("z_m", "z_s", "c_m", "c_s", "c1", "c4")}
        ops.update(c2=_Rational([g.c2]), c3=_Rational([g.c3]), c_mf=_Rational([g.c_mf]), c_sf=_Rational([g.c_sf]))
        return ops
    assert dt is not None
    pm, ps = plants or (
        PlantDiscretization.zoh(g.z_m.mass, g.z_m.damping, dt), PlantDiscretization.zoh(g.z_s.mass, g.z_s.damping, dt)
    )
    qm, qs = pm.position(), ps.position()
    d, lat = _shift(delay_samples), _shift(slave_force_latency)
    ports = {"w_m": pm.sample_over_mean(dt), "w_s": ps.sample_over_mean(dt)} if port_velocity == "mean" else {}
    return ports | {
        "z_m": pm.impedance(),
        "z_s": ps.impedance(),
        "c_m": _imp_z(g.c_m, qm, dt),  # acts on v_m
        "c_s": _imp_z(g.c_s, qs, dt),  # acts on v_s
        "c1": d * _imp_z(g.c1, qm, dt),  # slave law, on the remote v_m
        "c4": d * _imp_z(g.c4, qs, dt),  # master law, on the remote v_s
        "c2": d * lat * g.c2,  # master law, on the remote measured f_e
        "c3": d * g.c3,  # slave law, on the remote f_h
        "c_mf": _Rational([g.c_mf]),
        "c_sf": lat * g.c_sf,  # slave law, on the local measured f_e
    }


def channel_operators(
    gains: FourChannelGains,
    omega: np.ndarray,
    *,
    domain: Domain = "continuous",
    dt: float | None = None,
    delay_samples: int = 0,
    slave_force_latency: int = 1,
    port_velocity: PortVelocity = "sample",
    plants: tuple[PlantDiscretization, PlantDiscretization] | None = None,
) -> ChannelOperators:
    """Evaluate the loop operators at s = jω or z = exp(jω dt).

    Args:
        gains: the two-port's transfer functions (:func:`teleop_mj.core.couplings.four_channel.gains_of`).
        omega: angular frequencies [rad/s], shape (n,), > 0 (discrete: < π/dt).
        domain: ``continuous`` or ``discrete``.
        dt: sample time [s]; required for ``discrete`` and whenever ``delay_samples > 0``.
        delay_samples: one-way channel delay N [samples]; T = N dt.
        slave_force_latency: samples between the wall force and the controllers' reading of it (discrete
            only; the simulator's force sensor delivers the previous sample: 1).
        port_velocity: discrete only. ``sample``: the port flows are the sampled velocities v(k) (what the
            simulator records; use it to compare with identification). ``mean``: the mean velocity of the
            sample, (x(k+1) - x(k))/dt, which pairs with the held force so that f(k) (x(k+1) - x(k)) is the
            exact work of the sample (docs/algorithms.md §0) -- the energy-consistent ports for Llewellyn's test.
            With ``sample`` a passive mass already looks active near Nyquist (half-sample misalignment).
        plants: discrete only, (master, slave) one-sample maps; default the exact ZOH of Z_m, Z_s
            (:meth:`PlantDiscretization.mujoco` gives the simulator's integrator).

    Returns:
        :class:`ChannelOperators`, every array complex with shape (n,).

    Raises:
        ValueError: non-positive or non-finite ω, ω at or beyond Nyquist, missing dt, negative delay.
    """
    omega = np.atleast_1d(np.asarray(omega, dtype=float))
    if omega.ndim != 1 or not np.all(np.isfinite(omega)) or np.any(omega <= 0):
        raise ValueError("omega: must be a 1-D array of finite frequencies > 0")
    if delay_samples < 0 or slave_force_latency < 0:
        raise ValueError(f"delay_samples, slave_force_latency: must be >= 0 (got {delay_samples}, {slave_force_latency})")
    if port_velocity not in ("sample", "mean") or (port_velocity == "mean" and domain != "discrete"):
        raise ValueError(f"port_velocity: 'sample', or 'mean' in discrete time (got {port_velocity!r})")
    if (domain == "discrete" or delay_samples) and (dt is None or not dt > 0):
        raise ValueError(f"dt: a positive sample time is required (got {dt})")
    ones = np.ones_like(omega, dtype=complex)
    if domain == "continuous":
        g = gains
        s = 1j * omega
        d = np.exp(-s * delay_samples * dt) if delay_samples else ones
        vals = {
            "z_m": g.z_m(s), "z_s": g.z_s(s), "c_m": g.c_m(s), "c_s": g.c_s(s),
            "c1": d * g.c1(s), "c4": d * g.c4(s), "c2": d * g.c2, "c3": d * g.c3,
            "c_mf": g.c_mf * ones, "c_sf": g.c_sf * ones,
        }
        delay = delay_samples * dt if delay_samples else 0.0
    elif domain == "discrete":
        if np.any(omega * dt >= np.pi):
            raise ValueError(f"omega: must be below the Nyquist frequency pi/dt = {np.pi / dt:.6g} rad/s")
        z = np.exp(1j * omega * dt)
        rat = _rational_operators(
            gains, domain="discrete", dt=dt, delay_samples=delay_samples, slave_force_latency=slave_force_latency,
            port_velocity=port_velocity, plants=plants,
        )
        vals = {k: r(z) * ones for k, r in rat.items()}
        delay = delay_samples * dt
    else:
        raise ValueError(f"domain: must be 'continuous' or 'discrete' (got {domain!r})")
    return ChannelOperators(omega=omega, domain=domain, dt=dt, delay=delay, port_velocity=port_velocity, **vals)


# --------------------------------------------------------------------------------------------------------
# Matrices


def _lawrence_entries(o: Any) -> tuple[Any, Any, Any, Any]:
    """Closed form of H̄ (seed §2.2); works on complex arrays and on :class:`_Rational` alike."""
    zcm = o["z_m"] + o["c_m"]
    zcs = o["z_s"] + o["c_s"]
    one_mf, one_sf = 1.0 + o["c_mf"], 1.0 + o["c_sf"]
    c1, c2, c3, c4 = o["c1"], o["c2"], o["c3"], o["c4"]
    delta = one_mf * zcs - c3 * c4
    h11 = (zcm * zcs + c1 * c4) / delta
    h12 = (c2 * zcs - c4 * one_sf) / delta
    h21 = -(c1 * one_mf + c3 * zcm) / delta
    h22 = (one_sf * one_mf - c2 * c3) / delta
    if o.get("w_m") is not None:  # mean-velocity ports: v = W v̄ on each side
        w_m, w_s = o["w_m"], o["w_s"]
        h11, h21, h22 = h11 * w_m, h21 * w_m / w_s, h22 / w_s
    return h11, h12, h21, h22


def lawrence_matrix(ops: ChannelOperators) -> np.ndarray:
    """Lawrence hybrid matrix H̄(jω): [f_h; -v_s] = H̄ [v_m; f_e].

    Returns:
        complex array (n, 2, 2); units [[N s/m, -], [-, m/(N s)]].
    """
    o = {k: getattr(ops, k) for k in ("z_m", "z_s", "c_m", "c_s", "c1", "c2", "c3", "c4", "c_mf", "c_sf", "w_m", "w_s")}
    h11, h12, h21, h22 = _lawrence_entries(o)
    return np.stack([np.stack([h11, h12], -1), np.stack([h21, h22], -1)], -2)


def chain_from_lawrence(hbar: np.ndarray) -> np.ndarray:
    """The seed's "Hannaford" chain matrix H from H̄: [f_h; v_m] = H [v_s; -f_e].

    H11 = -H̄11/H̄21, H12 = det H̄/H̄21, H21 = -1/H̄21, H22 = H̄22/H̄21 (docs/algorithms.md §1.3).

    Args:
        hbar: (n, 2, 2) complex. Returns: (n, 2, 2) complex; undefined (inf/nan) where H̄21 = 0.
    """
    h11, h12, h21, h22 = hbar[..., 0, 0], hbar[..., 0, 1], hbar[..., 1, 0], hbar[..., 1, 1]
    det = h11 * h22 - h12 * h21
    with np.errstate(divide="ignore", invalid="ignore"):
        out = np.stack([np.stack([-h11 / h21, det / h21], -1), np.stack([-1.0 / h21, h22 / h21], -1)], -2)
    return out


def lawrence_from_chain(h: np.ndarray) -> np.ndarray:
    """Inverse of :func:`chain_from_lawrence` (same identities solved for H̄), shapes (n, 2, 2).

    H̄21 = -1/H21, H̄11 = H11/H21, H̄22 = -H22/H21, det H̄ = -H12/H21, H̄12 = (H̄11 H̄22 - det H̄)/H̄21.
    """
    c11, c12, c21, c22 = h[..., 0, 0], h[..., 0, 1], h[..., 1, 0], h[..., 1, 1]
    with np.errstate(divide="ignore", invalid="ignore"):
        b21 = -1.0 / c21
        b11 = -c11 * b21
        b22 = c22 * b21
        det = c12 * b21
        b12 = (b11 * b22 - det) / b21
    return np.stack([np.stack([b11, b12], -1), np.stack([b21, b22], -1)], -2)


def environment_impedance(omega: np.ndarray, *, damping: float, stiffness: float) -> np.ndarray:
    """Z_e(jω) = B_e + K_e/(jω) [N s/m], shape (n,) (continuous time; the discrete form uses Q_s(z))."""
    omega = np.asarray(omega, dtype=float)
    return damping + stiffness / (1j * omega)


def transmitted_impedance(hbar: np.ndarray, ze: np.ndarray | None) -> np.ndarray:
    """Z_t = f_h/v_m = (H̄11 + det H̄ Z_e)/(1 + H̄22 Z_e) [N s/m], shape (n,); Z_e None: free slave (H̄11)."""
    h11, h12, h21, h22 = hbar[..., 0, 0], hbar[..., 0, 1], hbar[..., 1, 0], hbar[..., 1, 1]
    if ze is None:
        return h11.copy()
    det = h11 * h22 - h12 * h21
    return (h11 + det * ze) / (1.0 + h22 * ze)


# --------------------------------------------------------------------------------------------------------
# Llewellyn


@dataclass(frozen=True)
class PoleCheck:
    """Llewellyn condition (1) on H̄11 and H̄22.

    Attributes:
        domain: the variable the poles live in (``continuous``: s, ``discrete``: z).
        poles_h11, poles_h22: poles after cancelling common numerator roots, complex (k,).
        unstable: poles strictly outside (Re s > tol, |z| > 1 + tol).
        boundary_ok: every boundary pole is simple with a real positive residue (r, or r/p in z).
        ok: no unstable pole and ``boundary_ok``.
    """

    domain: Domain
    poles_h11: np.ndarray
    poles_h22: np.ndarray
    unstable: np.ndarray
    boundary_ok: bool
    ok: bool


def _roots(p: np.ndarray) -> tuple[float, np.ndarray]:
    p = np.trim_zeros(np.asarray(p, dtype=float), "f")
    scale = np.max(np.abs(p)) if p.size else 0.0
    if scale == 0.0:
        return 0.0, np.array([], dtype=complex)
    p = p / scale
    nz = np.nonzero(np.abs(p) > 1e-13)[0]
    p = p[nz[0]:] if nz.size else p
    return float(p[0] * scale), np.roots(p).astype(complex)


def _vanishes(p: np.ndarray, x: float) -> bool:
    """p(x) == 0 up to rounding: |p(x)| <= 1e-9 sum |p_i| |x|^i."""
    return bool(p.size > 1 and abs(np.polyval(p, x)) <= 1e-9 * np.polyval(np.abs(p), abs(x)))


def _deflate(num: np.ndarray, den: np.ndarray, points: tuple[float, ...]) -> tuple[np.ndarray, np.ndarray]:
    """Divide (x - r) out of num and den for every common root r among ``points``, as often as it repeats.

    The operators' only singular points are known exactly (s = 0; z = 0, z = 1 and the mean-velocity lag),
    and the rational arithmetic multiplies denominators instead of taking their LCM, so these factors
    appear many times in both polynomials. Cancelling them by exact synthetic division avoids computing
    the roots of a high-multiplicity cluster (which np.roots would scatter by eps^(1/k)).
    """
    for r in points:
        while _vanishes(num, r) and _vanishes(den, r):
            num = np.polydiv(num, [1.0, -r])[0]
            den = np.polydiv(den, [1.0, -r])[0]
    return num, den


def _reduced(r: _Rational, points: tuple[float, ...] = ()) -> tuple[float, np.ndarray, np.ndarray]:
    """(gain, zeros, poles) of num/den after cancelling common roots: first the known ``points`` exactly
    (:func:`_deflate`), then any remaining pair closer than the relative tolerance _ROOT_TOL."""
    kn, _ = _roots(r.num)
    if kn == 0.0:  # identically zero: no poles
        return 0.0, np.array([], dtype=complex), np.array([], dtype=complex)
    num, den = _deflate(np.trim_zeros(r.num, "f"), np.trim_zeros(r.den, "f"), points)
    kn, zeros = _roots(num)
    kd, poles = _roots(den)
    zeros = list(zeros)
    kept = []
    for p in poles:
        if zeros:
            dist = np.abs(np.asarray(zeros) - p)
            i = int(np.argmin(dist))
            if dist[i] <= _ROOT_TOL * (1.0 + abs(p)):
                zeros.pop(i)
                continue
        kept.append(p)
    gain = kn / kd if kd else np.inf
    return gain, np.asarray(zeros, dtype=complex), np.asarray(kept, dtype=complex)


def _boundary_ok(gain: float, zeros: np.ndarray, poles: np.ndarray, domain: Domain) -> bool:
    on = np.abs(poles.real) <= _BOUNDARY_TOL * (1 + np.abs(poles)) if domain == "continuous" else (
        np.abs(np.abs(poles) - 1.0) <= _BOUNDARY_TOL
    )
    for i in np.nonzero(on)[0]:
        p = poles[i]
        others = np.delete(poles, i)
        if np.any(np.abs(others - p) <= _ROOT_TOL * (1 + abs(p))):
            return False  # multiple pole on the boundary
        residue = gain * np.prod(p - zeros) / np.prod(p - others)
        if domain == "discrete":
            residue = residue / p
        if not (residue.real > 0 and abs(residue.imag) <= 1e-6 * abs(residue)):
            return False
    return True


def pole_check(
    gains: FourChannelGains,
    *,
    domain: Domain = "continuous",
    dt: float | None = None,
    delay_samples: int = 0,
    slave_force_latency: int = 1,
    port_velocity: PortVelocity = "sample",
    plants: tuple[PlantDiscretization, PlantDiscretization] | None = None,
) -> PoleCheck:
    """Llewellyn condition (1) from the exact rational H̄11(·), H̄22(·) (s, or z with the delay z^-N).

    Raises:
        ValueError: continuous time with a delay (not rational; use ``domain="discrete"``).
    """
    rat = _rational_operators(
        gains, domain=domain, dt=dt, delay_samples=delay_samples, slave_force_latency=slave_force_latency,
        port_velocity=port_velocity, plants=plants,
    )
    h11, _, _, h22 = _lawrence_entries(rat)
    points: tuple[float, ...] = (0.0,)
    if domain == "discrete":
        points = (0.0, 1.0) + tuple(float(np.roots(rat[k].den)[0].real) for k in ("w_m", "w_s") if k in rat)
    red11, red22 = _reduced(h11, points), _reduced(h22, points)
    poles = np.concatenate([red11[2], red22[2]])
    if domain == "continuous":
        unstable = poles[poles.real > _BOUNDARY_TOL * (1 + np.abs(poles))]
    else:
        unstable = poles[np.abs(poles) > 1.0 + _BOUNDARY_TOL]
    bok = _boundary_ok(*red11, domain) and _boundary_ok(*red22, domain)
    return PoleCheck(
        domain=domain, poles_h11=red11[2], poles_h22=red22[2], unstable=unstable, boundary_ok=bok,
        ok=bool(unstable.size == 0 and bok),
    )


@dataclass(frozen=True)
class Llewellyn:
    """Llewellyn's absolute-stability test of H̄ on a frequency grid.

    Attributes:
        omega: grid [rad/s], shape (n,).
        eta: η(ω) = (2 Re H̄11 Re H̄22 - Re(H̄12 H̄21)) / |H̄12 H̄21| [-], shape (n,) (inf where H̄12 H̄21 = 0).
        eta_min: min η over the grid. omega_min: where it occurs [rad/s].
        re_h11_min, re_h22_min: min Re H̄11 [N s/m], min Re H̄22 [m/(N s)] over the grid (condition 2).
        poles: condition (1), or None when not checked.
        absolutely_stable: all three conditions hold (η >= 1 - 1e-9; Re >= -1e-12 scale).
        marginal: absolutely stable with η_min within 1e-6 of 1 (e.g. the ideal two-port, η ≡ 1).
    """

    omega: np.ndarray
    eta: np.ndarray
    eta_min: float
    omega_min: float
    re_h11_min: float
    re_h22_min: float
    poles: PoleCheck | None
    absolutely_stable: bool
    marginal: bool


def llewellyn(hbar: np.ndarray, omega: np.ndarray, *, poles: PoleCheck | None = None) -> Llewellyn:
    """Evaluate Llewellyn's criterion on H̄ (n, 2, 2) at ``omega`` (n,) [rad/s].

    ``absolutely_stable`` needs ``poles.ok`` when a :class:`PoleCheck` is given; without one only the
    frequency conditions (2), (3) decide (the caller must then know H̄11, H̄22 are stable).
    """
    h11, h12, h21, h22 = hbar[:, 0, 0], hbar[:, 0, 1], hbar[:, 1, 0], hbar[:, 1, 1]
    p = h12 * h21
    num = 2.0 * h11.real * h22.real - p.real
    with np.errstate(divide="ignore", invalid="ignore"):
        eta = np.where(np.abs(p) > 0, num / np.abs(p), np.where(num >= 0, np.inf, -np.inf))
    i = int(np.nanargmin(eta))
    scale11 = max(np.max(np.abs(h11)), 1e-300)
    scale22 = max(np.max(np.abs(h22)), 1e-300)
    re_ok = bool(np.min(h11.real) >= -1e-12 * scale11 and np.min(h22.real) >= -1e-12 * scale22)
    eta_ok = bool(np.all(eta >= 1.0 - _ETA_TOL))
    stable = re_ok and eta_ok and (poles is None or poles.ok)
    return Llewellyn(
        omega=np.asarray(omega, dtype=float), eta=eta, eta_min=float(eta[i]), omega_min=float(omega[i]),
        re_h11_min=float(np.min(h11.real)), re_h22_min=float(np.min(h22.real)), poles=poles,
        absolutely_stable=stable, marginal=bool(stable and abs(eta[i] - 1.0) <= 1e-6),
    )


# --------------------------------------------------------------------------------------------------------
# One call


@dataclass(frozen=True)
class HybridAnalysis:
    """Everything the ``hybrid`` command reports for one configuration.

    Attributes:
        frequency_hz: grid [Hz], shape (n,). omega: 2π frequency_hz [rad/s].
        operators: the evaluated loop operators (domain, dt and delay included).
        lawrence: H̄, (n, 2, 2) complex. hannaford: the seed's chain H, (n, 2, 2) complex.
        ze: environment impedance [N s/m], (n,), or None (free slave).
        zt: transmitted impedance [N s/m], (n,).
        lawrence_error, hannaford_error: |H̄ - H̄_ideal|, |H - H_ideal| per entry, (n, 2, 2) real.
        zt_error: |Z_t - Z_e| / |Z_e| [-], (n,), or None without an environment.
        llewellyn: the absolute-stability verdict.
    """

    frequency_hz: np.ndarray
    omega: np.ndarray
    operators: ChannelOperators
    lawrence: np.ndarray
    hannaford: np.ndarray
    ze: np.ndarray | None
    zt: np.ndarray
    lawrence_error: np.ndarray
    hannaford_error: np.ndarray
    zt_error: np.ndarray | None
    llewellyn: Llewellyn


def frequency_grid(*, fmin: float, fmax: float, points: int) -> np.ndarray:
    """Log-spaced grid [Hz], shape (points,). Raises ValueError unless 0 < fmin < fmax and points >= 2."""
    if not (np.isfinite(fmin) and np.isfinite(fmax) and 0 < fmin < fmax):
        raise ValueError(f"fmin, fmax: need 0 < fmin < fmax (got {fmin}, {fmax})")
    if points < 2:
        raise ValueError(f"points: need at least 2 (got {points})")
    return np.logspace(np.log10(fmin), np.log10(fmax), int(points))


def analyze(
    gains: FourChannelGains,
    frequency_hz: np.ndarray,
    *,
    domain: Domain = "continuous",
    dt: float | None = None,
    delay_samples: int = 0,
    slave_force_latency: int = 1,
    port_velocity: PortVelocity | None = None,
    plants: tuple[PlantDiscretization, PlantDiscretization] | None = None,
    environment: tuple[float, float] | None = None,
) -> HybridAnalysis:
    """H̄, H, Z_t, transparency errors and Llewellyn's verdict on a grid.

    Args:
        gains: the two-port's transfer functions.
        frequency_hz: grid [Hz], shape (n,).
        domain: ``continuous`` (s = jω, delay exp(-jωT)) or ``discrete`` (z = exp(jω dt), the sampled loop).
        dt: sample time [s] (discrete, or any delay).
        delay_samples: one-way channel delay [samples].
        slave_force_latency: discrete only, see :func:`channel_operators`.
        port_velocity: discrete only, see :func:`channel_operators`; default ``mean`` in discrete time
            (energy-consistent ports for Llewellyn), ``sample`` in continuous time.
        plants: discrete only, see :func:`channel_operators`.
        environment: (B_e [N s/m], K_e [N/m]) for Z_e, or None (free slave).
    """
    f = np.atleast_1d(np.asarray(frequency_hz, dtype=float))
    omega = 2.0 * np.pi * f
    if port_velocity is None:
        port_velocity = "mean" if domain == "discrete" else "sample"
    ops = channel_operators(
        gains, omega, domain=domain, dt=dt, delay_samples=delay_samples, slave_force_latency=slave_force_latency,
        port_velocity=port_velocity, plants=plants,
    )
    hbar = lawrence_matrix(ops)
    chain = chain_from_lawrence(hbar)
    if environment is None:
        ze = None
    elif domain == "continuous":
        ze = environment_impedance(omega, damping=environment[0], stiffness=environment[1])
    else:
        # f_e(k) = B_e v_s(k) + K_e x_s(k) on the sampled slave; on mean-velocity ports times W_s.
        slave = plants[1] if plants else PlantDiscretization.zoh(gains.z_s.mass, gains.z_s.damping, dt)
        q = slave.position()
        ze = environment[0] + environment[1] * q(np.exp(1j * omega * dt))
        if ops.w_s is not None:
            ze = ze * ops.w_s
    zt = transmitted_impedance(hbar, ze)
    if domain == "continuous" and delay_samples == 0:
        poles = pole_check(gains, domain="continuous")
    elif domain == "continuous":  # delayed: not rational in s; the sampled loop's z^-N is exact
        poles = pole_check(gains, domain="discrete", dt=dt, delay_samples=delay_samples, slave_force_latency=0)
    else:
        poles = pole_check(
            gains, domain="discrete", dt=dt, delay_samples=delay_samples, slave_force_latency=slave_force_latency,
            port_velocity=port_velocity, plants=plants,
        )
    return HybridAnalysis(
        frequency_hz=f,
        omega=omega,
        operators=ops,
        lawrence=hbar,
        hannaford=chain,
        ze=ze,
        zt=zt,
        lawrence_error=np.abs(hbar - LAWRENCE_IDEAL),
        hannaford_error=np.abs(chain - CHAIN_IDEAL),
        zt_error=None if ze is None else np.abs(zt - ze) / np.abs(ze),
        llewellyn=llewellyn(hbar, omega, poles=poles),
    )


#: Architectures with a four-channel hybrid model (docs/algorithms.md §1.4).
HYBRID_ARCHITECTURES = ("four_channel", "pp", "pf")


def check_experiment(experiment: Any, *, mjcf: bool = False) -> None:
    """Refuse an experiment the hybrid analysis does not model, before any work.

    The analysis (docs/algorithms.md §1.4) is of a four_channel, pp or pf architecture over a channel with
    one constant delay both ways: ``channel.delay_back`` unset or equal to ``channel.delay``, and an ideal
    channel (no jitter, loss or burst).

    MJCF devices (``master.model``) are refused unless ``mjcf``: their analysis is per task axis, where the
    task space is decoupled (:mod:`teleop_mj.analysis.task_hybrid`, which checks that itself).

    Raises:
        ConfigError: naming ``master.model``, ``architecture.type``, ``channel.delay_back`` or ``channel``.
    """
    if getattr(experiment.master, "model", None) is not None and not mjcf:
        raise ConfigError("master.model: the hybrid analysis is of the 1-DoF scene; MJCF devices are analysed per "
                          "task axis (analysis.task_hybrid.analyze_axes)")
    arch = experiment.architecture.type
    if arch not in HYBRID_ARCHITECTURES:
        raise ConfigError(f"architecture.type: the hybrid analysis covers {', '.join(HYBRID_ARCHITECTURES)} "
                          f"(got {arch!r})")
    ch = experiment.channel
    if ch.delay_back is not None and ch.delay_back != ch.delay:
        raise ConfigError(f"channel.delay_back: the hybrid analysis takes one constant delay both ways "
                          f"(got {ch.delay} and {ch.delay_back})")
    if not ch.ideal:
        raise ConfigError("channel: the hybrid analysis is for a constant delay (no jitter, loss or burst)")


def analyze_experiment(
    experiment: Any,
    frequency_hz: np.ndarray,
    *,
    domain: Domain = "continuous",
    port_velocity: PortVelocity | None = None,
) -> HybridAnalysis:
    """:func:`analyze` for a validated experiment (four_channel, pp, pf): its gains, dt, channel.delay and,
    for ``environment.type: wall`` or ``spring``, Z_e = damping + stiffness/s (the wall linearised in contact). In
    discrete time the plants are the simulator's MuJoCo integrator (``sim.integrator``, ``sim.substeps``).

    Raises:
        ConfigError: an experiment :func:`check_experiment` refuses (another architecture type, a
            ``channel.delay_back`` unlike ``channel.delay``, a channel that is not ideal).
    """
    check_experiment(experiment)
    env = experiment.environment
    environment = (env.damping, env.stiffness) if env.type in ("wall", "spring") else None
    g, sim = gains_of(experiment), experiment.sim
    plants = None
    if domain == "discrete":
        plants = tuple(
            PlantDiscretization.mujoco(z.mass, z.damping, sim.dt, substeps=sim.substeps, integrator=sim.integrator)
            for z in (g.z_m, g.z_s)
        )
    return analyze(
        g, frequency_hz, domain=domain, dt=sim.dt, delay_samples=experiment.channel.delay,
        port_velocity=port_velocity, plants=plants, environment=environment,
    )


# --------------------------------------------------------------------------------------------------------
# Closed-loop poles in contact (the stability boundary of the sampled loop against a wall)


class _ZFrac:
    """num(z) / (z^a (z - 1)^b): every operator of the sampled loop has a denominator of this form (delays
    z^-N, backward differences (z - 1)/z, positions and integrals 1/(z - 1)). Sums take the least common
    denominator exactly (exponents, not products), so no spurious cluster of roots at z = 1 or 0 is built
    into the characteristic polynomial."""

    __slots__ = ("num", "a", "b")

    def __init__(self, num: Any, a: int = 0, b: int = 0) -> None:
        self.num = np.atleast_1d(np.asarray(num, dtype=float))
        self.a, self.b = a, b

    def _raise(self, a: int, b: int) -> np.ndarray:
        num = np.r_[self.num, np.zeros(a - self.a)]
        for _ in range(b - self.b):
            num = np.polymul(num, [1.0, -1.0])
        return num

    def __add__(self, other: "_ZFrac") -> "_ZFrac":
        a, b = max(self.a, other.a), max(self.b, other.b)
        x, y = self._raise(a, b), other._raise(a, b)
        n = max(x.size, y.size)
        return _ZFrac(np.pad(x, (n - x.size, 0)) + np.pad(y, (n - y.size, 0)), a, b)

    def __mul__(self, other: "_ZFrac | float") -> "_ZFrac":
        if not isinstance(other, _ZFrac):
            return _ZFrac(self.num * float(other), self.a, self.b)
        return _ZFrac(np.polymul(self.num, other.num), self.a + other.a, self.b + other.b)

    __rmul__ = __mul__

    def zero(self) -> bool:
        return not np.any(self.num != 0.0)


def contact_loop_poles(experiment: Any) -> np.ndarray:
    """Poles (in z) of the simulator's sampled closed loop with the slave held in contact with the wall.

    The loop of :func:`channel_operators` in discrete time (channel delay z^-N on the remote quantities,
    the slave's force sensor one sample late on the f_e the controllers read, accelerations by backward
    difference, the plants as the simulator's MuJoCo integrator) closed on both ports: the wall linearised
    in contact, ``f_e = Z_e v_s`` with ``Z_e = B_e + K_e Q_s(z)`` (penetration = position), and the
    operator ``f_h = -Z_h v_m + exogenous`` with ``Z_h = 0`` for ``operator.type: force`` (and a replayed
    ``f_h``, a live device's force), ``Z_h = kd + (kp + ki dt/(z - 1)) Q_m(z)`` for the PID (forward-Euler
    integral; also a replayed ``x_ref``, and a live device in state mode with kp = K_c, kd = B_c, ki = 0:
    docs/live.md), and for the arm
    (docs/algorithms.md §8.2) ``Z_h = K Q_m(z)`` with the arm's mass and damping added to the master's
    plant (MuJoCo carries them). The homogeneous loop
    equations::

        (Z_m + C_m + (1 + C_mf) Z_h) V_m + (C_4 + C_2 Z_e) V_s = 0
        -(C_1 - C_3 Z_h) V_m + (Z_s + C_s + (1 + C_sf) Z_e) V_s = 0

    (``C_1..C_4``, ``C_sf`` carrying their delays and latencies) give the characteristic equation
    ``det = 0``. Every operator is ``num(z) / (z^a (z - 1)^b)``; over their least common denominator the
    numerator of ``det`` is the characteristic polynomial (a factor z - 1 it shares with the denominator
    is cancelled). The loop is asymptotically stable in contact iff every pole is inside the unit circle.
    It describes the run only while the slave stays on the wall: beyond the boundary the unilateral wall
    lets go and the motion becomes a limit cycle or diverges (:func:`teleop_mj.core.metrics.classify_stability`).

    Args:
        experiment: a validated four_channel / pp / pf experiment with ``environment.type: wall``.

    Returns:
        (n,) complex poles, n = the loop's order (e.g. 2 N + 4 for PF with a pushing operator).

    Raises:
        ValueError: another architecture or environment.
    """
    arch = experiment.architecture.type
    if arch not in ("four_channel", "pp", "pf"):
        raise ValueError(f"architecture.type: the contact loop covers four_channel, pp, pf (got {arch!r})")
    env, sim, op = experiment.environment, experiment.sim, experiment.operator
    if env.type != "wall":
        raise ValueError(f"environment.type: the contact loop needs a wall (got {env.type!r})")
    g, dt, n = gains_of(experiment), sim.dt, experiment.channel.delay
    arm = op.type == "arm"  # the hand's mass and damper ride on the master's body and joint in MuJoCo
    hand_mass, hand_damping = (op.mass, op.damping) if arm else (0.0, 0.0)
    pm = PlantDiscretization.mujoco(g.z_m.mass + hand_mass, g.z_m.damping + hand_damping, dt,
                                    substeps=sim.substeps, integrator=sim.integrator)
    ps = PlantDiscretization.mujoco(g.z_s.mass, g.z_s.damping, dt, substeps=sim.substeps, integrator=sim.integrator)

    def position(p: PlantDiscretization) -> _ZFrac:  # Q(z) = (alpha + beta (z - e)/b)/(z - 1)
        return _ZFrac([p.beta / p.b, p.alpha - p.beta * p.e / p.b], 0, 1)

    def impedance(c: Impedance, q: _ZFrac) -> _ZFrac:  # mass (z - 1)/(z dt) + damping + stiffness Q(z)
        return _ZFrac([c.mass / dt, -c.mass / dt], 1, 0) + _ZFrac([c.damping]) + q * c.stiffness

    q_m, q_s = position(pm), position(ps)
    delay, late = _ZFrac([1.0], n, 0), _ZFrac([1.0], n + 1, 0)
    z_e = _ZFrac([env.damping]) + q_s * env.stiffness
    z_h = None
    pid = pid_gains(op)  # a pid, a replayed x_ref, a live device in state mode
    if pid is not None:
        kp, ki, kd = pid
        z_h = _ZFrac([kd]) + q_m * kp + (q_m * _ZFrac([ki * dt], 0, 1) if ki else _ZFrac([0.0]))
    elif arm and op.stiffness:
        z_h = q_m * op.stiffness  # the held spring, f_h(k) = -K x_m(k) + exogenous

    def total(*terms: _ZFrac | None) -> _ZFrac:
        kept = [t for t in terms if t is not None and not t.zero()]
        if not kept:
            return _ZFrac([0.0])
        out = kept[0]
        for t in kept[1:]:
            out = out + t
        return out

    master = total(_ZFrac([1.0 / pm.b, -pm.e / pm.b]), impedance(g.c_m, q_m),
                   None if z_h is None else z_h * (1.0 + g.c_mf))
    slave = total(_ZFrac([1.0 / ps.b, -ps.e / ps.b]), impedance(g.c_s, q_s), z_e,
                  z_e * _ZFrac([g.c_sf], 1, 0) if g.c_sf else None)
    forward = total(delay * impedance(g.c1, q_m), None if z_h is None or not g.c3 else z_h * delay * (-g.c3))
    back = total(delay * impedance(g.c4, q_s), z_e * late * g.c2 if g.c2 else None)
    det = master * slave
    if not (forward.zero() or back.zero()):  # a zero product would only raise the common denominator
        det = det + forward * back
    num, b = np.trim_zeros(det.num, "f"), det.b
    while b > 0 and _vanishes(num, 1.0):
        num, b = np.polydiv(num, [1.0, -1.0])[0], b - 1
    return np.roots(num / np.max(np.abs(num))).astype(complex)
