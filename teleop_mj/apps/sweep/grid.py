"""Sweep grids: ``--grid KEY=V1,V2,...`` and ``--grid KEY=START:STOP:N`` axes, and their cartesian product.

Values are parsed as YAML, like ``--set`` (``10`` is an int, ``0.5`` a float, ``pp`` a string), so an
int-typed key such as ``channel.delay`` receives ints. A range ``START:STOP:N`` gives N evenly spaced values
from START to STOP inclusive (``numpy.linspace``). Whether they are ints or floats follows the *config
schema* of the key, resolved through the pydantic models (and, under ``architecture``, the model of every
architecture the sweep runs):

- an int key (``channel.delay``, ``sim.seed``): START and STOP must be integers; the values are rounded to
  the nearest integer (half away from zero), so ``channel.delay=0:400:20`` gives 0, 21, 42, ..., 400.
  If rounding merges values (``0:5:20``) the axis is rejected: ask for fewer points.
- a float key (``environment.stiffness``): floats, ``100:5000:20`` gives 100.0, 357.89..., 5000.0.
- a key the schema cannot type (rare): ints when START, STOP are ints and every value is integral.

A point is a tuple of ``(key, value)`` in axis order; the first axis varies slowest (``itertools.product``).
"""
from __future__ import annotations

import itertools
import math
import re
import types
import typing
from dataclasses import dataclass
from typing import Any, Iterator, Union

import numpy as np
import yaml
from pydantic import BaseModel

from teleop_mj.config import Experiment, parse_yaml, short_text
from teleop_mj.errors import ConfigError
from teleop_mj.core.resources import DEFAULT_MAX_POINTS, check_grid_size

__all__ = ["Axis", "Point", "parse_grid", "parse_axis", "points", "key_kind", "format_value", "point_key"]

#: A sweep point: the overridden ``(key, value)`` pairs, in axis order.
Point = tuple[tuple[str, Any], ...]

_RANGE = re.compile(r"^([^:,\[\]{}]*):([^:,\[\]{}]*):([^:,\[\]{}]*)$")


@dataclass(frozen=True)
class Axis:
    """One swept key and its values (in the order they were given)."""

    key: str
    values: tuple[Any, ...]

    def __post_init__(self) -> None:
        if not self.values:
            raise ConfigError(f"--grid {self.key}: no values")


def format_value(value: Any) -> str:
    """The canonical text of a value: ``repr`` for floats (round-trips exactly), ``true``/``false``,
    empty for None, JSON-like YAML flow for lists and mappings, the string itself otherwise."""
    if value is None:
        return ""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        return repr(value)
    if isinstance(value, int):
        return str(value)
    if isinstance(value, (list, tuple, dict)):
        return yaml.safe_dump(value, default_flow_style=True, width=1 << 30).strip()
    return str(value)


def point_key(point: Point) -> tuple[str, ...]:
    """The stable identity of a point: the canonical text of its values, in axis order."""
    return tuple(format_value(v) for _, v in point)


def _split_top_level(raw: str) -> list[str]:
    """Split on commas outside brackets, so ``[1, 2],[3, 4]`` is two values."""
    parts, depth, cur = [], 0, []
    for ch in raw:
        if ch in "[{":
            depth += 1
        elif ch in "]}":
            depth -= 1
        if ch == "," and depth == 0:
            parts.append("".join(cur))
            cur = []
        else:
            cur.append(ch)
    parts.append("".join(cur))
    return parts


def _yaml(key: str, text: str) -> Any:
    """A value parsed as ``--set`` does (:func:`teleop_mj.config.parse_yaml`: safe, depth-limited)."""
    try:
        return parse_yaml(text)
    except yaml.YAMLError:
        raise ConfigError(f"--grid {key}: cannot parse value {short_text(text.strip())}") from None
    except ConfigError as exc:  # a list as a key, too deep
        raise ConfigError(f"--grid {key}: cannot parse value {short_text(text.strip())} ({exc})") from None


# --------------------------------------------------------------------------------------------------------
# What type does the schema give a key?


def _flatten(annotation: Any) -> list[Any]:
    """The alternatives of an annotation, with Annotated/Optional/Union unwrapped."""
    origin = typing.get_origin(annotation)
    if origin is typing.Annotated:
        return _flatten(typing.get_args(annotation)[0])
    if origin is Union or origin is types.UnionType:
        return [a for arg in typing.get_args(annotation) for a in _flatten(arg)]
    return [annotation]


def _type_tag(model: type[BaseModel]) -> Any:
    field = model.model_fields.get("type")
    if field is None:
        return None
    args = typing.get_args(field.annotation)
    return args[0] if len(args) == 1 else None


def key_kind(data: dict, key: str, *, architectures: tuple[str, ...] = ()) -> str | None:
    """``"int"``, ``"float"``, ``"other"`` for a key of the experiment schema, None if it cannot be typed.

    Args:
        data: the sweep's base config mapping (resolved, with ``--set`` applied); used to pick the model of
            a discriminated section (``operator.type``).
        key: dotted key path, e.g. ``channel.delay`` or ``architecture.k_s``.
        architectures: the architecture types the sweep runs (for keys under ``architecture``); an int in
            any of them makes the key ``"int"``; the key is unknown only if none of them has it (the
            types without it fail point by point, as for any swept section type).

    Raises:
        ConfigError: the key names a field that no model has (``--grid master.mas: unknown key``).
    """
    from teleop_mj.config.registry import config_model  # every registered architecture, old and compiled

    parts = key.split(".")
    if parts == ["architecture", "type"]:
        return "other"
    if parts[0] == "architecture" and len(parts) > 1:
        kinds, first = set(), None
        for arch in architectures:
            try:
                model = config_model(arch)
            except KeyError:
                continue  # an unknown type is reported per point by validation
            try:
                kinds.add(_walk(model, parts[1:], {}, key, offset=1))
            except ConfigError as exc:  # as for other sections: the types without the key fail per point
                first = first or exc
        if not kinds and first is not None:
            raise first
        if "int" in kinds:
            return "int"
        return kinds.pop() if len(kinds) == 1 else None  # none known, or float here and str there
    return _walk(Experiment, parts, data, key, offset=0)


def _walk(model: type[BaseModel], parts: list[str], node: Any, key: str, *, offset: int) -> str | None:
    for i, part in enumerate(parts):
        fields = model.model_fields
        if part not in fields:
            bad = ".".join(key.split(".")[: offset + i + 1])
            raise ConfigError(f"--grid {key}: unknown key {bad!r}")
        alternatives = _flatten(fields[part].annotation)
        node = node.get(part) if isinstance(node, dict) else None
        if i == len(parts) - 1:
            if int in alternatives and float not in alternatives:
                return "int"
            if float in alternatives:
                return "float"
            return "other" if typing.Any not in alternatives else None
        models = [a for a in alternatives if isinstance(a, type) and issubclass(a, BaseModel)]
        if len(models) > 1:  # a discriminated union: pick by the config's ``type``
            tag = node.get("type") if isinstance(node, dict) else node
            models = [m for m in models if _type_tag(m) == tag] or models[:1]
        if not models:
            return None
        model = models[0]
    return None


# --------------------------------------------------------------------------------------------------------
# Parsing


def _number(key: str, item: str, text: str, what: str) -> int | float:
    value = _yaml(key, text) if text.strip() else None
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise ConfigError(f"--grid {item!r}: {what} must be a finite number (got {text.strip()!r})")
    return value


def _range_values(key: str, item: str, start_t: str, stop_t: str, n_t: str, kind: str | None,
                  max_points: int) -> tuple:
    start = _number(key, item, start_t, "START")
    stop = _number(key, item, stop_t, "STOP")
    n = _number(key, item, n_t, "N")
    if not isinstance(n, int) or n < 1:
        raise ConfigError(f"--grid {item!r}: N must be an integer >= 1 (got {n_t.strip()!r})")
    check_grid_size(n, limit=max_points, what=f"--grid {item!r}")  # before linspace allocates N values
    if kind == "other":
        raise ConfigError(f"--grid {item!r}: START:STOP:N needs a numeric key, {key} is not")
    both_int = isinstance(start, int) and isinstance(stop, int)
    raw = np.linspace(start, stop, n) if n > 1 else np.array([start], dtype=float)
    if kind == "int":
        if not both_int:
            raise ConfigError(f"--grid {item!r}: {key} takes integers, START and STOP must be integers")
        values = tuple(int(math.copysign(math.floor(abs(v) + 0.5), v)) for v in raw)
        if len(set(values)) < n:
            raise ConfigError(f"--grid {item!r}: only {abs(stop - start) + 1} distinct integers from {start} "
                              f"to {stop}, asked for {n}")
        return values
    if kind is None and both_int and all(float(v).is_integer() for v in raw):
        return tuple(int(v) for v in raw)
    return tuple(float(v) for v in raw)


def _swept_kind(variants: tuple[dict, ...], key: str, architectures: tuple[str, ...]) -> str | None:
    """:func:`key_kind` over the base configs of every swept type of the key's section: a key is unknown
    only if no type has it (the types without it report it point by point); an int in any makes it int."""
    kinds, first = set(), None
    for data in variants:
        try:
            kinds.add(key_kind(data, key, architectures=architectures))
        except ConfigError as exc:
            first = first or exc
    if not kinds:
        raise first
    if "int" in kinds:
        return "int"
    return kinds.pop() if len(kinds) == 1 else None


def parse_axis(item: str, *, data: dict, architectures: tuple[str, ...] = (),
               variants: tuple[dict, ...] = (), max_points: int = DEFAULT_MAX_POINTS) -> Axis:
    """Parse one ``--grid`` item. See :func:`key_kind` for ``data`` and ``architectures``; ``variants``:
    the base config with the key's section swapped to each type swept in the same grid (default: data). A range of more than ``max_points``
    values is refused before it is expanded."""
    key, sep, raw = item.partition("=")
    key = key.strip()
    if not sep or not key or not raw.strip():
        raise ConfigError(f"--grid {item!r}: expected KEY=V1,V2,... or KEY=START:STOP:N")
    if any(not p for p in key.split(".")) or " " in key:
        raise ConfigError(f"--grid {item!r}: malformed key {key!r}")
    kind = _swept_kind(variants or (data,), key, architectures)
    m = _RANGE.match(raw.strip())
    if m:
        values = _range_values(key, item, *m.groups(), kind, max_points)
    else:
        texts = _split_top_level(raw)
        if any(not t.strip() for t in texts):
            raise ConfigError(f"--grid {item!r}: empty value in the list")
        values = tuple(_yaml(key, t) for t in texts)
    if key.split(".")[-1] == "type":  # never valid: refused here, not point by point (an unknown name is)
        bad = [v for v in values if not isinstance(v, str)]
        if bad:
            raise ConfigError(f"--grid {key}: a type is a name, not {format_value(bad[0]) or 'null'!r}")
    seen: set[str] = set()
    for v in values:
        text = format_value(v)
        if text in seen:
            raise ConfigError(f"--grid {item!r}: value {text!r} given twice")
        seen.add(text)
    return Axis(key=key, values=values)


def _architectures(data: dict, items: list[str]) -> tuple[str, ...]:
    """The architecture types the sweep runs: the swept ``architecture.type`` values, or the base's."""
    for item in items:
        key, _, raw = item.partition("=")
        if key.strip() == "architecture.type":
            return tuple(str(_yaml(key, t)) for t in _split_top_level(raw) if t.strip())
    arch = data.get("architecture")
    arch = arch.get("type") if isinstance(arch, dict) else arch
    return (str(arch),) if arch is not None else ()


def _variants(data: dict, items: list[str], key: str) -> tuple[dict, ...]:
    """The base config with ``key``'s section swapped (as a point would) to each type that another grid
    item sweeps for it, e.g. ``operator.profile.value`` with ``operator.type=pid,force``; else ``(data,)``.
    (``architecture`` is typed through ``architectures`` instead.)"""
    from teleop_mj.config import apply_overrides

    for item in items:
        other, _, raw = item.partition("=")
        other = other.strip()
        section = other[: -len(".type")]
        if (other.endswith(".type") and other != "architecture.type" and key.startswith(section + ".")
                and key != other):
            types = [_yaml(other, t) for t in _split_top_level(raw) if t.strip()]
            return tuple(apply_overrides(data, [(other, t)]) for t in types if isinstance(t, str)) or (data,)
    return (data,)


def parse_grid(items: list[str] | tuple[str, ...], *, data: dict, fixed: tuple[str, ...] = (),
               max_points: int = DEFAULT_MAX_POINTS) -> tuple[Axis, ...]:
    """Parse every ``--grid`` item into axes, rejecting repeated keys and keys also given with ``--set``.

    Args:
        items: the ``--grid`` strings, in order (the first axis varies slowest).
        data: the base config mapping (resolved, ``--set`` applied).
        fixed: the keys set with ``--set``.
        max_points: the largest grid (the product of the axes' lengths) accepted (``--max-points``).

    Raises:
        ConfigError: one line naming the offending item.
    """
    if not items:
        raise ConfigError("--grid: at least one KEY=V1,V2,... is needed")
    items = list(items)
    archs = _architectures(data, items)
    axes: list[Axis] = []
    for item in items:
        key = item.partition("=")[0].strip()
        axis = parse_axis(item, data=data, architectures=archs, variants=_variants(data, items, key),
                          max_points=max_points)
        if any(a.key == axis.key for a in axes):
            raise ConfigError(f"--grid {axis.key}: given twice (list every value in one --grid)")
        if axis.key in fixed:
            raise ConfigError(f"--grid {axis.key}: also given with --set")
        for other in axes:
            if axis.key.startswith(other.key + ".") or other.key.startswith(axis.key + "."):
                raise ConfigError(f"--grid {axis.key}: overlaps --grid {other.key}")
        axes.append(axis)
    check_grid_size(math.prod(len(a.values) for a in axes), limit=max_points, what="--grid")
    return tuple(axes)


def points(axes: tuple[Axis, ...]) -> Iterator[Point]:
    """The cartesian product, first axis slowest: ``((key1, v1), (key2, v2), ...)`` per point."""
    for combo in itertools.product(*(a.values for a in axes)):
        yield tuple((a.key, v) for a, v in zip(axes, combo))
