"""The simulator's end of a live device's UDP link (``operator.type: udp``, docs/live.md).

A non-blocking UDP socket (the standard library's ``socket``: one datagram per sample needs nothing
more) bound to ``operator.bind``. Between two samples the paced loop (:mod:`teleop_mj.core.realtime`)
calls :meth:`DeviceLink.send` (the reply of the sample just run) and :meth:`DeviceLink.receive`: every
datagram waiting is read; the newest valid one (highest ``seq``) is sample k's input, written into the
operator's input array (force mode: f_h(k); state mode: x_dev(k), v_dev(k) of the virtual coupling). A
sample with no fresh packet *holds* the last input (counted: ``held_samples``, and ``device_held`` in the
trace). After ``operator.timeout`` ms without a valid packet the run makes its **safe stop**: it ends
before that sample, the device is sent a last packet flagged ``STOP | END`` with zero forces, and the
reason says so. Before the run, :meth:`DeviceLink.start` waits up to ``operator.start_timeout`` s for
the first packet, else :class:`~teleop_mj.errors.LiveError` (exit 1).

The peer: ``operator.peer`` if set (packets are accepted from its host only); else the sender of the first
valid packet, and packets from any other address are refused (``peer``).
"""
from __future__ import annotations

import math
import select
import socket
import time
from typing import Any

import numpy as np

from teleop_mj.config import UdpOperator
from teleop_mj.config.addresses import resolve_address
from teleop_mj.errors import LiveError
from teleop_mj.io.device_packets import (DOWNLINK, END, HELD, MAGIC_DOWN, REASONS, STOP, VERSION, PacketError,
                                         decode_uplink)

__all__ = ["DeviceLink", "parse_address"]


#: ``HOST:PORT`` -> (IPv4 address, port), ConfigError naming the key (:mod:`teleop_mj.config.addresses`).
parse_address = resolve_address


class DeviceLink:
    """The UDP endpoint of one live run, bound at construction (see the module docstring).

    Args:
        cfg: the ``operator`` section (``type: udp``); steps, dt: the run's samples and period [s].

    Raises:
        ConfigError: ``operator.bind``/``operator.peer`` cannot be resolved.
        LiveError: the address cannot be bound (in use, not local).
    """

    def __init__(self, cfg: UdpOperator, *, steps: int, dt: float) -> None:
        self.cfg, self.steps, self.dt = cfg, steps, dt
        self.mode = cfg.mode
        bind = parse_address(cfg.bind, key="operator.bind")
        self.peer = parse_address(cfg.peer, key="operator.peer") if cfg.peer else None
        # configured peer: packets from its host (a device may send from another port than it listens on);
        # learned peer: from its address only
        self._peer_host = self.peer[0] if self.peer else None
        self._peer_addr: tuple[str, int] | None = None
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            self.sock.bind(bind)
        except OSError as exc:
            self.sock.close()
            raise LiveError(f"operator.bind: cannot listen on {cfg.bind} ({exc.strerror or exc})") from None
        self.sock.setblocking(False)
        self.address: tuple[str, int] = self.sock.getsockname()
        self.timeout = cfg.timeout * 1e-3
        self._rx = bytearray(2048)  # larger than a packet: an oversized datagram is seen whole, and refused
        self._rxv = memoryview(self._rx)
        self._tx = bytearray(DOWNLINK.size)
        #: (steps,) 1 where sample k held the last input.
        self.held = np.zeros(steps, dtype=np.uint8)
        #: (steps,) the seq of the packet each sample used.
        self.seq = np.full(steps, -1, dtype=np.int64)
        self.rejected = dict.fromkeys(REASONS, 0)
        self.accepted = 0
        self.send_errors = 0
        self.last_seq = -1
        self._a = self._b = 0.0
        self._fresh = False
        self._last_rx = 0.0
        self.max_silence = 0.0
        self.ref: np.ndarray | None = None
        self.base: np.ndarray | None = None

    def prepare(self, ref: np.ndarray, base: np.ndarray) -> None:
        """``ref``: the operator's input, (1, steps) forces or (2, steps) positions and velocities; ``base``:
        the run's (8, steps) base table (the replies read tau_m, f_h, x_m, v_m from it)."""
        want = (2 if self.mode == "state" else 1, self.steps)
        if ref.shape != want:
            raise ValueError(f"the operator's input has shape {ref.shape}, expected {want}")
        self.ref, self.base = ref, base

    # -- receiving ------------------------------------------------------------------------------------------
    def _drain(self, now: float) -> None:
        """Read every waiting datagram; keep the newest valid one as the pending input."""
        while True:
            try:
                n, addr = self.sock.recvfrom_into(self._rx)
            except (BlockingIOError, InterruptedError):
                return
            except OSError:  # an ICMP error of an earlier send (some systems report it here): not a packet
                continue
            try:
                if (addr != self._peer_addr) if self._peer_addr is not None else (
                        self._peer_host is not None and addr[0] != self._peer_host):
                    raise PacketError("peer", f"a packet from {addr[0]}:{addr[1]}, not the device")
                p = decode_uplink(self._rxv[:n], mode=self.mode, after=self.last_seq)
            except PacketError as exc:
                self.rejected[exc.reason] += 1
                continue
            if self.peer is None:
                self.peer = self._peer_addr = addr
            self.last_seq, self._a, self._b = p.seq, p.a, p.b
            self.accepted += 1
            self._fresh = True
            self._last_rx = now

    def start(self) -> None:
        """Wait up to ``operator.start_timeout`` s for the first valid packet (it is sample 0's input).

        Raises:
            LiveError: none came (one line: where the simulator listened, for how long).
        """
        deadline = time.monotonic() + self.cfg.start_timeout
        while not self._fresh:
            left = deadline - time.monotonic()
            if left <= 0:
                bad = sum(self.rejected.values())
                why = f" ({bad} packet(s) refused: {self._refused()})" if bad else ""
                raise LiveError(f"operator.start_timeout: no packet from the device on "
                                f"{self.address[0]}:{self.address[1]} within {self.cfg.start_timeout:g} s{why}")
            select.select([self.sock], [], [], min(left, 0.1))
            self._drain(time.perf_counter())

    def _refused(self) -> str:
        return ", ".join(f"{k} {v}" for k, v in self.rejected.items() if v)

    def receive(self, k: int, now: float) -> str | None:
        """Write sample k's input (the newest packet, or the held one); the safe stop's reason once the
        device has been silent for longer than ``operator.timeout``, else None."""
        self._drain(now)
        if self._fresh:
            self._fresh = False
        else:
            silence = now - self._last_rx
            if silence > self.max_silence:
                self.max_silence = silence
            if silence > self.timeout:
                return (f"safe stop at t = {k * self.dt:.3f} s (sample {k}): no packet from the device for "
                        f"{silence * 1e3:.0f} ms (operator.timeout = {self.cfg.timeout:g} ms); the device was "
                        f"sent zero force")
            self.held[k] = 1
        self.seq[k] = self.last_seq
        ref = self.ref
        ref[0, k] = self._a
        if self.mode == "state":
            ref[1, k] = self._b
        return None

    # -- sending --------------------------------------------------------------------------------------------
    def _send(self, k: int, flags: int, tau_m: float, f_h: float, x_m: float, v_m: float) -> None:
        DOWNLINK.pack_into(self._tx, 0, MAGIC_DOWN, VERSION, flags, k, int(self.seq[k]) if k >= 0 else -1,
                           k * self.dt, tau_m, f_h, x_m, v_m)
        try:
            self.sock.sendto(self._tx, self.peer)
        except OSError:  # a full buffer or an unreachable peer: the device holds, as for a lost packet
            self.send_errors += 1

    def send(self, k: int) -> None:
        """Reply with sample k: tau_m(k), f_h(k), x_m(k), v_m(k) (the forces held over [k, k+1))."""
        b = self.base
        self._send(k, HELD if self.held[k] else 0, b[6, k], b[4, k], b[0, k], b[2, k])

    def finish(self, n: int, *, stopped: bool) -> None:
        """The last packet (``END``, and ``STOP`` after a safe stop): zero forces, the last state; then close."""
        if self.peer is not None and n > 0:
            b = self.base
            self._send(n - 1, END | (STOP if stopped else 0), 0.0, 0.0, b[0, n - 1], b[2, n - 1])
        self.close()

    def close(self) -> None:
        """Close the socket (idempotent: :meth:`finish` closes it, the caller's ``finally`` again)."""
        self.sock.close()

    # -- results --------------------------------------------------------------------------------------------
    def signals(self, n: int) -> dict[str, np.ndarray]:
        """``device_held`` (1 where the sample held the last input); state mode: ``x_dev``, ``v_dev``."""
        out = {"device_held": self.held[:n].astype(float)}
        if self.mode == "state":
            out["x_dev"] = self.ref[0, :n]
            out["v_dev"] = self.ref[1, :n]
        return out

    def metrics(self, n: int) -> dict[str, Any]:
        """``held_samples``, ``packets_received`` (accepted), ``packets_rejected``, ``max_silence_ms`` (the
        longest wait for a packet a sample saw), ``safe_stop`` is added by the caller."""
        return {"held_samples": int(np.count_nonzero(self.held[:n])), "packets_received": self.accepted,
                "packets_rejected": int(sum(self.rejected.values())),
                "max_silence_ms": self.max_silence * 1e3 if math.isfinite(self.max_silence) else None}
