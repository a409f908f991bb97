"""Network addresses in a config (``operator.bind``, ``operator.peer`` of ``operator.type: udp``).

The schema checks their form (``HOST:PORT``); :func:`resolve_address` resolves the host, which needs the
system's resolver and so runs when the config is loaded (:func:`teleop_mj.config.loading.load`), not in
the schema: ``validate`` and ``run`` then refuse an unknown host alike, before any socket or run exists.
"""
from __future__ import annotations

import socket

from teleop_mj.errors import ConfigError

__all__ = ["resolve_address"]


def resolve_address(text: str, *, key: str) -> tuple[str, int]:
    """``HOST:PORT`` as an (IPv4 address, port) pair.

    Args:
        text: ``HOST:PORT``, already checked in form by the schema (a port 0..65535).
        key: the config key (or option) named in the error.

    Raises:
        ConfigError: one line naming ``key``, when the host does not resolve to an IPv4 address.
    """
    host, _, port = text.rpartition(":")
    try:
        info = socket.getaddrinfo(host, int(port), socket.AF_INET, socket.SOCK_DGRAM)
    except (socket.gaierror, UnicodeError, ValueError) as exc:
        raise ConfigError(f"{key}: cannot resolve {host!r} ({exc})") from None
    return info[0][4][0], int(port)
