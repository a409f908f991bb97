"""An independent reference receiver for the channel tests: the pre-engine ``NetworkLine`` semantics, packet
by packet, in plain Python (slots of arriving packets, no precomputed schedule).

At sample k the packet sent at k (unless lost) is put in the slot of its arrival sample k + delay; then the
slot of sample k is emptied: its packets, ordered by send sample, that are newer than the newest packet
delivered so far are fresh. Fresh packets: one is delivered as it is, several are merged (summed fields
added in send order, the others from the newest); the newest arrival becomes the last delivered. No fresh
packet: ``hold`` re-delivers the last packet with its summed fields zeroed (once something arrived),
otherwise the idle packet. ``age`` is k minus the send sample of the packet in use (-1 before any).

:func:`engine_deliveries` runs the library's delivery (``core.engine._deliver`` over a ``core.channel.Line``)
over the same packets, for the tests to compare.
"""
from __future__ import annotations

import numpy as np


class ReferenceLine:
    """One direction: ``delays[k]`` [samples] and ``lost[k]`` of the packet sent at k (arrays of the run)."""

    def __init__(self, delays, lost, *, idle, summed, hold: bool, reorder: bool = True) -> None:
        delays = [int(d) for d in delays]
        if not reorder:  # FIFO: a packet waits for the one sent before it
            arrive, latest = [], -1
            for k, d in enumerate(delays):
                latest = max(latest, k + d)
                arrive.append(latest)
            delays = [a - k for k, a in enumerate(arrive)]
        self.delays = delays
        self.lost = [bool(x) for x in lost]
        self.idle = [float(x) for x in idle]
        self.summed = [bool(x) for x in summed]
        self.hold = hold
        self.slots: dict[int, list[tuple[int, list[float]]]] = {}
        self.last: list[float] | None = None
        self.last_seq = -1
        self.age: list[float] = []

    def transfer(self, k: int, packet) -> list[float]:
        if not self.lost[k]:
            self.slots.setdefault(k + self.delays[k], []).append((k, [float(x) for x in packet]))
        arrived = sorted(self.slots.pop(k, []), key=lambda item: item[0])
        fresh = [(seq, p) for seq, p in arrived if seq > self.last_seq]
        if fresh:
            newest = arrived[-1][0]
            if len(fresh) == 1:
                out = list(fresh[0][1])
            else:
                out = list(fresh[-1][1])
                for j, is_summed in enumerate(self.summed):
                    if is_summed:
                        acc = 0.0
                        for _, p in fresh:
                            acc += p[j]
                        out[j] = acc
            self.last, self.last_seq = out, newest
            self.age.append(float(k - newest))
            return list(out)
        self.age.append(float(k - self.last_seq) if self.last_seq >= 0 else -1.0)
        if self.hold and self.last is not None:
            self.last = [0.0 if s else x for x, s in zip(self.last, self.summed)]
            return list(self.last)
        return list(self.idle)


def reference_deliveries(line: ReferenceLine, packets: np.ndarray) -> np.ndarray:
    """(steps, P): what the reference receiver delivers at each sample when ``packets[k]`` is sent at k."""
    return np.array([line.transfer(k, packets[k]) for k in range(len(packets))], dtype=float)


def engine_deliveries(line, packets: np.ndarray, *, idle, summed) -> np.ndarray:
    """(steps, P): what the engine's delivery gives over ``line`` (a :class:`teleop_mj.core.channel.Line`)."""
    from teleop_mj.core.engine import _deliver

    steps, width = packets.shape
    packets = np.ascontiguousarray(packets, dtype=float)
    # one world (w = 0): the engine's arrays are (worlds, ...)
    ring = np.zeros((line.ring_rows, 1, width))
    idle = np.asarray(idle, dtype=float)[None, :].copy()
    last = idle.copy()
    have = np.zeros(1, dtype=np.int64)
    rx = np.zeros((1, width))
    out = np.empty((steps, width))
    summed = np.asarray(summed, dtype=float)
    kind, delay = np.array([line.kind], dtype=np.int64), np.array([line.delay], dtype=np.int64)
    ptr, src, lost = line.ptr[None, :].copy(), line.src[None, :].copy(), line.lost[None, :].copy()
    for k in range(steps):
        _deliver(k, k % ring.shape[0], 0, kind, delay, ptr, src, ring, last, have, packets[k:k + 1], rx, idle, summed,
                 lost, 1 if line.hold else 0)
        out[k] = rx[0]
    return out
