"""Experiment configuration models: strict, frozen, validated at construction.

Each section of an experiment YAML file (``configs/*.yaml``) is a model below; unknown keys, wrong types and
non-physical values are refused when the model is built, and :mod:`teleop_mj.config.loading` turns that into
a :class:`~teleop_mj.errors.ConfigError` with a one-line message that names the key path, e.g.
``master.mass: must be > 0 (got -1)``.

The key names are part of the public contract (docs: ``docs/contract.md``). Architectures bring their own
config models through :mod:`teleop_mj.config.registry` (filled when :mod:`teleop_mj.core.couplings` is
imported), so ``architecture`` is validated by the model that its ``type`` names.
"""
from __future__ import annotations

import math
from typing import Annotated, Any, Literal, Union

from pydantic import BaseModel, ConfigDict, Field, field_validator, model_serializer, model_validator
from pydantic_core import PydanticCustomError

from teleop_mj.config.addresses import check_host_port
from teleop_mj.config.registry import min_delay as registered_min_delay


__all__ = [
    "DEFAULT_WORKSPACE",
    "Strict",
    "SimConfig",
    "DeviceConfig",
    "MasterConfig",
    "SlaveConfig",
    "EnvironmentConfig",
    "GEOMETRIC_ENVIRONMENTS",
    "Profile",
    "PidOperator",
    "ForceOperator",
    "ReplayOperator",
    "ArmOperator",
    "ARM_DEFAULTS",
    "UdpOperator",
    "pid_gains",
    "ChannelConfig",
    "JitterConfig",
    "BurstLossConfig",
    "EstimatorConfig",
    "SideSensors",
    "SensorsConfig",
    "RecordingConfig",
    "Experiment",
    "Positive",
    "NonNegative",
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
            allocated (:mod:`teleop_mj.config.shipped`); a config over it is refused with one line.
        realtime: pace the run to wall-clock time, one sample per ``dt`` (:mod:`teleop_mj.core.realtime`,
            docs/live.md); needed by ``operator.type: udp``, allowed with any operator.
    """

    dt: Positive = 0.001
    duration: Positive = 10.0
    seed: Annotated[int, Field(ge=0)] = 0
    substeps: Annotated[int, Field(ge=1)] = 1
    integrator: Literal["euler", "implicitfast", "implicit", "rk4"] = "implicitfast"
    bound: Positive = 10.0
    force_bound: Positive = 1.0e5
    max_memory_mb: Positive = 2048.0
    realtime: bool = False

    @property
    def steps(self) -> int:
        return int(round(self.duration / self.dt))


#: Default travel of either device's slide joint [m] (``master.workspace``, ``slave.workspace``): room for
#: the seed's 1 m sine with overshoot (the largest excursion of a shipped run that settles is 1.9 m, the
#: drifting wave-variable master of fig23_scattering_pf_delay400).
DEFAULT_WORKSPACE = (-2.5, 2.5)


class DeviceConfig(Strict):
    """A device: the 1-DoF prismatic device M dv/dt + D v = force, or an articulated MJCF device (``model``).

    Attributes:
        mass: [kg]. With a ``model``, only when given explicitly: every body's mass and inertia are scaled
            by one factor so the device's total mass equals it (the model's own masses otherwise).
        damping: [N s/m]. With a ``model``, only when given explicitly: the damping of every joint [N s/m
            or N m s/rad] (the model's own otherwise).
        workspace: ``[min, max]`` travel of the joint [m], containing the start position 0. Leaving it is
            divergence: the run stops there and ``stability`` is ``diverged``. It is a bound, not an end
            stop: the joint stays free, so the dynamics inside are unchanged. With a ``model``, the bound
            of every task coordinate.
        model: an MJCF file (absolute, relative to the config file, or to the shipped ``models/`` folder:
            :func:`teleop_mj.config.task.model_path`); None: the 1-DoF slide.
        end_effector: the name of the site whose world position the task follows (position tasks).
        task: the task axes, a subset of ``[x, y, z]`` of the site's position (default ``[x, y, z]``), or
            ``joints`` (every joint of the model). Both devices need the same number of axes.
    """

    mass: Positive
    damping: NonNegative
    workspace: tuple[float, float] = DEFAULT_WORKSPACE
    model: str | None = None
    end_effector: str | None = None
    task: tuple[Literal["x", "y", "z"], ...] | Literal["joints"] | None = None

    @field_validator("workspace", "task", mode="before")
    @classmethod
    def _pair(cls, value: Any) -> Any:
        return tuple(value) if isinstance(value, list) else value

    @field_validator("task")
    @classmethod
    def _axes(cls, value: Any) -> Any:
        if isinstance(value, tuple):
            if not value:
                raise ValueError("must name at least one of x, y, z (or be joints)")
            if len(set(value)) != len(value):
                raise ValueError(f"an axis is named twice (got {list(value)})")
        return value

    @model_validator(mode="after")
    def _articulated(self) -> "DeviceConfig":
        if self.model is None:
            for key in ("end_effector", "task"):
                if getattr(self, key) is not None:
                    raise ValueError(f"{key}: only with a model (an MJCF device)")
            return self
        if self.task is None:  # an articulated device's task: the end effector's position
            object.__setattr__(self, "task", ("x", "y", "z"))
        if self.task != "joints" and self.end_effector is None:
            raise ValueError("end_effector: a position task needs the end-effector site's name")
        return self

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


#: Environment types that are geometry (a geom contacted by the slave's ``ee_tip``); they need an
#: articulated slave (``slave.model``) and take 3-vectors (:mod:`teleop_mj.core.contact`, docs/devices.md).
GEOMETRIC_ENVIRONMENTS = ("plane", "box")


def _vector(value: Any, n: int, what: str) -> tuple[float, ...]:
    """``value`` as a tuple of ``n`` finite floats (ints accepted, bools refused), else ValueError."""
    if not isinstance(value, (list, tuple)) or len(value) != n or any(
            isinstance(v, bool) or not isinstance(v, (int, float)) for v in value):
        # The loader appends "(got ...)" for a scalar input itself.
        got = f" (got {_flow_value(value)})" if isinstance(value, (list, tuple)) else ""
        raise ValueError(f"must be {what}{got}")
    if not all(math.isfinite(v) for v in value):
        raise ValueError(f"must be finite (got {_flow_value(value)})")
    return tuple(float(v) for v in value)


def _unit(value: tuple[float, ...], what: str) -> tuple[float, ...]:
    """``value`` divided by its norm; a zero (or sub-1e-9) vector has no direction and is refused."""
    norm = math.sqrt(sum(v * v for v in value))
    if norm < 1e-9:
        raise ValueError(f"must be a non-zero {what} (got {_flow_value(value)})")
    return tuple(v / norm for v in value)


def _flow_value(value: Any) -> str:
    return "[" + ", ".join(map(repr, value)) + "]" if isinstance(value, (list, tuple)) else repr(value)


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

    Geometric environments (an articulated slave, ``slave.model``, only; docs/devices.md): a static geom
    touched by the slave's ``ee_tip`` sphere, with normal force ``Ke * penetration + Be * v_n`` (clamped
    >= 0) exactly (:mod:`teleop_mj.core.contact`).
    ``plane``: the half-space behind the plane through ``position`` (a point [x, y, z] [m], world frame) with
    outward ``normal`` [nx, ny, nz] (pointing from the environment to the free side; any non-zero vector,
    normalised here: the resolved config holds the unit vector).
    ``box``: a box of centre ``position`` [m], half-extents ``size`` [m] and orientation ``quat``
    [w, x, y, z] (MuJoCo's convention, normalised here; default: axis-aligned).
    ``friction``: Coulomb coefficient mu of the contact (plane and box only); absent: frictionless.
    """

    type: Literal["wall", "none", "force", "spring", "plane", "box"] = "wall"
    position: Union[float, tuple[float, float, float]] = 0.8
    stiffness: Positive = 200.0
    damping: NonNegative = 10.0
    profile: "Profile | None" = None
    normal: tuple[float, float, float] | None = None
    size: tuple[float, float, float] | None = None
    quat: tuple[float, float, float, float] | None = None
    friction: Positive | None = None

    @field_validator("position", mode="wrap")
    @classmethod
    def _position(cls, value: Any, handler: Any, info: Any) -> Any:
        if info.data.get("type") in GEOMETRIC_ENVIRONMENTS:
            return _vector(value, 3, f"a point [x, y, z] [m] for type {info.data['type']}")
        # The 1-DoF types: a strict number, exactly as before the geometric types existed.
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise PydanticCustomError("float_type", "Input should be a valid number")
        return float(value)

    @field_validator("normal", mode="before")
    @classmethod
    def _normal(cls, value: Any) -> Any:
        return None if value is None else _unit(_vector(value, 3, "a 3-vector [nx, ny, nz]"), "3-vector")

    @field_validator("size", mode="before")
    @classmethod
    def _size(cls, value: Any) -> Any:
        if value is None:
            return None
        size = _vector(value, 3, "half-extents [sx, sy, sz] [m]")
        if min(size) <= 0.0:
            raise ValueError(f"half-extents must be > 0 (got {_flow_value(size)})")
        return size

    @field_validator("quat", mode="before")
    @classmethod
    def _quat(cls, value: Any) -> Any:
        return None if value is None else _unit(_vector(value, 4, "a quaternion [w, x, y, z]"), "quaternion")

    @model_serializer(mode="wrap")
    def _dump(self, handler: Any) -> dict:
        # Absent geometric keys stay absent: a 1-DoF run's resolved config.yaml is what it was before them.
        data = handler(self)
        for key in ("normal", "size", "quat", "friction"):
            if data.get(key, 0) is None:
                del data[key]
        return data

    @model_validator(mode="after")
    def _keys_of_the_type(self) -> "EnvironmentConfig":
        if self.profile is not None and self.type not in ("force", "spring"):
            raise ValueError(f"profile: only with environment.type force or spring (got type {self.type})")
        only = {"normal": ("plane",), "size": ("box",), "quat": ("box",), "friction": GEOMETRIC_ENVIRONMENTS}
        for key, types in only.items():
            if getattr(self, key) is not None and self.type not in types:
                raise ValueError(f"{key}: only with environment.type {' or '.join(types)} (got type {self.type})")
        if self.type == "plane" and self.normal is None:
            raise ValueError("normal: type plane needs its outward normal [nx, ny, nz] (missing)")
        if self.type == "box" and self.size is None:
            raise ValueError("size: type box needs its half-extents [sx, sy, sz] [m] (missing)")
        return self


class Profile(Strict):
    """A scalar time profile p(t), used for references [m] and open-loop forces [N].

    constant: ``value``. step: ``offset`` before ``start`` [s], ``offset + amplitude`` after.
    sine: ``offset + amplitude sin(2 pi frequency (t - start))`` for t >= start (``offset`` before).
    chirp: linear chirp from ``frequency`` to ``frequency_end`` [Hz] over the run, amplitude ``amplitude``.
    ramp: ``offset + amplitude * clip((t - start) / rise, 0, 1)``.
    multisine: sum of ``len(harmonics)`` cosines of amplitude ``amplitude`` at ``harmonics[i] / period``
    [Hz] with Schroeder phases (periodic excitation for identification).
    ``phase`` [rad] is added to the sine's argument (a cosine is phase pi/2: a circle is two sines).
    A constant's ``value`` may be a vector ``[fx, fy, fz]``, one component per task axis.
    """

    type: Literal["constant", "step", "sine", "chirp", "ramp", "multisine"] = "constant"
    value: float | tuple[float, ...] = 0.0
    amplitude: float = 1.0
    frequency: NonNegative = 0.1
    frequency_end: NonNegative = 10.0
    offset: float = 0.0
    start: NonNegative = 0.0
    rise: Positive = 1.0
    period: Positive = 4.0
    harmonics: tuple[Annotated[int, Field(ge=1)], ...] = (1,)
    phase: float = 0.0

    @model_validator(mode="before")
    @classmethod
    def _shorthand(cls, data: Any) -> Any:
        # ``reference: sine`` is shorthand for ``reference: {type: sine}``.
        return {"type": data} if isinstance(data, str) else data

    @field_validator("harmonics", "value", mode="before")
    @classmethod
    def _listify(cls, value: Any) -> Any:
        return tuple(value) if isinstance(value, list) else value

    @model_validator(mode="after")
    def _vector_constant(self) -> "Profile":
        if isinstance(self.value, tuple):
            if self.type != "constant":
                raise ValueError(f"value: a vector value is a constant profile's (got type {self.type})")
            if not self.value or not all(math.isfinite(v) for v in self.value):
                raise ValueError(f"value: a vector needs finite components (got {list(self.value)})")
        return self


EnvironmentConfig.model_rebuild()  # resolve the forward reference to Profile


class PidOperator(Strict):
    """The seed's human-intention controller: a PID on ``x_ref - x_m`` producing the operator force.

    f_h = kp (x_ref - x_m) + ki * integral(x_ref - x_m) dt - kd v_m   [N]
    (derivative on the measured velocity, so a step reference gives no derivative kick).
    In a task space of d axes the law applies per axis with the same gains; ``reference`` is then a list of
    d profiles (one per axis: a point is d constants, a line d ramps, a circle two sines a quarter period
    apart) or one constant with a vector value.
    """

    @field_validator("reference", mode="before")
    @classmethod
    def _listify(cls, value: Any) -> Any:
        return tuple(value) if isinstance(value, list) else value

    type: Literal["pid"]
    reference: Profile | tuple[Profile, ...] = Profile(type="sine", amplitude=1.0, frequency=0.1)
    kp: NonNegative = 400.0
    ki: NonNegative = 100.0
    kd: NonNegative = 40.0


class ForceOperator(Strict):
    """An open-loop operator: f_h(t) = profile(t) [N], whatever the master does; in d task axes a list of d
    profiles or a constant vector ``value: [fx, fy, fz]``."""

    type: Literal["force"]
    profile: Profile | tuple[Profile, ...] = Profile(type="constant", value=0.0)

    @field_validator("profile", mode="before")
    @classmethod
    def _listify(cls, value: Any) -> Any:
        return tuple(value) if isinstance(value, list) else value


class ReplayOperator(Strict):
    """A recorded signal replayed as the operator (docs/algorithms.md §8.1).

    ``file``: a run's ``trace.npz`` or a CSV whose header is ``t,<signal>,...`` (``t`` [s] strictly
    increasing); a relative path is relative to the config file that names it (as ``channel.jitter.file``),
    or to the working directory for a ``--set`` value. ``signal``: the recorded column, ``f_h`` (the
    operator force [N], applied open loop) or ``x_ref`` (the reference [m] of the intention PID, whose gains
    ``kp``, ``ki``, ``kd`` are given as for ``type: pid``, with its defaults). The samples are resampled to
    ``sim.dt``: taken as they are when the file's time base is the run's (t_i = i dt), else linearly
    interpolated. The file must cover the run, [0, (steps - 1) dt]: a run longer than the file is refused
    (there is no recorded value to hold). The file is read and checked when the config is loaded.
    """

    type: Literal["replay"]
    file: str
    signal: Literal["f_h", "x_ref"] = "f_h"
    kp: NonNegative | None = None
    ki: NonNegative | None = None
    kd: NonNegative | None = None

    @model_validator(mode="after")
    def _gains_only_for_x_ref(self) -> "ReplayOperator":
        if self.signal == "f_h":
            for key in ("kp", "ki", "kd"):
                if getattr(self, key) is not None:
                    raise ValueError(f"{key}: only with signal: x_ref (a replayed f_h is applied open loop)")
        return self

    def gains(self) -> tuple[float, float, float]:
        """(kp, ki, kd) of the intention PID for ``signal: x_ref``: the given ones, else ``pid``'s defaults."""
        d = PidOperator.model_fields
        return tuple(float(getattr(self, k) if getattr(self, k) is not None else d[k].default)
                     for k in ("kp", "ki", "kd"))


#: Default hand holding a stylus (docs/algorithms.md §8.2, with the published ranges and their sources):
#: mass [kg], damping [N s/m], stiffness [N/m].
ARM_DEFAULTS = {"mass": 0.2, "damping": 5.0, "stiffness": 300.0}


class ArmOperator(Strict):
    """A passive human arm holding the master's handle, driven by an intention (docs/algorithms.md §8.2).

    The arm is a mass ``mass`` [kg] rigidly grasping the handle (added to the master's body in MuJoCo), a
    damper ``damping`` [N s/m] (added to the master's joint damping: MuJoCo integrates it implicitly) and a
    spring ``stiffness`` [N/m] toward the intention point x_0(t) = ``reference`` [m], held over the sample,
    plus an open-loop intention force f_0(t) = ``profile`` [N]::

        f_h(k) = K (x_0(t_k) - x_m(k)) + f_0(t_k)         (the damper and the mass act inside MuJoCo)

    Passive for a constant intention when ``damping >= stiffness * sim.dt / 2`` (Colgate & Schenkel 1997),
    which is checked; the premise (MuJoCo's implicit damping, semi-implicit position, one substep) is
    checked too.
    """

    type: Literal["arm"]
    mass: NonNegative = ARM_DEFAULTS["mass"]
    damping: NonNegative = ARM_DEFAULTS["damping"]
    stiffness: NonNegative = ARM_DEFAULTS["stiffness"]
    reference: Profile = Profile(type="constant", value=0.0)
    profile: Profile = Profile(type="constant", value=0.0)


class UdpOperator(Strict):
    """A live device over UDP: an external process sends, every sample, the operator force (``mode:
    force``: f_h(k) is the newest force received) or the device's measured state (``mode: state``: the
    simulated master follows the device through a virtual coupling, f_h = stiffness (x_dev - x_m) +
    damping (v_dev - v_m)), and receives the force to render. Packet format, hold and safe stop:
    docs/live.md. Needs ``sim.realtime: true``.

    Attributes:
        mode: ``force`` or ``state``.
        bind: ``HOST:PORT`` the simulator listens on (port 0: any free port, printed on stderr).
        peer: ``HOST:PORT`` the replies go to; None: the sender of the first valid packet (learned).
        timeout: [ms] without a valid packet after which the run makes its safe stop.
        start_timeout: [s] the simulator waits for the first packet before giving up (exit 1).
        stiffness: virtual coupling stiffness [N/m] (``mode: state`` only; default :data:`COUPLING_DEFAULTS`).
        damping: virtual coupling damping [N s/m] (``mode: state`` only; likewise).
    """

    type: Literal["udp"]
    mode: Literal["force", "state"] = "force"
    bind: str = "127.0.0.1:47100"
    peer: str | None = None
    timeout: Positive = 100.0
    start_timeout: Positive = 10.0
    stiffness: Positive | None = None
    damping: NonNegative | None = None

    @model_validator(mode="before")
    @classmethod
    def _coupling_only_for_state(cls, data: Any) -> Any:
        # state mode: the coupling's defaults made explicit (config.yaml shows them); force mode: none
        if isinstance(data, dict):
            if data.get("mode", "force") == "state":
                data = {**COUPLING_DEFAULTS, **{k: v for k, v in data.items() if v is not None}}
            else:
                for key in COUPLING_DEFAULTS:
                    if data.get(key) is not None:
                        raise ValueError(f"{key}: only with mode: state (the virtual coupling to a real device)")
        return data

    @field_validator("bind")
    @classmethod
    def _bind(cls, value: str) -> str:
        return check_host_port(value, what="bind", port_zero=True)

    @field_validator("peer")
    @classmethod
    def _peer(cls, value: str | None) -> str | None:
        return None if value is None else check_host_port(value, what="peer", port_zero=False)


def pid_gains(op: Any) -> tuple[float, float, float] | None:
    """(kp [N/m], ki [N/(m s)], kd [N s/m]) of the PID through which an operator closes the loop on the
    master's sampled state, f_h = kp (r - x_m) + ki sum (r - x_m) dt + kd (dr/dt - v_m), r exogenous; None
    for an operator that is an open-loop force (``force``, a replayed ``f_h``, a live device's force) or
    the arm (its spring alone is sampled: :class:`ArmOperator`).

    * ``pid``: its gains; a replayed ``x_ref``: the same PID on a recorded reference (docs/algorithms.md §8.1);
    * ``udp`` in state mode: the virtual coupling K_c (x_dev - x_m) + B_c (v_dev - v_m), kp = K_c, ki = 0,
      kd = B_c, the device's state exogenous (docs/live.md).
    """
    if op.type == "pid":
        return float(op.kp), float(op.ki), float(op.kd)
    if op.type == "replay" and op.signal == "x_ref":
        return op.gains()
    if op.type == "udp" and op.mode == "state":
        return float(op.stiffness), 0.0, float(op.damping)
    return None


#: The virtual coupling's defaults in ``mode: state``: K_c [N/m], B_c [N s/m] (K_c dt^2 / M_m = 0.01 and
#: B_c dt / M_m = 0.1 on the seed's 0.5 kg master at 1 ms; damping ratio 0.5 on that mass).
COUPLING_DEFAULTS = {"stiffness": 5000.0, "damping": 50.0}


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
    state (``q``, ``r``, ``p0``; see :mod:`teleop_mj.estimation.estimators`).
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


#: ``environment.type`` values MJCF devices run with: free motion and the geometric contact (core/contact.py).
_ARTICULATED_ENVIRONMENTS = ("none",) + GEOMETRIC_ENVIRONMENTS


class Experiment(Strict):
    """A whole experiment. ``architecture`` is validated by the registered model of its ``type``."""

    name: Annotated[str, Field(pattern=r"^[A-Za-z0-9_][A-Za-z0-9_.-]*$")] = "experiment"  # names runs/<name>/
    description: str = ""
    sim: SimConfig = SimConfig()
    master: MasterConfig = MasterConfig()
    slave: SlaveConfig = SlaveConfig()
    environment: EnvironmentConfig = EnvironmentConfig()
    operator: Annotated[Union[PidOperator, ForceOperator, ReplayOperator, ArmOperator, UdpOperator],
                        Field(discriminator="type")] = PidOperator(type="pid")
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
        env = self.environment.type
        if env in GEOMETRIC_ENVIRONMENTS and getattr(self.slave, "model", None) is None:
            # The 1-DoF scene's slave is a slide joint with no geometry to touch a plane or a box.
            raise ValueError(f"environment.type: {env} needs an articulated slave (slave.model, an MJCF file "
                             "with an ee_tip geom); the 1-DoF scene has only the wall")
        arch = self.architecture
        min_delay = registered_min_delay(arch.type)  # the coupling's spec says it (core/couplings/spec.min_delay)
        for key, value in zip(("channel.delay", "channel.delay_back"), self.channel.delays):
            if value < min_delay and self.channel.jitter.type != "trace":  # a trace is checked when read
                raise ValueError(
                    f"{key}: {arch.type} needs a delay of at least {min_delay} sample(s) (got {value})"
                )
        if self.operator.type == "udp" and not self.sim.realtime:
            raise ValueError("operator.type: udp needs sim.realtime: true (a live device runs in wall-clock time)")
        if self.sim.steps < 2:
            raise ValueError(f"sim.duration: shorter than two samples of sim.dt (got {self.sim.duration})")
        if self.operator.type == "arm":
            _check_arm(self)
        self._check_devices()
        check = getattr(arch, "check_experiment", None)  # an architecture's own checks across sections
        if check is not None:
            check(self)
        return self

    def _check_devices(self) -> None:
        """Articulated devices (``master.model``/``slave.model``): both or neither, what they support, and
        the MJCF checks of :func:`teleop_mj.config.task.check_devices`."""
        from teleop_mj.config.task import check_axes, check_devices

        m, s = self.master.model is not None, self.slave.model is not None
        if m != s:
            missing = "slave.model" if m else "master.model"
            raise ValueError(f"{missing}: both devices are MJCF models or neither (the other one is)")
        if not m:
            check_axes(self, 1)  # the 1-DoF scene is the one-axis task space
            return
        if self.sim.integrator == "rk4":
            raise ValueError("sim.integrator: rk4 cannot be split into mj_step1/mj_step2, which MJCF devices "
                             "need (the task positions at the current state); use euler, implicit or implicitfast")
        if self.environment.type not in _ARTICULATED_ENVIRONMENTS:
            raise ValueError(f"environment.type: {self.environment.type} is the 1-DoF scene's; with MJCF devices "
                             f"use one of {', '.join(_ARTICULATED_ENVIRONMENTS)}")
        if self.operator.type not in ("pid", "force"):
            raise ValueError(f"operator.type: {self.operator.type} drives the 1-DoF scene only; with MJCF devices "
                             "use pid or force")
        if (self.master.task == "joints") != (self.slave.task == "joints"):
            raise ValueError("slave.task: both tasks are joints or both are position axes")
        check_devices(self)

def _check_arm(e: "Experiment") -> None:
    """The premise of the arm's passivity (docs/algorithms.md §8.2): one MuJoCo step per sample of an
    integrator with implicit joint damping and semi-implicit position, and the sampled spring's bound."""
    op, sim = e.operator, e.sim
    if sim.integrator == "rk4":
        raise ValueError("sim.integrator: the arm operator needs euler, implicitfast or implicit "
                         "(implicit damping; got rk4)")
    if sim.substeps != 1:
        raise ValueError(f"sim.substeps: the arm operator's energy is exact with one MuJoCo step per sample "
                         f"(got {sim.substeps})")
    bound = op.stiffness * sim.dt / 2.0
    if op.damping < bound:
        raise ValueError(f"operator.damping: the arm's sampled spring is passive only with damping >= "
                         f"stiffness * sim.dt / 2 = {bound:g} N s/m (got {op.damping:g})")
