"""The communication channel between master and slave: one line per direction, as data.

A line says, for every sample k, which of the packets sent so far the receiver gets at k; packets are opaque
float vectors (the channel never looks inside, so power variables, waves and energy packets get the same
treatment), and what a coupling needs to say about them it declares in its packet layout
(:class:`~teleop_mj.core.couplings.spec.Packet`): which fields are increments (summed when packets merge,
zeroed when re-delivered), and its idle packet. The delivery itself runs in the engine
(:mod:`teleop_mj.core.engine`), so it is written once for the single run and for many worlds.

A constant delay (``channel`` ideal) is a ring buffer: the packet sent at k - delay (idle before). A
network line adds a time-varying delay (uniform jitter or a trace), independent or Gilbert-Elliott bursty
loss, and optional reordering. Every random draw is made at construction from the line's own seeded
generator, and the receiver semantics depend on delays and losses only, so the whole delivery schedule is
computed before the run (:func:`~teleop_mj.core.engine.network_schedule`): the same seed delivers the same
packets at the same samples.

Receiver semantics (network line), at sample k: the packets whose arrival time is k are taken; those older
than the newest packet already delivered are dropped (late duplicates of old information); if any fresh
packet remains, their merge is delivered; otherwise the ``on_loss`` policy applies: ``hold`` re-delivers
the last packet (increments zeroed), ``zero`` delivers the idle packet.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from teleop_mj.config import ChannelConfig, read_delay_trace  # noqa: F401  (read_delay_trace: checked with the config, used here)
from teleop_mj.errors import ConfigError

__all__ = ["Line", "constant_line", "network_line", "draws", "create", "read_delay_trace", "gilbert_elliott"]


@dataclass(frozen=True)
class Line:
    """One direction of the channel, as the engine uses it.

    Attributes:
        kind: :data:`~teleop_mj.core.engine.CHANNEL_CONSTANT` or ``CHANNEL_SCHEDULE``.
        delay: the line's own delay [samples] (constant kind; the largest delay for a schedule).
        ptr, src: the schedule (int64, (steps + 1,) and (n,)): the fresh packets of sample k are
            ``src[ptr[k]:ptr[k+1]]``; one-entry placeholders for the constant kind.
        lost: (steps,) uint8 loss flags ((0,) for the constant kind).
        hold: True for ``hold``, False for ``zero``.
        age: (steps,) float64, k minus the send sample of the packet in use at k (-1: none yet); None for
            the constant kind (recorded as ``channel_ms_age`` / ``channel_sm_age``).
    """

    kind: int
    delay: int
    ptr: np.ndarray
    src: np.ndarray
    lost: np.ndarray
    hold: bool
    age: np.ndarray | None

    @property
    def ideal(self) -> bool:
        return self.age is None

    @property
    def ring_rows(self) -> int:
        """Packets the line must keep: those of the last ``delay + 1`` samples."""
        return self.delay + 1


def constant_line(delay: int, *, hold: bool = True) -> Line:
    """A constant delay of ``delay`` samples (>= 0; 0 passes the packet through)."""
    if delay < 0:
        raise ValueError(f"channel delay must be >= 0 samples (got {delay})")
    from teleop_mj.core.engine import CHANNEL_CONSTANT

    one = np.zeros(1, dtype=np.int64)
    return Line(CHANNEL_CONSTANT, int(delay), one, one.copy(), np.zeros(0, dtype=np.uint8), hold, None)


def network_line(delays: np.ndarray, lost: np.ndarray, *, reorder: bool, hold: bool) -> Line:
    """A lossy, jittery line: ``delays[k]`` the delay of the packet sent at k [samples], ``lost[k]`` its fate.

    Args:
        reorder: if False, a packet never overtakes the one sent before it (FIFO).
    """
    from teleop_mj.core.engine import CHANNEL_SCHEDULE, network_schedule

    delays = np.asarray(delays, dtype=np.int64)
    if not reorder:
        # FIFO: arrival times must not decrease, so a packet waits for its predecessor.
        arrivals = np.maximum.accumulate(np.arange(len(delays)) + delays)
        delays = arrivals - np.arange(len(delays))
    lost = np.ascontiguousarray(lost, dtype=np.uint8)
    ptr, src, age = network_schedule(delays, lost)
    return Line(CHANNEL_SCHEDULE, int(delays.max()) if len(delays) else 0, ptr, src, lost, hold, age)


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


def draws(cfg: ChannelConfig, *, delay: int, latency: int, steps: int,
          rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """The random part of a network line: each packet's end-to-end delay and its loss, drawn once.

    Args:
        cfg: a non-ideal channel section; delay: this direction's constant delay [samples]; latency: the
            coupling's (a trace's delays must be at least that); steps: packets (one per sample); rng: the
            line's own generator (jitter first, then losses: the order is part of the seeded results).

    Returns:
        delays (steps,) int64 [samples] (before the FIFO rule of ``reorder: false``), lost (steps,) bool.

    Raises:
        ConfigError: a delay trace with a delay below ``latency``, or a file that cannot be read.
    """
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
    return np.asarray(total, dtype=np.int64), lost


def create(cfg: ChannelConfig, *, direction: str, delay: int, latency: int, steps: int,
           rng: np.random.Generator, policy: str = "hold") -> Line:
    """Build one direction (``"ms"`` master -> slave or ``"sm"``) of the configured channel.

    Args:
        delay: the configured constant delay of this direction [samples].
        latency: the coupling's latency; the line delays by ``delay - latency`` so the end-to-end delay
            is exactly ``delay`` (:func:`~teleop_mj.core.couplings.spec.line_delay`).
        policy: the coupling's safe default for ``on_loss: default``.
    """
    chosen = policy if cfg.on_loss == "default" else cfg.on_loss
    if cfg.ideal:
        return constant_line(delay - latency, hold=chosen == "hold")
    total, lost = draws(cfg, delay=delay, latency=latency, steps=steps, rng=rng)
    return network_line(total - latency, lost, reorder=cfg.reorder, hold=chosen == "hold")
