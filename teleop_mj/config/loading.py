"""Loading an experiment: safe YAML, ``extends:`` composition, ``--set`` overrides, validation.

``load(path, overrides)`` reads a YAML file with a *safe* loader, follows ``extends:`` (a base file or a list
of them, relative to the child, merged key by key in order with the child winning), applies ``--set
KEY=VALUE`` overrides (VALUE parsed as YAML), and validates the result against the models of
:mod:`teleop_mj.config.schema`; ``architecture`` is validated by the model its ``type`` names in
:mod:`teleop_mj.config.registry`. Unknown keys, wrong types and non-physical values raise
:class:`~teleop_mj.errors.ConfigError` with a one-line message that names the key path.

A section whose ``type`` changes is replaced, not merged, by ``extends``, ``--set`` and ``--grid`` alike
(:func:`swaps_type`). Every file read must be a regular UTF-8 file of at most ``MAX_CONFIG_BYTES``, and
YAML is refused beyond ``MAX_DEPTH`` levels or ``MAX_NODES`` values before it is built
(:func:`read_text_file`, :func:`parse_yaml`), so a device, a binary or a deeply nested file is one line too.
"""
from __future__ import annotations

import copy
import os
import re
import stat
from pathlib import Path
from typing import Any

import numpy as np
import yaml
from pydantic import BaseModel, ValidationError

from teleop_mj.config.registry import config_model
from teleop_mj.config.schema import Experiment
from teleop_mj.errors import ConfigError

__all__ = [
    "MAX_CONFIG_BYTES", "MAX_DEPTH", "MAX_NODES", "MAX_EXTENDS", "MAX_TRACE_BYTES",
    "load", "load_dict", "parse_overrides", "parse_yaml", "read_text_file", "read_delay_trace", "default_name",
    "apply_overrides", "swaps_type", "short_text", "to_yaml",
]
#: The largest config file ``load`` reads (the experiment and every file it ``extends``) [bytes]. An
#: experiment is a few kB; a bigger file is a mistake (a log or a device given as the config).
MAX_CONFIG_BYTES = 1 << 20
#: The deepest nesting of mappings and lists in a config file or a ``--set``/``--grid`` value (the
#: experiment schema needs 4 levels); deeper YAML is refused before it is built.
MAX_DEPTH = 32
#: The most YAML nodes a config may expand to, aliases counted at their full size (an alias "bomb" of
#: nested references is refused before it is built).
MAX_NODES = 100_000
#: The longest ``extends`` chain.
MAX_EXTENDS = 32


class _SafeLoader(yaml.SafeLoader):
    """The safe loader, with duplicate keys rejected (a silent override is a config bug)."""


def _construct_mapping(loader: yaml.SafeLoader, node: yaml.MappingNode, deep: bool = False) -> dict:
    mapping: dict = {}
    for key_node, value_node in node.value:
        line = key_node.start_mark.line + 1
        if not isinstance(key_node, yaml.ScalarNode):  # YAML allows any node as a key, a config does not
            kind = "list" if isinstance(key_node, yaml.SequenceNode) else "mapping"
            text = _flow(loader.construct_object(key_node, deep=True))
            raise ConfigError(f"{text}: a key must be a name, not a {kind} (line {line})")
        key = loader.construct_object(key_node, deep=deep)
        if key in mapping:
            raise ConfigError(f"{key}: duplicate key (line {line})")
        mapping[key] = loader.construct_object(value_node, deep=deep)
    return mapping


_SafeLoader.add_constructor(yaml.resolver.BaseResolver.DEFAULT_MAPPING_TAG, _construct_mapping)
# YAML 1.2 floats: PyYAML (YAML 1.1) reads ``1e5`` and ``1.0e5`` as strings; an experiment file means a number.
_SafeLoader.yaml_implicit_resolvers = {k: list(v) for k, v in yaml.SafeLoader.yaml_implicit_resolvers.items()}
_SafeLoader.add_implicit_resolver(
    "tag:yaml.org,2002:float",
    re.compile(r"^[-+]?(?:[0-9][0-9_]*)?(?:\.[0-9_]*)?[eE][-+]?[0-9]+$"),
    list("-+0123456789."),
)



def _no_base_60(construct):
    """YAML 1.1 reads ``1:30`` as the base-60 number 90 (and ``1:2`` as 62): a config means no such thing
    (a mistyped ``START:STOP:N`` of a grid, a time): such a scalar stays the text it is, which the schema
    then refuses as a number, naming the key."""
    def constructor(loader: yaml.SafeLoader, node: yaml.ScalarNode):
        return node.value if ":" in node.value else construct(loader, node)
    return constructor


for _tag, _construct in (("tag:yaml.org,2002:int", yaml.constructor.SafeConstructor.construct_yaml_int),
                         ("tag:yaml.org,2002:float", yaml.constructor.SafeConstructor.construct_yaml_float)):
    _SafeLoader.add_constructor(_tag, _no_base_60(_construct))


def _check_shape(text: str) -> None:
    """Refuse YAML nested deeper than MAX_DEPTH or expanding to more than MAX_NODES nodes.

    Runs on the parser's event stream, which is iterative: PyYAML's composer and constructor, pydantic and
    ``copy.deepcopy`` recurse once per level, so 20 000 levels would be a RecursionError, not a message.
    An alias counts as the height and the node count of its anchor.

    Raises:
        ConfigError: naming the limit and the line.
        yaml.YAMLError: the text is not YAML.
    """
    anchors: dict[str, tuple[int, int]] = {}  # anchor -> (nodes, height)
    stack: list[list] = [[None, 0, 0]]  # per open collection: anchor, node count at its start, child height
    nodes = 0
    for event in yaml.parse(text, Loader=_SafeLoader):
        line = event.start_mark.line + 1 if event.start_mark is not None else 0
        if isinstance(event, yaml.CollectionStartEvent):
            nodes += 1
            stack.append([event.anchor, nodes, 0])
            if len(stack) - 1 > MAX_DEPTH:
                raise ConfigError(f"line {line}: nested deeper than {MAX_DEPTH} levels")
        elif isinstance(event, yaml.CollectionEndEvent):
            anchor, start, height = stack.pop()
            stack[-1][2] = max(stack[-1][2], height + 1)
            if anchor is not None:
                anchors[anchor] = (nodes - start + 1, height + 1)
        elif isinstance(event, yaml.ScalarEvent):
            nodes += 1
            if event.anchor is not None:
                anchors[event.anchor] = (1, 0)
        elif isinstance(event, yaml.AliasEvent):
            size, height = anchors.get(event.anchor, (1, 0))  # an unknown anchor: the composer says so
            nodes += size
            stack[-1][2] = max(stack[-1][2], height)
            if len(stack) - 1 + height > MAX_DEPTH:
                raise ConfigError(f"line {line}: nested deeper than {MAX_DEPTH} levels "
                                  f"(through alias *{event.anchor})")
        if nodes > MAX_NODES:
            raise ConfigError(f"line {line}: more than {MAX_NODES} values (aliases counted in full)")


def parse_yaml(text: str) -> Any:
    """YAML text -> Python data with the config loader: safe, YAML 1.2 floats, no duplicate or unhashable
    keys, at most MAX_DEPTH levels and MAX_NODES nodes.

    Raises:
        ConfigError: a key or a limit (naming the line).
        yaml.YAMLError: not YAML, or an unsafe tag.
    """
    _check_shape(text)
    return yaml.load(text, Loader=_SafeLoader)  # noqa: S506 - a SafeLoader subclass


def read_text_file(path: str | Path, *, what: str = "", limit: int = MAX_CONFIG_BYTES) -> str:
    """The UTF-8 text of a regular file of at most ``limit`` bytes.

    A device (``/dev/zero``), a FIFO or a directory is refused before anything is read (it could block or
    never end); so is a file over the limit. The file is opened non-blocking and checked on its open
    descriptor, so a path swapped for a FIFO after a check cannot hang the reader.

    Args:
        path: the file.
        what: the config key that named the file (``extends``, ``channel.jitter.file``), put first in the
            message; empty for the experiment file itself.
        limit: the largest size accepted [bytes].

    Raises:
        ConfigError: one line naming ``what`` and the file: missing, unreadable, not a regular file, too
            big, or not UTF-8.
    """
    path = Path(path)
    head = f"{what}: {path}" if what else str(path)
    try:
        fd = os.open(path, os.O_RDONLY | getattr(os, "O_NONBLOCK", 0))
    except FileNotFoundError:
        raise ConfigError(f"{head}: no such file" if what else f"{head}: no such config file") from None
    except (OSError, ValueError) as exc:  # ValueError: a NUL byte in the path
        raise ConfigError(f"{head}: cannot read ({getattr(exc, 'strerror', None) or exc})") from None
    st = os.fstat(fd)
    if not stat.S_ISREG(st.st_mode):
        os.close(fd)
        raise ConfigError(f"{head}: not a regular file")
    with os.fdopen(fd, "rb") as fh:
        if st.st_size > limit:
            raise ConfigError(f"{head}: {st.st_size} bytes, over the limit of {limit} bytes")
        try:
            raw = fh.read(limit + 1)
        except OSError as exc:
            raise ConfigError(f"{head}: cannot read ({exc.strerror})") from None
    if len(raw) > limit:  # grew since fstat
        raise ConfigError(f"{head}: over the limit of {limit} bytes")
    try:
        return raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise ConfigError(f"{head}: not UTF-8 text (byte 0x{raw[exc.start]:02x} at offset {exc.start})") from None


#: The largest delay trace read [bytes]: 64 MiB, some 10 million packets (hours at 1 kHz).
MAX_TRACE_BYTES = 64 << 20


def read_delay_trace(path: str | Path) -> np.ndarray:
    """Per-packet delays [samples] from a text file: one non-negative integer per line, ``#`` comments."""
    path = Path(path)
    # A regular UTF-8 file of at most MAX_TRACE_BYTES, or one line naming the key (never a hang on a device).
    lines = read_text_file(path, what="channel.jitter.file", limit=MAX_TRACE_BYTES).splitlines()
    values = []
    for n, line in enumerate(lines, 1):
        text = line.split("#", 1)[0].strip()
        if not text:
            continue
        try:
            value = int(text)
        except ValueError:
            raise ConfigError(f"channel.jitter.file: {path.name} line {n}: not an integer ({text!r})") from None
        if value < 0:
            raise ConfigError(f"channel.jitter.file: {path.name} line {n}: negative delay ({value})")
        values.append(value)
    if not values:
        raise ConfigError(f"channel.jitter.file: {path.name} holds no delay")
    return np.asarray(values, dtype=int)


def _read_yaml(path: Path, *, what: str = "") -> dict:
    text = read_text_file(path, what=what)
    head = f"{what}: {path}" if what else str(path)
    try:
        data = parse_yaml(text)
    except yaml.YAMLError as exc:
        first = str(exc).strip().splitlines()[0]
        raise ConfigError(f"{head}: not valid YAML ({first})") from None
    except ConfigError as exc:
        raise ConfigError(f"{head}: {exc}") from None
    if data is None:
        data = {}
    if not isinstance(data, dict):
        raise ConfigError(f"{head}: the top level must be a mapping")
    return data


#: Sections that may be written as their bare type (``architecture: pp``, ``reference: sine``).
_SHORTHAND = ("architecture", "reference", "profile")


def _section(key: str, value: Any) -> Any:
    """A section as a mapping: the shorthand ``architecture: pp`` is ``{type: pp}``."""
    return {"type": value} if isinstance(value, str) and key in _SHORTHAND else value


def swaps_type(section: Any, new_type: Any) -> bool:
    """Whether giving ``new_type`` to ``section`` swaps the section instead of editing it.

    The one rule of ``extends``, ``--set`` and ``--grid``: a section (any mapping with a ``type`` key:
    ``architecture``, ``operator``, ``environment``, ``sensors.*.estimator``, ``channel.jitter``,
    ``operator.reference``/``operator.profile``, ``environment.profile``) whose ``type`` *changes* becomes
    the new type's defaults plus whatever the same child file or command sets inside it; the old type's
    keys are dropped (a PID operator's gains mean nothing to a force operator, four-channel gains are
    unknown keys to ``pp``). Re-stating the current type, or a section that names no type, edits the
    section key by key.
    """
    return isinstance(section, dict) and "type" in section and section["type"] != new_type


def _merge(base: dict, child: dict) -> dict:
    """Deep merge, the child winning; a child section with another ``type`` replaces the base's section
    (see :func:`swaps_type`: switching ``operator.type`` from pid to force must not inherit the PID gains)."""
    out = copy.deepcopy(base)
    for key, value in child.items():
        base_value = _section(key, out.get(key))
        if isinstance(value, dict) and "type" in value and swaps_type(base_value, value["type"]):
            out[key] = copy.deepcopy(value)
        elif isinstance(value, dict) and isinstance(base_value, dict):
            out[key] = _merge(base_value, value)
        else:
            out[key] = copy.deepcopy(value)
    return out


def _resolve_extends(path: Path, seen: tuple[Path, ...] = (), *, what: str = "") -> dict:
    """The file's mapping with its ``extends`` chain merged in (``what``: "extends" for a parent)."""
    try:
        path = Path(path).resolve()
    except (OSError, ValueError, RuntimeError) as exc:  # a NUL byte, a symlink loop
        raise ConfigError(f"{what + ': ' if what else ''}{path}: cannot read ({exc})") from None
    if path in seen:
        raise ConfigError(f"extends: cycle through {path.name}")
    if len(seen) >= MAX_EXTENDS:
        raise ConfigError(f"extends: a chain of more than {MAX_EXTENDS} files (at {path.name})")
    data = _read_yaml(path, what=what)
    jitter = data.get("channel", {}).get("jitter") if isinstance(data.get("channel"), dict) else None
    if isinstance(jitter, dict) and isinstance(jitter.get("file"), str) and not Path(jitter["file"]).is_absolute():
        jitter["file"] = str(path.parent / jitter["file"])  # a path in a config is relative to that file
    op = data.get("operator")
    if isinstance(op, dict) and isinstance(op.get("file"), str) and not Path(op["file"]).is_absolute():
        op["file"] = str(path.parent / op["file"])  # operator.file (replay) likewise
    for side in ("master", "slave"):  # an MJCF device: relative to this file if it is there (else models/)
        dev = data.get(side)
        model = dev.get("model") if isinstance(dev, dict) else None
        if isinstance(model, str) and not Path(model).is_absolute() and (path.parent / model).is_file():
            dev["model"] = str(path.parent / model)
    parents = data.pop("extends", None)
    if parents is None:
        return data
    if isinstance(parents, str):
        parents = [parents]
    if not isinstance(parents, list) or not all(isinstance(p, str) for p in parents):
        raise ConfigError(f"extends: must be a file path or a list of them (got {parents!r})")
    merged: dict = {}
    for parent in parents:  # in order: a later base wins over an earlier one, the child over all
        merged = _merge(merged, _resolve_extends(path.parent / parent, seen + (path,), what="extends"))
    return _merge(merged, data)


def parse_overrides(items: list[str] | tuple[str, ...]) -> list[tuple[str, Any]]:
    """Parse ``KEY=VALUE`` strings; VALUE is YAML (``400``, ``0.5``, ``true``, ``[1, 2]``, ``sine``)."""
    out = []
    for item in items:
        key, sep, raw = item.partition("=")
        key = key.strip()
        if not sep or not key:
            raise ConfigError(f"--set {item!r}: expected KEY=VALUE")
        try:
            value = parse_yaml(raw) if raw.strip() else ""
        except yaml.YAMLError:
            raise ConfigError(f"{key}: cannot parse value {short_text(raw)}") from None
        except ConfigError as exc:  # a list as a key, too deep
            raise ConfigError(f"{key}: cannot parse value {short_text(raw)} ({exc})") from None
        out.append((key, value))
    return out


def short_text(text: str, limit: int = 60) -> str:
    """``repr(text)``, cut to about ``limit`` characters (a message stays one readable line)."""
    return repr(text) if len(text) <= limit else repr(text[:limit]) + f"... ({len(text)} characters)"


def default_name(path: str | Path) -> str:
    """The experiment name of a file that sets no ``name``: its stem, with every character that a name
    may not hold (``[A-Za-z0-9_.-]``, first ``[A-Za-z0-9_]``) replaced by ``_`` (``my run.yaml`` ->
    ``my_run``), so a file name is never reported as a bad ``name`` key the user did not write."""
    name = re.sub(r"[^A-Za-z0-9_.-]", "_", Path(path).stem)
    return name if re.match(r"[A-Za-z0-9_]", name) else "_" + name


def _node(data: dict, parts: list[str], key: str) -> dict:
    """The mapping at ``parts`` inside ``data``, created (and shorthands expanded) on the way."""
    node = data
    for i, part in enumerate(parts):
        child = _section(part, node.get(part))  # ``architecture: pp`` then ``--set architecture.k_s=...``
        if child is None:
            child = {}
        if not isinstance(child, dict):
            raise ConfigError(f"{'.'.join(parts[: i + 1])}: is not a mapping, cannot set {key}")
        node[part] = child
        node = child
    return node


def _lookup(data: dict, parts: list[str]) -> Any:
    node: Any = data
    for part in parts:
        if not isinstance(node, dict):
            return None
        node = _section(part, node.get(part))
    return node


def apply_overrides(data: dict, overrides: list[tuple[str, Any]]) -> dict:
    """Set dotted keys in a nested dict (creating mappings); validation later rejects unknown keys.

    ``SECTION.type=NEW`` with a NEW type swaps the section as ``extends`` does (:func:`swaps_type`): the
    section becomes ``{type: NEW}`` plus every other key of it that the same overrides set, in whatever
    order they come (``--set architecture.k_s=5 --set architecture.type=pp`` keeps ``k_s``). Swaps are
    done first, the outer sections before the inner ones; then every key is set in order.
    """
    data = copy.deepcopy(data)
    last_type = {key: value for key, value in overrides if key.endswith(".type")}  # the last one counts
    for key in sorted(last_type, key=lambda k: k.count(".")):  # stable: command order among equals
        parts = key.split(".")[:-1]
        if swaps_type(_lookup(data, parts), last_type[key]):
            _node(data, parts[:-1], key)[parts[-1]] = {"type": last_type[key]}
    for key, value in overrides:
        parts = key.split(".")
        _node(data, parts[:-1], key)[parts[-1]] = value
    return data


_TAGS = {"pid", "force", "replay", "arm", "udp"}  # discriminator tags pydantic puts in error locations
#: What a union branch says when the input is of another kind (a mapping given to a list branch ...).
_KIND_ERRORS = {"tuple_type", "model_type", "model_attributes_type", "dict_type", "float_type", "int_type",
                "list_type", "string_type"}


def _is_branch(part) -> bool:
    """A union branch's tag in an error location (``tuple[...]``, ``function-after[...]``, ``float``)."""
    return isinstance(part, str) and ("[" in part or part in ("float", "int", "str", "bool", "constrained-float",
                                                              "constrained-int"))
_FIELD_FIRST = re.compile(r"^([A-Za-z_][\w.]*): (.*)$")


def _flow(value: Any) -> str:
    """A value as one short line of YAML flow (``[a]``, ``{b: 1}``), for messages."""
    try:
        text = yaml.safe_dump(value, default_flow_style=True, width=1 << 30).strip().removesuffix("\n...")
    except yaml.YAMLError:
        text = repr(value)
    return text if len(text) <= 60 else text[:60] + "..."


def _format(exc: ValidationError, prefix: str = "") -> str:
    """One line naming every offending key path, e.g. ``master.mass: must be > 0 (got -1)``."""
    messages = []
    errors = exc.errors(include_url=False)
    # A union of a section and a list of them (``operator.reference``, a scalar or per-axis gain): pydantic
    # reports every branch; the branch that does not take the input's kind says only so. Keep the other's.
    branch_of = [next((i for i, p in enumerate(e["loc"]) if _is_branch(p)), None) for e in errors]
    deep, specific = set(), set()  # union locations with an error inside a branch / of more than a kind
    for e, i in zip(errors, branch_of):
        if i is not None:
            if len(e["loc"]) > i + 1:
                deep.add(tuple(e["loc"][:i]))
            if e["type"] not in _KIND_ERRORS:
                specific.add(tuple(e["loc"][:i]))
    for err, i in zip(errors, branch_of):
        if i is not None and len(err["loc"]) == i + 1:
            at = tuple(err["loc"][:i])
            if at in deep or (err["type"] in _KIND_ERRORS and at in specific):
                continue  # the branch that does not take this kind of input
        loc = [str(p) for p in err["loc"] if str(p) not in _TAGS and not _is_branch(p)]
        path = ".".join([prefix] * bool(prefix) + loc)
        msg = err["msg"].removeprefix("Value error, ")
        # Model-level validators name their field first ("c2: ..."): make it part of the key path.
        sub = _FIELD_FIRST.match(msg) if err["type"] == "value_error" else None
        if sub:
            loc, msg = loc + [sub.group(1)], sub.group(2)
            path = ".".join([prefix] * bool(prefix) + loc)
            messages.append(f"{path}: {msg}")
            continue
        if err["type"] in ("union_tag_invalid", "union_tag_not_found"):  # operator.type: [a] or robot
            tags = err.get("ctx", {}).get("expected_tags", "")
            path = f"{path}.type" if path else "type"
            given = err["input"].get("type") if isinstance(err.get("input"), dict) else None
            msg = (f"must be one of {tags} (got {_flow(given)})" if err["type"] == "union_tag_invalid"
                   else f"missing (one of {tags})")
            messages.append(f"{path}: {msg}")
            continue
        if err["type"] == "extra_forbidden":
            msg = "unknown key"
        elif err["type"] == "missing":
            msg = "missing"
        elif not isinstance(err.get("input"), (dict, list, tuple, BaseModel)) and "input" in err:
            msg += f" (got {err['input']!r})"
        messages.append(f"{path}: {msg}" if path else msg)
    return "; ".join(messages)


def load_dict(data: dict, *, name: str = "experiment") -> Experiment:
    """Validate a config mapping (already merged and overridden)."""
    data = dict(data)
    data.setdefault("name", name)
    arch = data.get("architecture")
    if isinstance(arch, str):
        arch = {"type": arch}
    if arch is not None and not isinstance(arch, dict):
        raise ConfigError(f"architecture: must be a mapping with a type, or a type (got {_flow(arch)})")
    if arch is None or "type" not in arch:
        raise ConfigError("architecture.type: missing (one of the registered architectures)")
    if not isinstance(arch["type"], str):
        raise ConfigError("architecture.type: must be the name of a registered architecture "
                          f"(got {_flow(arch['type'])})")
    try:
        model = config_model(arch["type"])
    except KeyError as exc:
        raise ConfigError(f"architecture.type: {exc.args[0]}") from None
    try:
        data["architecture"] = model.model_validate(arch)
    except ValidationError as exc:
        raise ConfigError(_format(exc, prefix="architecture")) from None
    try:
        return Experiment.model_validate(data)
    except ValidationError as exc:
        raise ConfigError(_format(exc)) from None


def load(path: str | Path, overrides: list[str] | tuple[str, ...] = ()) -> Experiment:
    """Load, merge, override and validate an experiment file. Raises ConfigError naming the key.

    Every file read (the experiment, what it ``extends``) must be a regular UTF-8 file of at most
    MAX_CONFIG_BYTES, nested at most MAX_DEPTH levels (:func:`read_text_file`, :func:`parse_yaml`).
    ``path`` may also name a shipped config (``NAME``, ``NAME.yaml``, ``configs/NAME.yaml``) when no such
    file exists here: see :func:`teleop_mj.config.shipped.resolve_config`.
    """
    from teleop_mj.config.shipped import resolve_config

    path = resolve_config(path)
    data = _resolve_extends(path)
    data = apply_overrides(data, parse_overrides(list(overrides)))
    experiment = load_dict(data, name=default_name(path))
    if experiment.channel.jitter.type == "trace":
        read_delay_trace(experiment.channel.jitter.file)  # ConfigError naming the file and line
    if experiment.operator.type == "replay":
        check_replay(experiment)
    if experiment.operator.type == "udp":
        check_live(experiment)
    return experiment


def check_live(experiment: Experiment) -> None:
    """Resolve a live device's ``operator.bind`` and ``operator.peer`` (:mod:`teleop_mj.config.addresses`):
    one line naming the key for an unknown host, before any socket is opened or anything runs."""
    from teleop_mj.config.addresses import resolve_address

    op = experiment.operator
    resolve_address(op.bind, key="operator.bind")
    if op.peer is not None:
        resolve_address(op.peer, key="operator.peer")


def check_replay(experiment: Experiment) -> None:
    """Read and check a replay operator's recording against the run (docs/algorithms.md §8.1): one line
    naming ``operator.file`` / ``operator.signal`` for every problem, before anything runs."""
    from teleop_mj.config.recorded import check_span, read_recording

    op = experiment.operator
    t, _ = read_recording(op.file, op.signal)
    check_span(t, dt=experiment.sim.dt, steps=experiment.sim.steps)


def to_yaml(experiment: Experiment) -> str:
    """The fully resolved config as YAML (every default explicit), loadable again with ``load``.

    An MJCF device's ``mass`` and ``damping`` stay out unless the config set them: given, they override
    the model, so writing the defaults would change the run that the file describes.
    """
    data = experiment.model_dump(mode="json")
    for side in ("master", "slave"):
        dev = getattr(experiment, side)
        if dev.model is not None:
            for key in ("mass", "damping"):
                if key not in dev.model_fields_set:
                    data[side].pop(key, None)
    return yaml.safe_dump(data, sort_keys=False)
