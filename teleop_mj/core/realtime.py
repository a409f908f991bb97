"""Real-time pacing: a run stepped one sample per period of wall-clock time (``sim.realtime: true``).

Sample k is *released* at t0 + k dt (t0: the start of the paced loop, after the first packet of a live
device). The compiled driver :func:`drive` runs the engine one sample per call of
:func:`teleop_mj.core.engine.run_block` from inside a compiled loop, and calls back into Python once per
sample (a ctypes callback, a few us) for what happens between two samples:

1. the reply of sample k-1 to a live device (its ``send``), if there is one;
2. the wait for the release of sample k: ``time.sleep`` until :data:`SPIN_S` before it, then a busy-wait
   on ``time.perf_counter`` (the sleep alone overshoots by 0.13 ms median, 0.32 ms at the 99th percentile
   on this 2-core machine under load: a tenth of a 1 ms period; see docs/live.md);
3. the input of sample k from the live device (its ``receive``: the newest packet, or the held value),
   written into the operator's precomputed input array, which the operator law reads at sample k.

Calling the engine from Python once per sample would cost ~0.4 ms here (the dispatcher checks and unboxes
its ~75 arguments at every call); from the compiled driver the call is native and the arguments are
unboxed once per run. The callback is a C function pointer passed as an argument (not a numba ``objmode``
block, whose cached form is recompiled on every load: ~10 s), so the driver is compiled once, for every
architecture, and loaded from the disk cache. No array is allocated per sample: the lateness table is
allocated before the loop.

The schedule is absolute (release k = t0 + k dt, never re-anchored): a late sample is followed by samples
run back to back until the loop is on time again, so simulated time keeps up with wall-clock time. A
sample's lateness is its start (the wake-up) minus its release; it *misses its deadline* when it starts
after the release of the next sample (lateness > dt: a whole period went by without it). The run's
metrics: ``deadline_misses``, ``max_lateness_ms``, the lateness percentiles ``jitter_p50_ms``,
``jitter_p90_ms``, ``jitter_p99_ms``; the trace gets ``rt_lateness`` [s] per sample.
"""
from __future__ import annotations

import ctypes
import time
from typing import Any, Protocol

import numpy as np
from llvmlite import ir
from numba import types
from numba.extending import intrinsic

from teleop_mj.jit import njit, ready
from teleop_mj.core.engine import run_block

__all__ = ["SPIN_S", "Exchange", "Pacer", "drive", "run_realtime", "pacing_metrics"]

#: The last part of the wait for a release that is busy-waited [s] (measured: docs/live.md).
SPIN_S = 0.2e-3

#: The C signature of the Python callback the compiled driver calls between two samples.
_CALLBACK = ctypes.CFUNCTYPE(ctypes.c_int64, ctypes.c_int64)


@intrinsic
def _call_back(typingctx, fn, k):
    """Call the C function at address ``fn`` as ``int64 fn(int64 k)`` (a ctypes callback into Python)."""
    sig = types.int64(types.int64, types.int64)

    def codegen(context, builder, signature, args):
        i64 = ir.IntType(64)
        fnty = ir.FunctionType(i64, [i64])
        return builder.call(builder.inttoptr(args[0], fnty.as_pointer()), [args[1]])

    return sig, codegen


# The engine's arguments after k0, k1 as one star-argument tuple of its own signature's types: the laws are
# then first-class functions (as for the engine), so one compiled driver serves every architecture and is
# kept in the disk cache (typed from the call, each law would be its own dispatcher type, compiled afresh).
_DRIVE_SIG = types.int64(types.int64, types.int64, types.int64,
                         types.StarArgTuple(tuple(run_block.signature.args[2:])))


@njit(_DRIVE_SIG)
def drive(k0, k1, between, *args):
    """Run samples k0 .. k1-1 of :func:`~teleop_mj.core.engine.run_block` (``args``: its arguments after
    k0, k1) one at a time, calling ``between(k)`` before each (the address of an ``int64(int64)`` C
    function: the session's ctypes callback, which takes the interpreter lock the caller already holds); a
    non-zero answer stops the run before sample k. Returns the first sample not run."""
    for k in range(k0, k1):
        if _call_back(between, k) != 0:
            return k
        run_block(k, k + 1, *args)
    return k1


class Exchange(Protocol):
    """What a live link gives the paced loop (:class:`teleop_mj.io.device_link.DeviceLink` is one)."""

    def prepare(self, ref: np.ndarray, base: np.ndarray) -> None:
        """``ref``: the operator's input array (the law reads it at sample k); ``base``: the (8, steps)
        table of the base signals (row order :data:`~teleop_mj.core.signals.BASE_SIGNALS`)."""

    def start(self) -> None:
        """Wait for the peer's first input (raise if it never comes)."""

    def receive(self, k: int, now: float) -> str | None:
        """Write sample k's input into ``ref``; a reason to stop the run now, or None."""

    def send(self, k: int) -> None:
        """Reply with sample k's results (it has just run)."""

    def finish(self, n: int, *, stopped: bool) -> None:
        """The run is over after n samples (``stopped``: by the link's own safe stop)."""

    def signals(self, n: int) -> dict[str, np.ndarray]:
        """The link's per-sample signals of the n samples run."""

    def metrics(self, n: int) -> dict[str, Any]:
        """The link's metrics."""


class Pacer:
    """Waits for each sample's release and records how late it woke.

    Args:
        steps: samples of the run; dt: the period [s]; spin: the busy-waited end of each wait [s].
    """

    def __init__(self, steps: int, dt: float, *, spin: float = SPIN_S) -> None:
        self.dt, self.spin = dt, spin
        self.t0 = 0.0
        #: (steps,) start minus release of each sample run [s] (>= 0).
        self.lateness = np.zeros(steps)

    def wait(self, k: int) -> float:
        """Return at (or after) the release of sample k, t0 + k dt; the wall time of the start [s]."""
        release = self.t0 + k * self.dt
        now = time.perf_counter()
        if release - now > self.spin:
            time.sleep(release - now - self.spin)
        while now < release:
            now = time.perf_counter()
        self.lateness[k] = now - release
        return now


def pacing_metrics(lateness: np.ndarray, dt: float) -> dict[str, Any]:
    """``deadline_misses`` (samples started more than dt after their release), ``max_lateness_ms`` and the
    lateness percentiles ``jitter_p50_ms``, ``jitter_p90_ms``, ``jitter_p99_ms`` of ``lateness`` (n,) [s]."""
    if not len(lateness):
        return {"deadline_misses": 0, "max_lateness_ms": None, "jitter_p50_ms": None, "jitter_p90_ms": None,
                "jitter_p99_ms": None}
    p50, p90, p99 = np.percentile(lateness, [50, 90, 99]) * 1e3
    return {"deadline_misses": int(np.count_nonzero(lateness > dt)), "max_lateness_ms": float(lateness.max() * 1e3),
            "jitter_p50_ms": float(p50), "jitter_p90_ms": float(p90), "jitter_p99_ms": float(p99)}


class _Session:
    """The Python between two samples of one paced run (see the module docstring)."""

    def __init__(self, batch, pacer: Pacer, exchange: Exchange | None) -> None:
        self.done, self.pacer, self.exchange = batch.done, pacer, exchange
        self.stop_reason: str | None = None
        self.error: BaseException | None = None

    def between(self, k: int) -> int:
        """The ctypes callback before sample k: 0 to run it, 1 to stop before it (the world left its
        bounds, the link asked for its safe stop, or an exception, kept in ``error`` and re-raised by
        :func:`run_realtime` once the compiled driver has returned: it cannot cross the C frame)."""
        try:
            if k > 0:
                if self.done[0] >= 0:
                    return 1  # the engine stopped the world at its bounds
                if self.exchange is not None:
                    self.exchange.send(k - 1)
            now = self.pacer.wait(k)
            if self.exchange is not None:
                reason = self.exchange.receive(k, now)
                if reason is not None:
                    self.stop_reason = reason
                    return 1
            return 0
        except BaseException as exc:  # noqa: BLE001  Ctrl-C, SIGTERM, a socket error: re-raised after the loop
            self.error = exc
            return 1


def run_realtime(sim, *, exchange: Exchange | None = None):
    """Run ``sim`` (a :class:`~teleop_mj.core.loop.Simulation` not run yet) paced to wall-clock time,
    exchanging each sample with ``exchange`` (a live device) if given. Returns its
    :class:`~teleop_mj.core.loop.Result`, with the pacing metrics (:func:`pacing_metrics`), the link's
    metrics and signals, and ``rt_lateness`` [s]. A stop asked by the link ends the run there (its reason
    is ``Result.reason``); the engine's own bounds stop it as in any run."""
    if sim._ran:
        raise RuntimeError("a Simulation runs once; build a new one")
    sim._ran = True
    steps, dt = sim.steps, sim.dt
    batch = sim.batch()
    args = batch._args
    ready(drive)  # compiled (or loaded from the cache) before the clock starts
    pacer = Pacer(steps, dt)
    session = _Session(batch, pacer, exchange)
    if exchange is not None:
        exchange.prepare(sim.operator.ref, batch.base[0])
        exchange.start()
    callback = _CALLBACK(session.between)  # referenced here until the driver returns
    address = ctypes.cast(callback, ctypes.c_void_p).value
    pacer.t0 = t0 = time.perf_counter()
    k = drive(0, steps, address, *args)
    del callback
    loop_s = time.perf_counter() - t0
    # the samples run: up to a world's bounds (the engine's done), or to a stop or an error between samples
    n = int(batch.samples()[0]) if session.stop_reason is None and session.error is None else k
    if session.stop_reason is not None:
        batch.done[0] = n
    if exchange is not None:
        if session.error is None and session.stop_reason is None and batch.done[0] < 0:
            exchange.send(n - 1)  # the last sample's reply; after a stop the final packet says it all
        exchange.finish(n, stopped=session.stop_reason is not None)
    if session.error is not None:
        raise session.error
    result = batch.result(0, loop_s=loop_s, us_per_step=loop_s / max(n, 1) * 1e6, bad_qacc=sim.plant.bad_qacc(),
                          stopped=session.stop_reason)
    result.signals["rt_lateness"] = pacer.lateness[:n]
    result.metrics.update(pacing_metrics(pacer.lateness[:n], dt))
    if exchange is not None:
        result.signals.update(exchange.signals(n))
        result.metrics.update(exchange.metrics(n))
        result.metrics["safe_stop"] = session.stop_reason is not None
    return result
