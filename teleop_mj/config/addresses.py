"""Network addresses in a config (``operator.bind``, ``operator.peer`` of ``operator.type: udp``).

The schema checks their form (``HOST:PORT``); :func:`resolve_address` resolves the host, which needs the
system's resolver and so runs when the config is loaded (:func:`teleop_mj.config.loading.load`), not in
the schema: ``validate`` and ``run`` then refuse an unknown host alike, before any socket or run exists.
"""
from __future__ import annotations

import socket

from teleop_mj.errors import ConfigError

__all__ = ["check_host_port", "resolve_address"]


def check_host_port(value: str, *, what: str, port_zero: bool) -> str:
    """Check the form ``HOST:PORT`` (a host name or IPv4 address, a port 0..65535; 0 only if ``port_zero``).

    Args:
        value: the text; what: which address it is (``bind``, ``peer``), for the message.

    Returns:
        ``value`` unchanged.

    Raises:
        ValueError: the form is wrong (the caller names its key or option).
    """
    host, sep, port = value.rpartition(":")
    if not sep or not host or not port.isdigit() or not 0 <= int(port) <= 65535:
        raise ValueError("must be HOST:PORT with a port 0..65535, e.g. 127.0.0.1:47100")
    if int(port) == 0 and not port_zero:
        raise ValueError(f"the {what} port must be 1..65535")
    return value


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
