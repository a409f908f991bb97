"""The communication channel between master and slave.

One :class:`DelayLine` per direction. The simulator calls ``transfer(k, packet)`` once per sample: the
packet sent at sample k goes in, and out comes the packet the receiver uses at k. For a constant delay of
N samples that is the packet sent at k - N (the ``idle`` packet for k < N); N = 0 passes the packet
through. Packets are opaque tuples: the channel never looks inside, so every architecture (power
variables, waves, energy packets) gets the same treatment, and richer channels (time-varying delay, loss)
only need another class with the same ``transfer``.
"""
from __future__ import annotations

from typing import Any

from teleop_mj.config import ChannelConfig

__all__ = ["DelayLine", "create"]


class DelayLine:
    """Constant delay of ``delay`` samples as a ring buffer (zero allocation per sample).

    Args:
        delay: samples (>= 0) between send and use.
        idle: the packet delivered before the first one arrives.
    """

    def __init__(self, delay: int, *, idle: Any) -> None:
        if delay < 0:
            raise ValueError(f"channel delay must be >= 0 samples (got {delay})")
        self.delay = int(delay)
        self.idle = idle
        self._buf = [idle] * self.delay
        self._i = 0

    def reset(self) -> None:
        self._buf = [self.idle] * self.delay
        self._i = 0

    def transfer(self, k: int, packet: Any) -> Any:
        if not self.delay:
            return packet
        i = self._i
        out = self._buf[i]
        self._buf[i] = packet
        self._i = i + 1 if i + 1 < self.delay else 0
        return out


def create(cfg: ChannelConfig, *, delay: int, idle: Any, rng=None) -> DelayLine:
    """Build one direction of the channel. ``delay`` is the line's own delay (config delay - latency)."""
    return DelayLine(delay, idle=idle)
