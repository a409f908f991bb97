"""Lockstep sweeps: the points of one model structure run as the worlds of one MuJoCo model, a batch at a time.

``teleop-mj sweep --engine lockstep`` (the default) groups the grid's points into batches
(:func:`batches`) and runs each batch with :func:`evaluate_batch`: every point of the batch becomes one
world of :class:`teleop_mj.core.worlds.Worlds`, stepped by one ``mj_step`` per sample. A batch's outcomes
are the outcomes :func:`teleop_mj.apps.sweep.point.evaluate` gives for its points one by one (the process
engine), with the exactness of :mod:`teleop_mj.core.worlds`: bit for bit for worlds MuJoCo does not
constrain, within about 1e-14 relative for worlds pressing on their walls at the same time
(docs/sweeps.md, "Lockstep engine").

Batches are formed from the whole grid, in grid order, independently of what a results table already
holds, so a resumed sweep runs every unfinished batch with the same worlds as the first attempt did and
writes the same numbers (:func:`teleop_mj.apps.sweep.runner.run_sweep` skips the batches whose points all
have rows and writes only the missing rows of the others).

Which points may share a batch: those whose values of the keys that decide the model's structure are
equal (:func:`structure_key`: :data:`teleop_mj.core.worlds.SHARED` and ``channel.on_loss``, which with the
architecture fixes the loss policy the engine takes as one scalar). The grid alone decides it (a point's
own values of those keys; the others come from the base config), so no config is loaded to plan. Inside a
batch, :func:`evaluate_batch` checks the resolved configs again and runs as singles (the process engine)
whatever cannot share a model after all: a point alone in its structure, an invalid point (its row carries
the error), a set of worlds that :class:`~teleop_mj.core.worlds.Worlds` refuses.
"""
from __future__ import annotations

import time
from pathlib import Path
from typing import Any, Sequence

from teleop_mj.errors import ConfigError
from teleop_mj.apps.sweep.grid import Point
from teleop_mj.apps.sweep.point import evaluate, recording_name

__all__ = ["STRUCTURE_KEYS", "BATCH_WORLDS", "BATCH_BYTES", "structure_key", "batches", "batch_size",
           "evaluate_batch"]

#: Config keys that decide whether two points can be worlds of one model (dotted paths): the worlds'
#: SHARED keys (:data:`teleop_mj.core.worlds.SHARED`) and ``channel.on_loss`` (with the architecture it
#: fixes the channel's loss policy, one scalar of the engine).
STRUCTURE_KEYS = ("sim.dt", "sim.substeps", "sim.integrator", "sim.duration", "sim.force_bound",
                  "architecture.type", "operator.type", "channel.on_loss")

#: Worlds per batch at most. Measured (``bench-sweep``; docs/sweeps.md, "Lockstep engine"), 10 s pp points
#: of the map's delays and stiffnesses, configs to metrics: 0.83 us per world-step in batches of 8, 0.71
#: of 16, 0.69 of 32, 0.65 of 64 (the engine prefetches the next world's rows, so its cost no longer grows
#: with the batch); 32 keeps a 400-point map on 2 workers in 13 batches, balanced to one batch.
BATCH_WORLDS = 32

#: Memory one batch may take [bytes]: the sum of its worlds' estimates (:mod:`teleop_mj.core.resources`,
#: the traces the metrics are computed from, the channels' rings); a worker holds one batch at a time.
BATCH_BYTES = 512 << 20


def _touches(key: str, structural: str) -> bool:
    """Whether setting ``key`` may change ``structural`` (the key itself or a section holding it)."""
    return key == structural or structural.startswith(key + ".")


def structure_key(point: Point) -> tuple:
    """The point's values of the keys that decide its model's structure (:data:`STRUCTURE_KEYS`): points
    with equal structure keys share the base config's values of every other structural key."""
    return tuple((k, repr(v)) for k, v in point if any(_touches(k, s) for s in STRUCTURE_KEYS))


def batch_size(base: dict, point: Point, *, name: str, fixed: Point = (), worlds: int = BATCH_WORLDS) -> int:
    """Worlds per batch for the points of ``point``'s structure: ``worlds``, bounded so that the batch's
    memory estimate (:func:`teleop_mj.core.resources.estimate` of this point, times the worlds) stays
    under :data:`BATCH_BYTES`. 1 when the point is invalid (its batch of one reports its error)."""
    from teleop_mj import config
    from teleop_mj.core import resources

    try:
        e = config.load_dict(config.apply_overrides(base, [*fixed, *point]), name=name)
        per_world = resources.estimate(e).run_bytes
    except ConfigError:
        return 1
    return max(1, min(worlds, BATCH_BYTES // max(per_world, 1)))


def batches(base: dict, points: Sequence[Point], *, name: str, fixed: Point = (),
            worlds: int = BATCH_WORLDS) -> list[tuple[Point, ...]]:
    """The grid's points as batches: grouped by :func:`structure_key` (groups in order of their first
    point, points in grid order), each group cut into runs of :func:`batch_size` points. Deterministic in
    the grid and the base config."""
    groups: dict[tuple, list[Point]] = {}
    for pt in points:
        groups.setdefault(structure_key(pt), []).append(pt)
    out: list[tuple[Point, ...]] = []
    for members in groups.values():
        # the longest delay of a group makes its largest rings: size the batch for the group's biggest point
        n = min(batch_size(base, pt, name=name, fixed=fixed, worlds=worlds) for pt in _largest(members))
        out += [tuple(members[i:i + n]) for i in range(0, len(members), n)]
    return out


def _largest(members: list[Point]) -> list[Point]:
    """The group's first point and its point of the largest numeric values (a few samples, not all:
    loading a config costs ~0.3 ms, 10 000 of them 3 s)."""
    def size(pt: Point) -> float:
        return sum(float(v) for _, v in pt if isinstance(v, (int, float)) and not isinstance(v, bool))

    return [members[0], max(members, key=size)]


def _signature(e) -> tuple:
    from teleop_mj.core.worlds import SHARED, _get

    return tuple(_get(e, k) for k in SHARED) + (e.channel.on_loss,)


def evaluate_batch(base: dict, points: Sequence[Point], *, name: str, rrd_dir: str | None = None,
                   fixed: Point = ()) -> list[dict[str, Any]]:
    """Run a batch of points as worlds of one model; one outcome per point, in order.

    Args and outcome: as :func:`teleop_mj.apps.sweep.point.evaluate`. ``wall_s`` of a world is the
    batch's wall time (configs, model, loop, metrics, recordings) divided by its worlds; ``us_per_step``
    the loop's time per world-step. A point whose config is invalid gets its error; points that cannot
    share a model, or a batch that fails, run one by one as :func:`~teleop_mj.apps.sweep.point.evaluate`
    runs them.
    """
    t0 = time.perf_counter()
    from teleop_mj import config

    outcomes: list[dict[str, Any] | None] = [None] * len(points)
    loaded: dict[tuple, list[tuple[int, Any]]] = {}
    for i, point in enumerate(points):
        try:
            e = config.load_dict(config.apply_overrides(base, [*fixed, *point]), name=name)
        except ConfigError:
            outcomes[i] = evaluate(base, point, name=name, rrd_dir=rrd_dir, fixed=fixed)  # its error row
            continue
        loaded.setdefault(_signature(e), []).append((i, e))
    for members in loaded.values():
        if len(members) == 1 or not _run_worlds(members, points, outcomes, rrd_dir=rrd_dir, t0=t0):
            for i, _ in members:
                outcomes[i] = evaluate(base, points[i], name=name, rrd_dir=rrd_dir, fixed=fixed)
    return outcomes  # type: ignore[return-value]


def _run_worlds(members, points, outcomes, *, rrd_dir, t0) -> bool:
    """Run ``members`` ((index, experiment) pairs) as worlds of one model and fill their outcomes; False
    (nothing filled) when the worlds cannot be built or run, so the caller runs them one by one."""
    from teleop_mj.core.worlds import Worlds

    t_group = time.perf_counter()
    try:
        results = Worlds([e for _, e in members]).run()
    except Exception:  # noqa: BLE001 - a refused or failed batch runs as singles, which report their own errors
        return False
    for (i, e), result in zip(members, results):
        out: dict[str, Any] = {"point": points[i], "stable": result.stable, "reason": result.reason,
                               "metrics": dict(result.metrics), "error": ""}
        if rrd_dir is not None:
            try:
                _write_rrd(rrd_dir, points[i], e, result)
            except Exception as exc:  # noqa: BLE001 - as evaluate: a failed recording is the point's error
                out.update(stable=None, reason="", metrics={}, error=f"{type(exc).__name__}: {exc}")
        outcomes[i] = out
    # the group's own time, plus its share of the batch's config loading (before the first group)
    share = (time.perf_counter() - t_group) / len(members) + (t_group - t0) / len(points)
    for i, _ in members:
        outcomes[i]["wall_s"] = share
    return True


def _write_rrd(rrd_dir: str, point: Point, experiment, result) -> None:
    """The world's recording, as :func:`teleop_mj.apps.sweep.point.evaluate` writes a point's."""
    from teleop_mj import config
    from teleop_mj.output.recording import experiment_properties, write_rrd

    props = {**experiment_properties(experiment), **{str(k): v for k, v in point}}
    write_rrd(Path(rrd_dir) / recording_name(point), result.signals, config_yaml=config.to_yaml(experiment),
              metrics=result.metrics, name=experiment.name, command="sweep", properties=props)
