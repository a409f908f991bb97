"""Experiment configuration: strict, frozen, validated at construction.

An experiment is a YAML file (``configs/*.yaml``). ``load(path, overrides)`` reads it with a *safe* loader,
follows ``extends:`` (a base file or a list of them, relative to the child, merged key by key in order with the
child winning), applies
``--set KEY=VALUE`` overrides (VALUE parsed as YAML), and validates the result against the models below.
Unknown keys, wrong types and non-physical values raise :class:`~teleop_mj.errors.ConfigError` with a
one-line message that names the key path, e.g. ``master.mass: must be > 0 (got -1)``.

A section whose ``type`` changes is replaced, not merged, by ``extends``, ``--set`` and ``--grid`` alike
(:func:`swaps_type`). Every file read must be a regular UTF-8 file of at most ``MAX_CONFIG_BYTES``, and
YAML is refused beyond ``MAX_DEPTH`` levels or ``MAX_NODES`` values before it is built
(:func:`read_text_file`, :func:`parse_yaml`), so a device, a binary or a deeply nested file is one line too.

The key names are part of the public contract (docs: ``docs/contract.md``). Architectures bring their own
config models through the registry (:mod:`teleop_mj.architectures`), so ``architecture`` is validated by the
model that its ``type`` names.
"""
from __future__ import annotations

import copy
import math
import os
import re
import stat
from pathlib import Path
from typing import Annotated, Any, Literal, Union

import yaml
from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator, model_validator

from teleop_mj.errors import ConfigError

__all__ = [
    "DEFAULT_WORKSPACE",
    "Strict",
    "SimConfig",
    "DeviceConfig",
    "MasterConfig",
    "SlaveConfig",
    "EnvironmentConfig",
    "Profile",
    "PidOperator",
    "ForceOperator",
    "ChannelConfig",
    "JitterConfig",
    "BurstLossConfig",
    "EstimatorConfig",
    "SideSensors",
    "SensorsConfig",
    "RecordingConfig",
    "Experiment",
    "load",
    "load_dict",
    "parse_overrides",
    "parse_yaml",
    "read_text_file",
    "default_name",
    "apply_overrides",
    "swaps_type",
    "to_yaml",
]

Positive = Annotated[float, Field(gt=0)]
NonNegative = Annotated[float, Field(ge=0)]


class Strict(BaseModel):
    """Base of every config model: frozen, no unknown keys, no silent type coercion (int -> float only)."""

    model_config = ConfigDict(extra="forbid", frozen=True, strict=True, validate_default=True)

    @model_validator(mode="before")
    @classmethod
    def _finite(cls, data: Any) -> Any:
        # NaN/inf pass pydantic's gt/ge checks; a config must never carry them.
        if isinstance(data, dict):
            for key, value in data.items():
                if isinstance(value, float) and not math.isfinite(value):
                    raise ValueError(f"{key}: must be finite (got {value})")
        return data


class SimConfig(Strict):
    """Time base and run control.

    Attributes:
        dt: control and physics sample time [s]; every force is held over one sample (ZOH).
        duration: simulated time [s]; the run has ``round(duration / dt)`` steps.
        seed: seed of the run's ``np.random.Generator`` (sensor noise, channel, excitation).
        substeps: MuJoCo steps per control sample (physics step = dt / substeps).
        integrator: MuJoCo integrator.
        bound: numerical safety bound on |x_m|, |x_s| [m]; the divergence bound on positions is the device's
            ``workspace`` (``master.workspace``, ``slave.workspace``), intersected with (-bound, bound).
            Beyond it (or non-finite) the run stops, ``stable`` false, ``stability`` ``diverged``.
        force_bound: divergence bound on the actuator forces |tau_m|, |tau_s| [N] (the operator and wall
            forces follow from the positions, which ``bound`` covers).
        max_memory_mb: the most memory a run may need [MB], estimated from the config before anything is
            allocated (:mod:`teleop_mj.shipped`); a config over it is refused with one line.
    """

    dt: Positive = 0.001
    duration: Positive = 10.0
    seed: Annotated[int, Field(ge=0)] = 0
    substeps: Annotated[int, Field(ge=1)] = 1
    integrator: Literal["euler", "implicitfast", "implicit", "rk4"] = "implicitfast"
    bound: Positive = 10.0
    force_bound: Positive = 1.0e5
    max_memory_mb: Positive = 2048.0

    @property
    def steps(self) -> int:
        return int(round(self.duration / self.dt))


#: Default travel of either device's slide joint [m] (``master.workspace``, ``slave.workspace``): room for
#: the seed's 1 m sine with overshoot (the largest excursion of a shipped run that settles is 1.9 m, the
#: drifting wave-variable master of fig23_scattering_pf_delay400).
DEFAULT_WORKSPACE = (-2.5, 2.5)


class DeviceConfig(Strict):
    """A 1-DoF prismatic device: M dv/dt + D v = force.

    Attributes:
        mass: [kg].
        damping: [N s/m].
        workspace: ``[min, max]`` travel of the joint [m], containing the start position 0. Leaving it is
            divergence: the run stops there and ``stability`` is ``diverged``. It is a bound, not an end
            stop: the joint stays free, so the dynamics inside are unchanged.
    """

    mass: Positive
    damping: NonNegative
    workspace: tuple[float, float] = DEFAULT_WORKSPACE

    @field_validator("workspace", mode="before")
    @classmethod
    def _pair(cls, value: Any) -> Any:
        return tuple(value) if isinstance(value, list) else value

    @field_validator("workspace")
    @classmethod
    def _range(cls, value: tuple[float, float]) -> tuple[float, float]:
        lo, hi = value
        if not (math.isfinite(lo) and math.isfinite(hi)):
            raise ValueError(f"must be finite (got [{lo}, {hi}])")
        if not lo < 0.0 < hi:
            raise ValueError(f"must contain the start position 0 m, as [min < 0, max > 0] (got [{lo}, {hi}])")
        return value


class MasterConfig(DeviceConfig):
    """The master (haptic device); seed values 0.5 kg, 5 N s/m."""

    mass: Positive = 0.5
    damping: NonNegative = 5.0


class SlaveConfig(DeviceConfig):
    """The slave (remote robot); seed values 2 kg, 10 N s/m."""

    mass: Positive = 2.0
    damping: NonNegative = 10.0


class EnvironmentConfig(Strict):
    """The remote environment.

    ``wall``: a unilateral spring-damper at ``position`` [m] (slave coordinates), stiffness Ke [N/m] and
    damping Be [N s/m], produced by MuJoCo as a joint-limit constraint on the slave; it pushes only (the
    constraint force is >= 0), never pulls. ``none``: free motion.
    ``force``: no wall; an exogenous environment force f_e(t) = ``profile``(t) [N] (the force the slave
    applies to the environment, so the environment pushes the slave with -f_e), held over each sample and
    read by the slave's force sensor like the wall force. Used to excite the environment port (hybrid
    identification, docs/algorithms.md §1.5).
    ``spring``: no wall; a bilateral linear spring-damper about ``position`` (it pushes and pulls), plus the
    optional exogenous ``profile``: f_e(k) = Ke (x_s(k) - position) + Be v_s(k) + profile(t_k) [N], computed
    from the sampled state and held over the sample (a passive environment termination for the hybrid
    identification, docs/algorithms.md §1.5(a)). ``profile`` is only valid with ``type: force`` or
    ``spring``.
    """

    type: Literal["wall", "none", "force", "spring"] = "wall"
    position: float = 0.8
    stiffness: Positive = 200.0
    damping: NonNegative = 10.0
    profile: "Profile | None" = None

    @model_validator(mode="after")
    def _profile_only_for_force(self) -> "EnvironmentConfig":
        if self.profile is not None and self.type not in ("force", "spring"):
            raise ValueError(f"profile: only with environment.type force or spring (got type {self.type})")
        return self


class Profile(Strict):
    """A scalar time profile p(t), used for references [m] and open-loop forces [N].

    constant: ``value``. step: ``offset`` before ``start`` [s], ``offset + amplitude`` after.
    sine: ``offset + amplitude sin(2 pi frequency (t - start))`` for t >= start (``offset`` before).
    chirp: linear chirp from ``frequency`` to ``frequency_end`` [Hz] over the run, amplitude ``amplitude``.
    ramp: ``offset + amplitude * clip((t - start) / rise, 0, 1)``.
    multisine: sum of ``len(harmonics)`` cosines of amplitude ``amplitude`` at ``harmonics[i] / period``
    [Hz] with Schroeder phases (periodic excitation for identification).
    """

    type: Literal["constant", "step", "sine", "chirp", "ramp", "multisine"] = "constant"
    value: float = 0.0
    amplitude: float = 1.0
    frequency: NonNegative = 0.1
    frequency_end: NonNegative = 10.0
    offset: float = 0.0
    start: NonNegative = 0.0
    rise: Positive = 1.0
    period: Positive = 4.0
    harmonics: tuple[Annotated[int, Field(ge=1)], ...] = (1,)

    @model_validator(mode="before")
    @classmethod
    def _shorthand(cls, data: Any) -> Any:
        # ``reference: sine`` is shorthand for ``reference: {type: sine}``.
        return {"type": data} if isinstance(data, str) else data

    @field_validator("harmonics", mode="before")
    @classmethod
    def _listify(cls, value: Any) -> Any:
        return tuple(value) if isinstance(value, list) else value


EnvironmentConfig.model_rebuild()  # resolve the forward reference to Profile


class PidOperator(Strict):
    """The seed's human-intention controller: a PID on ``x_ref - x_m`` producing the operator force.

    f_h = kp (x_ref - x_m) + ki * integral(x_ref - x_m) dt - kd v_m   [N]
    (derivative on the measured velocity, so a step reference gives no derivative kick).
    """

    type: Literal["pid"]
    reference: Profile = Profile(type="sine", amplitude=1.0, frequency=0.1)
    kp: NonNegative = 400.0
    ki: NonNegative = 100.0
    kd: NonNegative = 40.0


class ForceOperator(Strict):
    """An open-loop operator: f_h(t) = profile(t) [N], whatever the master does."""

    type: Literal["force"]
    profile: Profile = Profile(type="constant", value=0.0)


class JitterConfig(Strict):
    """Time-varying delay, added to ``channel.delay`` per packet.

    none: constant delay. uniform: an extra delay drawn uniformly from {0, ..., max} samples per packet.
    trace: the total delay of each packet [samples] read from ``file`` (one integer per line, ``#``
    comments allowed; the last value holds if the run is longer), replacing ``channel.delay``.
    """

    type: Literal["none", "uniform", "trace"] = "none"
    max: Annotated[int, Field(ge=0)] = 0
    file: str | None = None

    @model_validator(mode="after")
    def _needs(self) -> "JitterConfig":
        if self.type == "trace" and not self.file:
            raise ValueError("file: a delay trace file is required with type: trace")
        if self.type == "uniform" and self.max == 0:
            raise ValueError("max: must be >= 1 sample with type: uniform")
        return self


class BurstLossConfig(Strict):
    """Gilbert–Elliott bursty loss: a two-state Markov chain per direction.

    p_enter: P(good -> bad) per packet; p_exit: P(bad -> good); loss_good / loss_bad: loss probability in
    each state. Mean loss = (p_enter loss_bad + p_exit loss_good) / (p_enter + p_exit).
    """

    p_enter: Annotated[float, Field(ge=0, le=1)] = 0.01
    p_exit: Annotated[float, Field(gt=0, le=1)] = 0.2
    loss_good: Annotated[float, Field(ge=0, le=1)] = 0.0
    loss_bad: Annotated[float, Field(ge=0, le=1)] = 1.0

    @property
    def mean_loss(self) -> float:
        return (self.p_enter * self.loss_bad + self.p_exit * self.loss_good) / (self.p_enter + self.p_exit)


class ChannelConfig(Strict):
    """The communication channel between master and slave, applied to every packet of every coupling.

    Attributes:
        delay: constant delay [samples] master -> slave, and slave -> master unless ``delay_back`` is set.
        delay_back: constant delay [samples] slave -> master.
        jitter: time-varying delay (see :class:`JitterConfig`).
        reorder: with jitter, whether a packet may overtake an earlier one (false: FIFO, a packet waits
            for the one before it).
        loss: independent loss probability per packet.
        burst: Gilbert–Elliott bursty loss instead of ``loss``.
        on_loss: what the receiver uses when no new packet arrived: ``hold`` the last one (as the
            coupling re-delivers it: energy packets are never duplicated), ``zero`` (the idle packet),
            or ``default``: the coupling's safe choice.
    """

    delay: Annotated[int, Field(ge=0)] = 0
    delay_back: Annotated[int, Field(ge=0)] | None = None
    jitter: JitterConfig = JitterConfig()
    reorder: bool = False
    loss: Annotated[float, Field(ge=0, lt=1)] = 0.0
    burst: BurstLossConfig | None = None
    on_loss: Literal["default", "hold", "zero"] = "default"

    @model_validator(mode="after")
    def _exclusive(self) -> "ChannelConfig":
        if self.burst is not None and self.loss:
            raise ValueError("burst: give either loss (independent) or burst (Gilbert-Elliott), not both")
        return self

    @property
    def ideal(self) -> bool:
        """Constant delay, no loss: the channel is a pure delay line."""
        return self.jitter.type == "none" and not self.loss and self.burst is None

    @property
    def delays(self) -> tuple[int, int]:
        """(master -> slave, slave -> master) constant delays [samples]."""
        return self.delay, self.delay if self.delay_back is None else self.delay_back


class EstimatorConfig(Strict):
    """How one side turns its measured position into velocity and acceleration.

    ideal: MuJoCo's joint velocity; acceleration by backward difference of it.
    difference: backward differences of the measured position (optional first-order LPF, ``cutoff_hz``).
    kf, kf_ss, kp, kp_ss: the seed's constant-acceleration Kalman filter / predictor, time-varying or steady
    state (``q``, ``r``, ``p0``; see :mod:`teleop_mj.estimation`).
    """

    type: Literal["ideal", "difference", "kf", "kf_ss", "kp", "kp_ss"] = "ideal"
    cutoff_hz: Annotated[float, Field(gt=0)] | None = None
    q: Positive = 1000.0
    r: Positive = 1.0
    p0: Positive = 0.1

    @model_validator(mode="after")
    def _cutoff_only_for_difference(self) -> "EstimatorConfig":
        if self.cutoff_hz is not None and self.type != "difference":
            raise ValueError(f"cutoff_hz: only with type: difference (got type: {self.type})")
        return self


class SideSensors(Strict):
    """Measurement model of one side.

    position_resolution: encoder quantum [m] (0: none). position_noise: std of Gaussian position noise [m].
    force_noise: std of Gaussian noise on the measured force (f_h at the master, f_e at the slave) [N].
    """

    position_resolution: NonNegative = 0.0
    position_noise: NonNegative = 0.0
    force_noise: NonNegative = 0.0
    estimator: EstimatorConfig = EstimatorConfig()

    @property
    def ideal(self) -> bool:
        return (
            self.position_resolution == 0.0
            and self.position_noise == 0.0
            and self.force_noise == 0.0
            and self.estimator.type == "ideal"
        )


class SensorsConfig(Strict):
    master: SideSensors = SideSensors()
    slave: SideSensors = SideSensors()


class RecordingConfig(Strict):
    """Rerun output. rerun: write ``recording.rrd``. connect: stream live to a viewer at this gRPC address.

    scene_rate: display rate of the 3D scene [Hz] (0: no 3D scene). stream_block: simulated time sent per
    block when streaming live [s].
    """

    rerun: bool = True
    connect: str | None = None
    scene_rate: NonNegative = 50.0
    stream_block: Positive = 0.5


class Experiment(Strict):
    """A whole experiment. ``architecture`` is validated by the registered model of its ``type``."""

    name: Annotated[str, Field(pattern=r"^[A-Za-z0-9_][A-Za-z0-9_.-]*$")] = "experiment"  # names runs/<name>/
    description: str = ""
    sim: SimConfig = SimConfig()
    master: MasterConfig = MasterConfig()
    slave: SlaveConfig = SlaveConfig()
    environment: EnvironmentConfig = EnvironmentConfig()
    operator: Annotated[Union[PidOperator, ForceOperator], Field(discriminator="type")] = PidOperator(type="pid")
    channel: ChannelConfig = ChannelConfig()
    sensors: SensorsConfig = SensorsConfig()
    architecture: Any
    recording: RecordingConfig = RecordingConfig()

    @field_validator("architecture", mode="before")
    @classmethod
    def _architecture(cls, value: Any) -> Any:
        if not isinstance(value, BaseModel):
            raise ValueError("must be validated by its registered model (use config.load_dict)")
        return value

    @model_validator(mode="after")
    def _cross_checks(self) -> "Experiment":
        arch = self.architecture
        min_delay = getattr(arch, "min_delay", 0)
        for key, value in zip(("channel.delay", "channel.delay_back"), self.channel.delays):
            if value < min_delay and self.channel.jitter.type != "trace":  # a trace is checked when read
                raise ValueError(
                    f"{key}: {arch.type} needs a delay of at least {min_delay} sample(s) (got {value})"
                )
        if self.sim.steps < 2:
            raise ValueError(f"sim.duration: shorter than two samples of sim.dt (got {self.sim.duration})")
        check = getattr(arch, "check_experiment", None)  # an architecture's own checks across sections
        if check is not None:
            check(self)
        return self


# --------------------------------------------------------------------------------------------------------
# Loading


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


_TAGS = {"pid", "force"}  # discriminator tags pydantic puts in error locations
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
    for err in exc.errors(include_url=False):
        loc = [str(p) for p in err["loc"] if str(p) not in _TAGS]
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
    from teleop_mj.architectures import config_model  # late import: architectures import this module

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
    file exists here: see :func:`teleop_mj.shipped.resolve_config`.
    """
    from teleop_mj.shipped import resolve_config

    path = resolve_config(path)
    data = _resolve_extends(path)
    data = apply_overrides(data, parse_overrides(list(overrides)))
    experiment = load_dict(data, name=default_name(path))
    if experiment.channel.jitter.type == "trace":
        from teleop_mj.channel import read_delay_trace  # late import: channel imports this module

        read_delay_trace(experiment.channel.jitter.file)  # ConfigError naming the file and line
    return experiment


def to_yaml(experiment: Experiment) -> str:
    """The fully resolved config as YAML (every default explicit), loadable again with ``load``."""
    return yaml.safe_dump(experiment.model_dump(mode="json"), sort_keys=False)
