"""Drive a coupling's compiled laws in d task axes from Python, sample by sample (a test helper, no engine).

:class:`KernelSide` holds one side's (1, n) arrays laid out for d axes by the spec's layouts
(``Side.state_layout``, ``Packet.size``) and calls its ``emit`` / ``act`` kernels as the engine does (world
0 of one). :func:`line` builds the reference receiver of ``tests/channel_reference.py`` for a packet
layout: the seeded delays (a base delay, uniform jitter) and losses of a lossy, jittery, reordering line,
with the ``hold`` policy (summed fields zeroed when re-delivered) and merges (summed fields added).
"""
from __future__ import annotations

import numpy as np

from channel_reference import ReferenceLine


class KernelSide:
    """One side of a coupling spec for d axes: ``emit(k, meas) -> packet``, ``act(k, meas, rx) -> (tau, sig)``."""

    def __init__(self, side, p: np.ndarray, packet, d: int, packet_in) -> None:
        self.side, self.d = side, d
        self.p = np.ascontiguousarray(p, dtype=float)[None, :]
        self.s = np.zeros((1, len(side.state) + (d - 1) * len(side.vector_state)))
        self.meas = np.zeros((1, 4 * d))
        self.tx = np.zeros((1, packet.size(d)))
        self.rx = np.zeros((1, packet_in.size(d)))
        self.tau = np.zeros((1, d))
        self.sig = np.zeros((1, len(side.signals) + (d - 1) * len(side.vector_signals)))

    def emit(self, k: int, meas) -> np.ndarray:
        self.meas[0] = meas
        self.side.emit(k, 0, self.p, self.s, self.meas, self.tx)
        return self.tx[0].copy()

    def act(self, k: int, meas, rx) -> tuple[np.ndarray, dict[str, np.ndarray]]:
        self.meas[0] = meas
        self.rx[0] = rx
        self.side.act(k, 0, self.p, self.s, self.meas, self.rx, self.tau, self.sig)
        where = self.side.signal_layout(self.d)
        return self.tau[0].copy(), {name: self.sig[0, sl].copy() for name, sl in where.items()}


def network(steps: int, *, delay: int, jitter: int, loss: float, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """(delays, lost) of a line: delay + U{0..jitter} samples (packets overtake each other), each lost with
    probability ``loss``; seeded."""
    rng = np.random.default_rng(seed)
    return delay + rng.integers(0, jitter + 1, size=steps), rng.random(steps) < loss


def line(packet, d: int, delays, lost, idle=None) -> ReferenceLine:
    """A reference receiver for ``packet`` laid out for d axes (hold policy; idle: zeros unless given)."""
    idle = np.zeros(packet.size(d)) if idle is None else np.asarray(idle, dtype=float)
    return ReferenceLine(delays, lost, idle=idle, summed=packet.summed_mask(d), hold=True)
