"""What a coupling is: data (its layouts) and four compiled laws with one fixed signature.

A coupling is the pair of controllers (master side, slave side) that talk only through packets carried by
the channel. Each side has its own parameters ``p`` and its own state ``s`` (float64 vectors, one row per
world), so a side can know of the other only what the packets carry. At sample k the engine
(:mod:`teleop_mj.core.engine`), for each world, forms each side's measurement ``meas`` = (x, v, a, f)
(position [m], velocity [m/s], acceleration [m/s^2], measured force [N]: ``f_h`` at the master, ``f_e`` at
the slave; with d axes: x[0:d], v[d:2d], a[2d:3d], f[3d:4d]) and then calls, in this order::

    emit_m(k, p_m, s_m, meas_m, tx_ms)                 # the packet the master sends at k
    emit_s(k, p_s, s_s, meas_s, tx_sm)
    rx_s, rx_m <- channel(k, tx_ms, tx_sm)               # what each side receives at k
    act_m(k, p_m, s_m, meas_m, rx_m, tau_m, sig_m)       # actuator force tau_m(k) [N] (d,), signals
    act_s(k, p_s, s_s, meas_s, rx_s, tau_s, sig_s)

``emit`` may use only what the side knew before this sample's receipt. A coupling whose outgoing packet
depends on the packet received in the same sample (wave variables, energy packets) computes it in ``act``,
keeps it in its state and emits it at the next sample: it declares ``latency = 1``, and the channel then
delays by ``delay - latency`` samples, so the end-to-end delay is still exactly ``channel.delay``
(docs/algorithms.md §0: a value sent at k is used at k + N). Such couplings need ``channel.delay >= 1``:
:func:`min_delay` is the one place that says so, :func:`line_delay` the one place that subtracts it.

Over a lossy or jittery channel a sample may see no new packet: the channel then applies the loss policy
(``hold``: re-deliver the last packet with its ``summed`` fields zeroed; ``zero``: deliver the idle
packet); several packets arriving together are merged field by field (``summed`` fields add, the others
take the newest). Increments (energy) are ``summed``: never counted twice, never lost when packets merge.

**Task spaces of d axes** (docs/design.md, "Axes"). A device's task space has d axes (d = 1 for the 1-DoF
scene). A law learns d from its arrays (``d = meas.shape[1] // 4``; ``tau`` is (worlds, d)), never from a
global. Packets, states and signals are laid out by :func:`layout`: the names in order, a *vector* name
(declared in ``Packet.vector``, ``Side.vector_state``, ``Side.vector_signals``) taking d consecutive entries
(one per axis), a scalar name one entry (energies, tank levels, flags, counters: a power is summed over the
axes, ``P = sum_i f_i v_i``). With d = 1 every layout is the 1-DoF layout of before, so 1-DoF results are
bit-identical. A parameter that may differ per axis (a diagonal gain matrix) likewise takes d consecutive
entries of ``p`` in the order the coupling's ``params`` documents.

Everything here is data except the four laws, which are ``@njit`` functions compiled for :data:`EMIT` /
:data:`ACT` (so one compiled engine calls any coupling, and the disk cache holds each law once).
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Callable

import numpy as np

from teleop_mj.jit import njit
from teleop_mj.core.signatures import ACT, EMIT

__all__ = ["EMIT", "ACT", "Side", "Packet", "CouplingSpec", "send_measurement", "min_delay", "line_delay",
           "MEASUREMENT", "layout", "layout_size"]


#: Field names of a measurement packet.
MEASUREMENT = ("x", "v", "a", "f")


def layout(names: tuple[str, ...], vector: tuple[str, ...], d: int) -> dict[str, slice]:
    """Where each name lives in a row laid out for d axes: ``{name: slice}``, in order; a name in ``vector``
    takes d consecutive entries, any other one entry. ``layout(("x", "E"), ("x",), 3)`` is
    ``{"x": slice(0, 3), "E": slice(3, 4)}``."""
    if d < 1:
        raise ValueError(f"axes: d must be >= 1 (got {d})")
    unknown = set(vector) - set(names)
    if unknown:
        raise ValueError(f"vector names not in the layout: {sorted(unknown)}")
    out, i = {}, 0
    for name in names:
        n = d if name in vector else 1
        out[name] = slice(i, i + n)
        i += n
    return out


def layout_size(names: tuple[str, ...], vector: tuple[str, ...], d: int) -> int:
    """Entries of a row laid out by :func:`layout` for d axes."""
    return len(names) + (d - 1) * len([n for n in names if n in vector])


@njit(EMIT)
def send_measurement(k, w, p, s, meas, tx):
    """The packet is the side's measurement (x, v, a, f) (each d axes), unchanged (PP, PF, four-channel)."""
    for i in range(tx.shape[1]):
        tx[w, i] = meas[w, i]


@dataclass(frozen=True)
class Packet:
    """The layout of the packets one side sends: field names, and which fields are increments.

    Attributes:
        fields: names of the packet's float64 entries, in order.
        summed: the fields that carry increments (energy [J]): summed when several packets arrive in one
            sample, zeroed when the last packet is re-delivered (``hold``).
        vector: the fields with one entry per task axis (d entries, :func:`layout`); the others are scalars.
    """

    fields: tuple[str, ...]
    summed: tuple[str, ...] = ()
    vector: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        unknown = set(self.summed) - set(self.fields)
        if unknown:
            raise ValueError(f"summed fields not in the packet: {sorted(unknown)}")
        layout(self.fields, self.vector, 1)

    @property
    def width(self) -> int:
        """Entries of the 1-DoF packet (d = 1)."""
        return len(self.fields)

    def size(self, d: int = 1) -> int:
        """Entries of the packet for d axes."""
        return layout_size(self.fields, self.vector, d)

    def layout(self, d: int = 1) -> dict[str, slice]:
        """``{field: slice}`` of the packet for d axes (:func:`layout`)."""
        return layout(self.fields, self.vector, d)

    def summed_mask(self, d: int = 1) -> np.ndarray:
        """(size(d),) float64: 1.0 for the entries of summed fields, 0.0 for the others (the engine's form)."""
        mask = np.zeros(self.size(d))
        for name, where in self.layout(d).items():
            if name in self.summed:
                mask[where] = 1.0
        return mask


@dataclass(frozen=True)
class Side:
    """One side's controller: its two laws and the names of its state entries and of the signals it records.

    Attributes:
        emit, act: ``@njit`` functions compiled for :data:`EMIT` and :data:`ACT`.
        state: names of the entries of ``s`` (float64; all zero before :attr:`CouplingSpec.reset`).
        signals: names of the per-sample signals ``act`` writes into ``sig`` (recorded as (n,) arrays, or
            (n, d) for a vector signal when d > 1).
        vector_state, vector_signals: the names among ``state`` / ``signals`` with one entry per axis.
    """

    emit: Any
    act: Any
    state: tuple[str, ...] = ()
    signals: tuple[str, ...] = ()
    vector_state: tuple[str, ...] = ()
    vector_signals: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        layout(self.state, self.vector_state, 1)
        layout(self.signals, self.vector_signals, 1)

    def state_layout(self, d: int = 1) -> dict[str, slice]:
        """``{state name: slice}`` of ``s`` for d axes."""
        return layout(self.state, self.vector_state, d)

    def signal_layout(self, d: int = 1) -> dict[str, slice]:
        """``{signal name: slice}`` of ``sig`` for d axes."""
        return layout(self.signals, self.vector_signals, d)


@dataclass(frozen=True)
class CouplingSpec:
    """Everything one architecture declares (one registry entry, :mod:`teleop_mj.core.couplings`).

    Attributes:
        name: ``architecture.type``.
        config: its config model (pydantic); the loaded section is ``experiment.architecture``.
        summary: one line for ``teleop-mj validate`` and the README.
        master, slave: the two sides.
        packet_ms, packet_sm: layouts of the packets the master / slave sends.
        params: ``params(experiment) -> (p_m, p_s)``, the sides' parameter vectors (float64, (n_p,)), computed
            once from the config (the only place the config's gains become numbers for the laws).
        latency: 0, or 1 when an outgoing packet depends on the packet received in the same sample.
        loss_policy: ``hold`` or ``zero``, what ``channel.on_loss: default`` means for this coupling.
        idle: ``idle(experiment) -> (idle_ms, idle_sm)``, the packets received before any arrived; None:
            zeros.
        reset: ``reset(experiment, p_m, p_s, s_m, s_s, meas_m, meas_s)`` sets the initial state in place from
            the initial measurements (both sides start knowing the initial pose); None: zeros.
        derived_signals / derive: names of (n,) signals computed once from the finished trace, and
            ``derive(signals) -> {name: array}``.
        metrics: ``metrics(experiment, signals) -> {name: value}`` coupling-specific metrics.
        example: config overrides for a representative run (``teleop-mj bench``, the contract tests).
        max_axes: the largest task-space dimension d the laws support (None: any d >= 1).
    """

    name: str
    config: type
    summary: str
    master: Side
    slave: Side
    packet_ms: Packet
    packet_sm: Packet
    params: Callable[[Any], tuple[np.ndarray, np.ndarray]]
    latency: int = 0
    loss_policy: str = "hold"
    idle: Callable[[Any], tuple[np.ndarray, np.ndarray]] | None = None
    reset: Callable[..., None] | None = None
    derived_signals: tuple[str, ...] = ()
    derive: Callable[[dict], dict] | None = None
    metrics: Callable[[Any, dict], dict] | None = None
    example: dict = field(default_factory=dict)
    max_axes: int | None = None

    def __post_init__(self) -> None:
        if self.latency not in (0, 1):
            raise ValueError(f"{self.name}: latency must be 0 or 1 (got {self.latency})")
        if self.loss_policy not in ("hold", "zero"):
            raise ValueError(f"{self.name}: loss_policy must be hold or zero (got {self.loss_policy!r})")
        names = self.master.signals + self.slave.signals + self.derived_signals
        if len(set(names)) != len(names):
            raise ValueError(f"{self.name}: a signal is declared twice: {names}")

    @property
    def signal_names(self) -> tuple[str, ...]:
        """Every extra signal the per-sample laws record (master's, then slave's)."""
        return self.master.signals + self.slave.signals

    def idle_packets(self, experiment: Any) -> tuple[np.ndarray, np.ndarray]:
        if self.idle is None:
            return np.zeros(self.packet_ms.width), np.zeros(self.packet_sm.width)
        ms, sm = self.idle(experiment)
        return np.asarray(ms, dtype=float), np.asarray(sm, dtype=float)


def min_delay(spec: CouplingSpec) -> int:
    """The smallest ``channel.delay`` [samples] the coupling runs with: its latency."""
    return spec.latency


def line_delay(spec: CouplingSpec, delay: int) -> int:
    """Samples the channel itself delays a packet so the end-to-end delay is ``delay``: ``delay - latency``."""
    return delay - spec.latency
