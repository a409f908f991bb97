"""The communication channel between master and slave.

One line per direction. The simulator calls ``transfer(k, packet)`` once per sample: the packet sent at
sample k goes in, and out comes the packet the receiver uses at k. Packets are opaque tuples: the channel
never looks inside, so power variables, waves and energy packets get the same treatment; what a coupling
needs to say about its packets it says through three hooks (:class:`~teleop_mj.architectures.Coupling`):
``idle`` (what arrives before anything), ``held(packet)`` (the packet as re-delivered when nothing new
arrived: an energy packet must not be counted twice) and ``combine(packets)`` (several fresh packets
arriving in one sample, oldest first).

:class:`DelayLine` is the constant delay (a ring buffer, no allocation per sample). :class:`NetworkLine`
adds a time-varying delay (uniform jitter or a trace), independent or Gilbert–Elliott bursty loss, and
optional reordering. Every random draw is made at construction from the line's own seeded generator, so
the same seed delivers the same packets at the same samples.

Receiver semantics (NetworkLine), at sample k: the packets whose arrival time is k are taken; those older
than the newest packet already delivered are dropped (late duplicates of old information); if any fresh
packet remains, ``combine`` of them is delivered; otherwise the ``on_loss`` policy applies: ``hold``
delivers ``held(last)``, ``zero`` delivers ``idle``.
"""
from __future__ import annotations

import array
from typing import Any, Callable, Sequence

import numpy as np

from teleop_mj.config import ChannelConfig, read_delay_trace  # noqa: F401  (read_delay_trace: checked with the config, used here)
from teleop_mj.errors import ConfigError

__all__ = ["DelayLine", "NetworkLine", "create", "read_delay_trace", "gilbert_elliott"]


def _identity(packet: Any) -> Any:
    return packet


def _newest(packets: Sequence[Any]) -> Any:
    return packets[-1]


class DelayLine:
    """Constant delay of ``delay`` samples: the packet sent at k - delay (``idle`` before that).

    Args:
        delay: samples (>= 0) between send and use; 0 passes the packet through.
        idle: the packet delivered before the first one arrives.
    """

    ideal = True

    def __init__(self, delay: int, *, idle: Any) -> None:
        if delay < 0:
            raise ValueError(f"channel delay must be >= 0 samples (got {delay})")
        self.delay = int(delay)
        self.idle = idle
        self._buf = [idle] * self.delay
        self._i = 0

    def transfer(self, k: int, packet: Any) -> Any:
        if not self.delay:
            return packet
        i = self._i
        out = self._buf[i]
        self._buf[i] = packet
        self._i = i + 1 if i + 1 < self.delay else 0
        return out

    def stats(self, steps: int) -> dict[str, np.ndarray]:
        return {}


def gilbert_elliott(rng: np.random.Generator, steps: int, *, p_enter: float, p_exit: float,
                    loss_good: float, loss_bad: float) -> np.ndarray:
    """Loss flags (steps,) bool of a Gilbert–Elliott channel starting in its stationary distribution."""
    u_state, u_loss = rng.random(steps), rng.random(steps)
    bad = np.empty(steps, dtype=bool)
    state = rng.random() < p_enter / (p_enter + p_exit)
    for k in range(steps):  # a Markov chain: sequential by nature; runs once, before the loop
        bad[k] = state
        state = (u_state[k] >= p_exit) if state else (u_state[k] < p_enter)
    return u_loss < np.where(bad, loss_bad, loss_good)


class NetworkLine:
    """A lossy, jittery line. ``delays[k]`` is the total delay of the packet sent at k, ``lost[k]`` its fate.

    Args:
        delays: (steps,) int, per-packet delay [samples] (>= 0).
        lost: (steps,) bool.
        reorder: if False, a packet never overtakes the one sent before it (FIFO).
        policy: ``hold`` or ``zero`` for samples with no fresh packet.
    """

    ideal = False

    def __init__(self, delays: np.ndarray, lost: np.ndarray, *, idle: Any, reorder: bool, policy: str,
                 held: Callable[[Any], Any] = _identity, combine: Callable[[Sequence[Any]], Any] = _newest) -> None:
        delays = np.asarray(delays, dtype=int)
        if not reorder:
            # FIFO: arrival times must not decrease, so a packet waits for its predecessor.
            arrivals = np.maximum.accumulate(np.arange(len(delays)) + delays)
            delays = arrivals - np.arange(len(delays))
        self.delays = delays
        self.lost = np.asarray(lost, dtype=bool)
        self.idle = idle
        self.delay = int(delays.max()) if len(delays) else 0
        self._size = self.delay + 1
        self._slots: list[list] = [[] for _ in range(self._size)]
        # Compact per-packet tables (8 and 1 bytes per sample; lists would take ~36 and 8): a memoryview
        # of int64 and bytes both index to Python ints.
        self._arrive = memoryview(np.arange(len(delays), dtype=np.int64) + delays.astype(np.int64))
        self._lost = self.lost.tobytes()
        self._hold = policy == "hold"
        self._held, self._combine = held, combine
        self._last = idle
        self._last_seq = -1
        #: k - seq of the packet in use at sample k (-1: none yet), float64, written in place.
        self.age = array.array("d", bytes(8 * len(delays)))

    def transfer(self, k: int, packet: Any) -> Any:
        if not self._lost[k]:
            self._slots[self._arrive[k] % self._size].append((k, packet))
        slot = self._slots[k % self._size]
        fresh = None
        if slot:
            arrived = sorted(slot, key=lambda item: item[0]) if len(slot) > 1 else slot
            fresh = [p for seq, p in arrived if seq > self._last_seq]
            newest = arrived[-1][0]
            slot.clear()
            if fresh:
                self._last_seq = newest
                out = fresh[0] if len(fresh) == 1 else self._combine(fresh)
                self._last = out
                self.age[k] = k - newest
                return out
        self.age[k] = k - self._last_seq if self._last_seq >= 0 else -1
        if self._hold and self._last_seq >= 0:
            held = self._held(self._last)
            self._last = held
            return held
        return self.idle

    def stats(self, steps: int) -> dict[str, np.ndarray]:
        return {"age": np.frombuffer(self.age, dtype=float)[:steps]}


def create(cfg: ChannelConfig, *, direction: str, delay: int, latency: int, idle: Any, steps: int,
           rng: np.random.Generator, policy: str = "hold", held: Callable = _identity,
           combine: Callable = _newest) -> DelayLine | NetworkLine:
    """Build one direction (``"ms"`` master -> slave or ``"sm"``) of the configured channel.

    Args:
        delay: the configured constant delay of this direction [samples].
        latency: the coupling's latency; the line delays by ``delay - latency`` so the end-to-end delay
            is exactly ``delay`` (see :mod:`teleop_mj.architectures.base`).
        policy: the coupling's safe default for ``on_loss: default``.
    """
    if cfg.ideal:
        return DelayLine(delay - latency, idle=idle)
    j = cfg.jitter
    if j.type == "trace":
        trace = read_delay_trace(j.file)
        if trace.min() < latency:
            raise ConfigError(f"channel.jitter.file: delays must be >= {latency} sample(s) for this architecture")
        total = np.concatenate([trace, np.full(max(steps - len(trace), 0), trace[-1])])[:steps]
    elif j.type == "uniform":
        total = delay + rng.integers(0, j.max + 1, steps)
    else:
        total = np.full(steps, delay)
    if cfg.burst is not None:
        b = cfg.burst
        lost = gilbert_elliott(rng, steps, p_enter=b.p_enter, p_exit=b.p_exit, loss_good=b.loss_good,
                               loss_bad=b.loss_bad)
    else:
        lost = rng.random(steps) < cfg.loss
    chosen = policy if cfg.on_loss == "default" else cfg.on_loss
    return NetworkLine(total - latency, lost, idle=idle, reorder=cfg.reorder, policy=chosen, held=held,
                       combine=combine)
