"""The one interface every coupling implements, and its registry.

A coupling is the pair of controllers (master side, slave side) that talk only through packets carried by
the channel (:mod:`teleop_mj.core.channel`). At sample k the simulator, for each side, forms the measurement
tuple ``meas = (x, v, a, f)`` (position [m], velocity [m/s], acceleration [m/s^2], measured force [N]:
``f_h`` at the master, ``f_e`` at the slave) and then calls, in this order::

    tx_m = coupling.emit_master(k, meas_m)        # packet the master sends at k
    tx_s = coupling.emit_slave(k, meas_s)
    rx_s = ch_ms.transfer(k, tx_m)                # packets sent delay samples ago (channel's semantics)
    rx_m = ch_sm.transfer(k, tx_s)
    tau_m = coupling.act_master(k, meas_m, rx_m)  # actuator forces [N], held over [k, k+1)
    tau_s = coupling.act_slave(k, meas_s, rx_s)

``emit_*`` may use only what the side knew before this sample's receipt. A coupling whose outgoing packet
depends on the packet received in the same sample (wave variables, energy packets) computes it in
``act_*`` and emits it at the next sample; it declares ``latency = 1`` and the simulator then builds the
channel with ``delay - latency`` samples, so the end-to-end delay is still exactly ``channel.delay``
(docs/algorithms.md §0: a value sent at k is used at k + N). Such couplings need ``channel.delay >= 1``
(``min_delay`` on their config).

Over a lossy or jittery channel (:mod:`teleop_mj.core.channel`) a sample may see no new packet: the channel
then applies ``loss_policy`` (hold the last packet, as ``held`` re-delivers it, or deliver ``idle``), and
several packets arriving together are merged by ``combine``.

Extra signals (waves, tank levels, ...) are recorded by the coupling itself into preallocated buffers
(``allocate``) and returned by ``signals()``; nothing is logged per step. A coupling that writes sample k
at ``k & self._index_mask`` declares ``chunked_signals = True``: the simulator then gives it lists of one
chunk of samples, copied into the final float64 arrays after every block (``flush``), so a long run holds
its extra signals at 8 bytes per sample each. Otherwise (the default) the lists hold the whole run and
are indexed by k (32 bytes per sample and signal while the run lasts).
"""
from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass, field
from typing import Any, Callable, ClassVar

import numpy as np

__all__ = ["Coupling", "Measurement", "Packet", "register", "config_model", "create", "registered", "Entry"]

Measurement = tuple[float, float, float, float]
Packet = tuple[float, ...]


class Coupling(ABC):
    """Base class of the master/slave controller pair.

    Attributes:
        latency: samples between receiving a packet and emitting one that depends on it (0 or 1).
        signal_names: names of the extra per-sample signals this coupling records.
        idle_master / idle_slave: the packet the channel delivers before anything has arrived.
    """

    latency: ClassVar[int] = 0
    signal_names: ClassVar[tuple[str, ...]] = ()
    #: Names of the signals :meth:`derived_signals` returns (counted in the memory estimate and the trace size).
    derived_signal_names: ClassVar[tuple[str, ...]] = ()
    #: True if the per-sample code writes sample k of its signals at ``k & self._index_mask`` (see
    #: :meth:`allocate`): the simulator then stores them in chunks (bounded memory).
    chunked_signals: ClassVar[bool] = False
    #: What the receiver does when no new packet arrived (``channel.on_loss: default``): ``hold`` the last
    #: packet (as ``held`` re-delivers it) or ``zero`` (deliver the idle packet).
    loss_policy: ClassVar[str] = "hold"

    def __init__(self, *, dt: float) -> None:
        self.dt = float(dt)
        self._signals: dict[str, list[float]] = {}
        self._arrays: dict[str, np.ndarray] | None = None
        self._index_mask = -1  # k & -1 == k: whole-run buffers

    @property
    @abstractmethod
    def idle_master(self) -> Packet:
        """Packet from the master that the slave sees before the first one arrives."""

    @property
    @abstractmethod
    def idle_slave(self) -> Packet:
        """Packet from the slave that the master sees before the first one arrives."""

    def held(self, packet: Packet) -> Packet:
        """The packet as re-delivered when nothing new arrived (``hold``). Default: unchanged.

        A coupling whose packets carry quantities that must not be counted twice (energy) clears them here.
        """
        return packet

    def combine(self, packets: list[Packet]) -> Packet:
        """One packet from several fresh ones that arrived in the same sample (oldest first).

        Default: the newest. A coupling whose packets carry increments (energy) sums them here.
        """
        return packets[-1]

    def reset(self, meas_m: Measurement, meas_s: Measurement) -> None:
        """Called once before sample 0 with the initial measurements."""

    def allocate(self, steps: int, *, chunk: int = 0) -> None:
        """Preallocate the extra signals of a run of ``steps`` samples.

        The per-sample code writes sample k of signal ``name`` as ``self._signals[name][k & mask]`` with
        ``mask = self._index_mask``. ``chunk = 0`` (a coupling driven by hand): the lists hold the whole
        run and ``mask = -1`` (so the index is k). ``chunk`` a power of two (the simulator): the lists hold
        ``chunk`` samples, ``mask = chunk - 1``, and :meth:`flush` must copy every block into the final
        (steps,) arrays before the lists wrap around. Subclasses that bind the buffers into closures do so
        after calling this.
        """
        if chunk and chunk & (chunk - 1):
            raise ValueError(f"chunk: must be a power of two (got {chunk})")
        size = min(chunk, steps) if chunk else steps
        self._index_mask = chunk - 1 if chunk else -1
        self._signals = {name: [0.0] * size for name in self.signal_names}
        self._arrays = {name: np.empty(steps) for name in self.signal_names} if chunk else None

    def flush(self, k0: int, k1: int) -> None:
        """Copy samples ``k0 .. k1-1`` (inside one chunk) from the buffers into the final arrays."""
        if self._arrays is None:
            return
        j = k0 & self._index_mask
        arrays = self._arrays
        for name, buf in self._signals.items():
            arrays[name][k0:k1] = buf[j:j + k1 - k0]

    def signals(self, steps: int) -> dict[str, np.ndarray]:
        """The extra signals of the first ``steps`` samples, as float arrays (n,) (views of the final
        arrays when chunked: every sample must have been flushed)."""
        if self._arrays is not None:
            return {name: arr[:steps] for name, arr in self._arrays.items()}
        return {name: np.asarray(buf[:steps], dtype=float) for name, buf in self._signals.items()}

    def derived_signals(self, signals: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
        """Extra (n,) signals computed once from the finished trace (``signals``: every signal so far), so
        the per-sample loop pays nothing for them; their names are :attr:`derived_signal_names`. Default: none."""
        return {}

    def metrics(self, signals: dict[str, np.ndarray]) -> dict[str, float]:
        """Coupling-specific metrics computed from the finished trace."""
        return {}

    def sends_measurements(self) -> bool:
        """True when both sides emit their measurement tuple unchanged (the default ``emit_*``).

        Looked up on the instance, so a coupling that installs its ``emit_*`` as closures in ``__init__``
        is seen as overriding them. The loop then skips the calls over a zero-delay ideal channel.
        """
        base = Coupling.emit_master, Coupling.emit_slave
        return all(getattr(getattr(self, name), "__func__", None) is fn
                   for name, fn in zip(("emit_master", "emit_slave"), base))

    def emit_master(self, k: int, meas: Measurement) -> Packet:
        return meas

    def emit_slave(self, k: int, meas: Measurement) -> Packet:
        return meas

    @abstractmethod
    def act_master(self, k: int, meas: Measurement, rx: Packet) -> float:
        """Master actuator force tau_m(k) [N] from local measurements and the received packet."""

    @abstractmethod
    def act_slave(self, k: int, meas: Measurement, rx: Packet) -> float:
        """Slave actuator force tau_s(k) [N] from local measurements and the received packet."""


@dataclass(frozen=True)
class Entry:
    """A registered architecture: its config model and a factory ``(experiment) -> Coupling``."""

    name: str
    config: type
    factory: Callable[[Any], Coupling]
    summary: str
    #: Config overrides that make the seed's contact scenario a representative run of this architecture
    #: (used by ``teleop-mj bench`` and by the contract tests that run over the registry).
    example: dict = field(default_factory=dict)


_REGISTRY: dict[str, Entry] = {}


def register(
    name: str, *, config: type, summary: str, example: dict | None = None
) -> Callable[[Callable[[Any], Coupling]], Callable[[Any], Coupling]]:
    """Decorator registering ``factory(experiment) -> Coupling`` under ``name`` (``architecture.type``).

    ``example``: config overrides (nested mapping) for a representative run, e.g. ``{"channel": {"delay": 10}}``.
    """

    def deco(factory: Callable[[Any], Coupling]) -> Callable[[Any], Coupling]:
        if name in _REGISTRY:
            raise ValueError(f"architecture {name!r} registered twice")
        _REGISTRY[name] = Entry(name=name, config=config, factory=factory, summary=summary, example=example or {})
        return factory

    return deco


def registered() -> dict[str, Entry]:
    return dict(_REGISTRY)


def config_model(name: str) -> type:
    try:
        return _REGISTRY[name].config
    except KeyError:
        raise KeyError(f"unknown architecture {name!r} (one of: {', '.join(sorted(_REGISTRY))})") from None


def create(experiment: Any) -> Coupling:
    return _REGISTRY[experiment.architecture.type].factory(experiment)
