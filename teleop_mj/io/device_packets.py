"""The live device's packets (``operator.type: udp``): byte layouts, encoder and decoder (docs/live.md).

Every packet is one UDP datagram, little-endian, fixed size, starting with a 4-byte magic and a version:

* device -> simulator, :data:`UPLINK`, 40 bytes: ``magic b"TMJU"``, ``version`` u16, ``mode`` u16
  (1 force, 2 state), ``seq`` u64 (the device's packet counter, +1 per packet), ``t_dev`` f64 (the
  device's clock [s], informational), ``a`` f64 (force [N], or position [m]), ``b`` f64 (0, or velocity
  [m/s]).
* simulator -> device, :data:`DOWNLINK`, 64 bytes: ``magic b"TMJS"``, ``version`` u16, ``flags`` u16
  (:data:`HELD`, :data:`STOP`, :data:`END`), ``k`` u64 (sample index), ``ack`` i64 (the ``seq`` of the
  packet sample k used, -1 none), ``t`` f64 (t_k [s]), ``tau_m`` f64 [N], ``f_h`` f64 [N], ``x_m`` f64
  [m], ``v_m`` f64 [m/s].

A packet is refused (:class:`PacketError`, its ``reason`` one of :data:`REASONS`) when its size, magic,
version or mode is not the expected one, a value is not finite, or its ``seq`` is not newer than the last
one accepted (``stale``: a duplicate, or overtaken by a newer one).
"""
from __future__ import annotations

import math
import struct
from dataclasses import dataclass

from teleop_mj.errors import InputError

__all__ = ["VERSION", "UPLINK", "DOWNLINK", "MAGIC_UP", "MAGIC_DOWN", "MODES", "HELD", "STOP", "END", "REASONS",
           "PacketError", "Uplink", "Downlink", "encode_uplink", "decode_uplink", "encode_downlink",
           "decode_downlink"]

VERSION = 1
MAGIC_UP, MAGIC_DOWN = b"TMJU", b"TMJS"
#: ``operator.mode`` -> the uplink's mode code.
MODES = {"force": 1, "state": 2}
_MODE_NAMES = {v: k for k, v in MODES.items()}
UPLINK = struct.Struct("<4sHHQddd")
DOWNLINK = struct.Struct("<4sHHQqddddd")
#: Downlink flags: sample k used a held input (no fresh packet); the simulator made its safe stop (render
#: zero from now on); the session is over (the last packet; forces zero).
HELD, STOP, END = 1, 2, 4
#: Why a packet is refused.
REASONS = ("size", "magic", "version", "mode", "nonfinite", "stale", "peer")


class PacketError(InputError):
    """A packet the simulator (or the client) refuses; ``reason`` is one of :data:`REASONS`."""

    def __init__(self, reason: str, message: str) -> None:
        super().__init__(message)
        self.reason = reason


@dataclass(frozen=True)
class Uplink:
    """A decoded device packet: ``mode`` (``force``/``state``), ``seq``, ``t_dev`` [s], ``a``, ``b``."""

    mode: str
    seq: int
    t_dev: float
    a: float
    b: float


@dataclass(frozen=True)
class Downlink:
    """A decoded simulator packet (fields as :data:`DOWNLINK`)."""

    flags: int
    k: int
    ack: int
    t: float
    tau_m: float
    f_h: float
    x_m: float
    v_m: float


def encode_uplink(seq: int, t_dev: float, a: float, b: float = 0.0, *, mode: str = "force") -> bytes:
    """The device's packet: force mode ``a`` = f_h [N] (``b`` 0); state mode ``a`` = x [m], ``b`` = v [m/s]."""
    return UPLINK.pack(MAGIC_UP, VERSION, MODES[mode], seq, t_dev, a, b)


def _check(data, size: int, magic: bytes) -> tuple:
    if len(data) != size:
        raise PacketError("size", f"a packet of {len(data)} bytes (expected {size})")
    fields = (UPLINK if size == UPLINK.size else DOWNLINK).unpack_from(data)
    if fields[0] != magic:
        raise PacketError("magic", f"magic {fields[0]!r} (expected {magic!r})")
    if fields[1] != VERSION:
        raise PacketError("version", f"version {fields[1]} (this simulator speaks {VERSION})")
    return fields


def decode_uplink(data, *, mode: str | None = None, after: int = -1) -> Uplink:
    """Decode a device packet; ``mode``: the one expected (None: either); ``after``: the last ``seq``
    accepted (the packet must be newer). Raises :class:`PacketError`."""
    _, _, code, seq, t_dev, a, b = _check(data, UPLINK.size, MAGIC_UP)
    names = _MODE_NAMES
    if code not in names or (mode is not None and names[code] != mode):
        raise PacketError("mode", f"mode {code} (expected {MODES[mode] if mode else '1 or 2'})")
    if not (math.isfinite(t_dev) and math.isfinite(a) and math.isfinite(b)):
        raise PacketError("nonfinite", f"non-finite values (t {t_dev}, a {a}, b {b})")
    if seq <= after:
        raise PacketError("stale", f"seq {seq} is not newer than {after}")
    return Uplink(names[code], seq, t_dev, a, b)


def encode_downlink(k: int, ack: int, t: float, tau_m: float, f_h: float, x_m: float, v_m: float, *,
                    flags: int = 0) -> bytes:
    """The simulator's reply for sample k (see :data:`DOWNLINK`)."""
    return DOWNLINK.pack(MAGIC_DOWN, VERSION, flags, k, ack, t, tau_m, f_h, x_m, v_m)


def decode_downlink(data) -> Downlink:
    """Decode a simulator packet. Raises :class:`PacketError`."""
    _, _, flags, k, ack, t, tau_m, f_h, x_m, v_m = _check(data, DOWNLINK.size, MAGIC_DOWN)
    return Downlink(flags, k, ack, t, tau_m, f_h, x_m, v_m)
