"""An example live device: replays a recorded trajectory to a simulator over UDP (``teleop-mj device``).

It is what a haptic device's driver does, with a file in place of the hardware: every period dt it sends
one packet (docs/live.md; :mod:`teleop_mj.io.device_packets`) with the trajectory's value at its own time
t = i dt (force mode: f [N]; state mode: x [m], v [m/s]), and reads the simulator's replies (tau_m, f_h,
x_m, v_m, the sample index, the seq used). A real driver would render the reply's force; this one logs it.

The trajectory: a ``trace.npz`` of a run (force mode: ``f_h``; state mode: ``x_m`` and ``v_m``, or the
signals named) or a CSV with a header row, ``t,f`` or ``t,x[,v]`` (or the trace's names ``t,f_h``,
``t,x_m[,v_m]``; v by central differences if absent; blank and ``#`` lines skipped, as a replay's CSV),
linearly interpolated at t = i dt and held at its last value after its end. The client sends until the
simulator's last packet (``END``) arrives, or for ``duration`` s; ``pause_at``/``pause_for`` and ``stop_at``
emulate a late and a silent device (docs/live.md: hold and safe stop), in the simulator's time (the ``t``
of its latest reply), so that they fall where they are meant to whenever the simulator started.
"""
from __future__ import annotations

import csv
import select
import socket
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from teleop_mj.errors import InputError
from teleop_mj.io.device_packets import END, PacketError, decode_downlink, encode_uplink

__all__ = ["Trajectory", "load_trajectory", "ClientLog", "run_client", "SPIN_S"]

#: The busy-waited end of each wait for a send time [s] (as the simulator's pacer).
SPIN_S = 0.2e-3


@dataclass(frozen=True)
class Trajectory:
    """What the client replays: times ``t`` (n,) [s], ``a`` (n,) force [N] or position [m], ``b`` (n,)
    velocity [m/s] (zeros in force mode)."""

    t: np.ndarray
    a: np.ndarray
    b: np.ndarray

    def at(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(a, b) at times ``t`` (linear interpolation, the end values held outside)."""
        return np.interp(t, self.t, self.a), np.interp(t, self.t, self.b)


def load_trajectory(path: str | Path, *, mode: str, signals: tuple[str, ...] | None = None) -> Trajectory:
    """Read a trace.npz or a CSV (see the module docstring). Raises InputError naming the file."""
    path = Path(path)
    try:
        if path.suffix == ".npz":
            with np.load(path, allow_pickle=False) as z:
                names = signals or (("f_h",) if mode == "force" else ("x_m", "v_m"))
                missing = [n for n in ("t", *names) if n not in z.files]
                if missing:
                    raise InputError(f"{path}: no signal {', '.join(missing)} (it has {', '.join(z.files)})")
                t = np.asarray(z["t"], dtype=float)
                cols = [np.asarray(z[n], dtype=float) for n in names]
        else:
            with path.open(newline="") as fh:
                # the replay operator's CSV convention (config/recorded.py): blank and ``#`` lines skipped
                rows = [r for r in csv.reader(fh) if any(c.strip() for c in r) and not r[0].lstrip().startswith("#")]
            if not rows:
                raise InputError(f"{path}: empty")
            head = [h.strip() for h in rows[0]]
            wants = (("t", "f"), ("t", "f_h")) if mode == "force" else (("t", "x"), ("t", "x_m"))
            if tuple(head[:2]) not in wants:
                raise InputError(f"{path}: the header must start with {' or '.join(','.join(w) for w in wants)} "
                                 f"(got {','.join(head)})")
            data = np.array([[float(v) for v in r] for r in rows[1:] if r], dtype=float)
            if data.ndim != 2 or data.shape[0] < 2 or data.shape[1] != len(head):
                raise InputError(f"{path}: needs at least two rows of {len(head)} numbers")
            t, cols = data[:, 0], [data[:, j] for j in range(1, data.shape[1])]
    except (OSError, ValueError) as exc:
        if isinstance(exc, InputError):
            raise
        raise InputError(f"{path}: cannot read ({exc})") from None
    if len(t) < 2 or not np.all(np.diff(t) > 0):
        raise InputError(f"{path}: t must hold at least two increasing times")
    if not all(np.all(np.isfinite(c)) for c in (t, *cols)):
        raise InputError(f"{path}: non-finite values")
    a = cols[0]
    b = cols[1] if len(cols) > 1 else (np.gradient(a, t) if mode == "state" else np.zeros_like(a))
    return Trajectory(t, a, b)


@dataclass(frozen=True)
class ClientLog:
    """What the client sent and received.

    Attributes:
        sent_seq, sent_t, sent_a, sent_b: (m,) each packet sent: seq, device time [s], values.
        recv: name -> (r,) array of every valid reply (``k, ack, flags, t, tau_m, f_h, x_m, v_m``).
        ended: the simulator's last packet (``END``) arrived; refused: replies refused by the decoder.
    """

    sent_seq: np.ndarray
    sent_t: np.ndarray
    sent_a: np.ndarray
    sent_b: np.ndarray
    recv: dict[str, np.ndarray]
    ended: bool
    refused: int

    def save(self, path: str | Path) -> None:
        np.savez(path, sent_seq=self.sent_seq, sent_t=self.sent_t, sent_a=self.sent_a, sent_b=self.sent_b,
                 ended=self.ended, refused=self.refused, **{f"recv_{k}": v for k, v in self.recv.items()})


_RECV = ("k", "ack", "flags", "t", "tau_m", "f_h", "x_m", "v_m")


def run_client(target: tuple[str, int], traj: Trajectory, *, mode: str, dt: float, duration: float | None = None,
               pause_at: float | None = None, pause_for: float = 0.0, stop_at: float | None = None,
               linger: float = 2.0, bind: tuple[str, int] = ("0.0.0.0", 0)) -> ClientLog:
    """Send ``traj`` to the simulator at ``target`` one packet per ``dt`` [s] (see the module docstring).

    Args:
        duration: send for at most this long [s] (None: until the simulator's ``END``).
        pause_at, pause_for: send nothing while the simulator's time is in [pause_at, pause_at + pause_for)
            [s] (a late device).
        stop_at: send nothing once the simulator's time reaches it [s] (a silent device); wait for ``END``.
        linger: give up this long [s] after the last send without any reply (the simulator is gone).
    """
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.bind(bind)
    sock.setblocking(False)
    buf = bytearray(2048)
    view = memoryview(buf)
    n_max = None if duration is None else int(round(duration / dt))
    sent: list[tuple[int, float, float, float]] = []
    recv: list[tuple] = []
    refused = 0
    ended = False
    t0 = time.perf_counter()
    last_reply = t0
    sim_t = -np.inf  # the simulator's time, from its latest reply
    stopped_at = None
    i = 0
    try:
        while not ended:
            t = i * dt
            release = t0 + t
            now = time.perf_counter()
            if release - now > SPIN_S:
                # sleep until just before the send time, or until a reply arrives
                select.select([sock], [], [], release - now - SPIN_S)
            while True:  # read every reply waiting
                try:
                    n, _ = sock.recvfrom_into(buf)
                except (BlockingIOError, InterruptedError):
                    break
                except OSError:  # the simulator's port is not open (yet): an ICMP error of a send
                    continue
                try:
                    d = decode_downlink(view[:n])
                except PacketError:
                    refused += 1
                    continue
                last_reply = time.perf_counter()
                sim_t = max(sim_t, d.t)
                recv.append((d.k, d.ack, d.flags, d.t, d.tau_m, d.f_h, d.x_m, d.v_m))
                if d.flags & END:
                    ended = True
            if ended:
                break
            now = time.perf_counter()
            if now < release:
                continue  # woken by a reply: read, then wait again
            silent = (stop_at is not None and sim_t >= stop_at) or (n_max is not None and i >= n_max)
            paused = pause_at is not None and pause_at <= sim_t < pause_at + pause_for
            if silent and stopped_at is None:
                stopped_at = now
            if not (silent or paused):
                a, b = float(np.interp(t, traj.t, traj.a)), float(np.interp(t, traj.t, traj.b))
                sock.sendto(encode_uplink(len(sent), t, a, b, mode=mode), target)
                sent.append((len(sent), t, a, b))
            if silent and now - max(last_reply, stopped_at) > linger:
                break  # nothing more will come
            if not recv and now - t0 > linger + 60.0:
                break  # the simulator never answered
            i += 1
    finally:
        sock.close()
    s = np.array(sent, dtype=float).reshape(-1, 4)
    r = np.array(recv, dtype=float).reshape(-1, len(_RECV))
    fields = {name: r[:, j].astype(np.int64) if name in ("k", "ack", "flags") else r[:, j]
              for j, name in enumerate(_RECV)}
    return ClientLog(s[:, 0].astype(np.int64), s[:, 1], s[:, 2], s[:, 3], fields, ended, refused)
