"""The 3D scene: geometry from the MuJoCo model, transforms at the display rate, a 3D view in the blueprint."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from teleop_mj import config
from teleop_mj.output import scene
from teleop_mj.cli import main
from teleop_mj.core.plant import build_model
from conftest import CONFIGS, experiment, rrd_verify

FIG3 = CONFIGS / "fig03_four_channel_contact_sine.yaml"


def read_scene(rrd: Path) -> dict[str, dict]:
    """entity -> {"static": [column names], "t": sim_time [ns] of temporal rows, "<component>": values}."""
    import rerun.chunk as rc

    out: dict[str, dict] = {}
    for chunk in rc.RrdReader(str(rrd)).stream().to_chunks():
        if not chunk.entity_path.startswith("/scene"):
            continue
        rb = chunk.to_record_batch()
        ent = out.setdefault(chunk.entity_path, {"static": [], "t": []})
        if chunk.is_static:
            ent["static"] += [n for n in rb.schema.names if ":" in n]
            for n in rb.schema.names:
                if ":" in n:
                    ent.setdefault("static:" + n, rb.column(n).to_pylist()[0])
            continue
        ent["t"] += rb.column("sim_time").cast("int64").to_pylist()
        for n in rb.schema.names:
            if ":" in n:
                ent.setdefault(n, []).extend(v[0] for v in rb.column(n).to_pylist())
    for ent in out.values():
        order = np.argsort(ent["t"], kind="stable")
        for k, v in list(ent.items()):
            if k != "static" and not k.startswith("static:") and len(v) == len(order):
                ent[k] = np.asarray(v)[order]
    return out


def view_classes(rrd: Path) -> list[str]:
    import rerun.chunk as rc

    reader = rc.RrdReader(str(rrd))
    classes = []
    for store in reader.blueprints():
        for chunk in reader.stream(store=store).to_chunks():
            rb = chunk.to_record_batch()
            if "ViewBlueprint:class_identifier" in rb.schema.names:
                classes += [v[0] for v in rb.column("ViewBlueprint:class_identifier").to_pylist()]
    return classes


def test_the_scene_is_read_from_the_mujoco_geometry():
    exp = experiment(environment={"position": 0.6})
    sc = scene.from_experiment(exp)
    assert [b.name for b in sc.bodies] == ["world", "master", "slave", "wall"]
    master, slave, wall = sc.body("master"), sc.body("slave"), sc.body("wall")
    assert master.joint == "x_m" and slave.joint == "x_s" and wall.joint is None
    np.testing.assert_allclose(master.axis, (1, 0, 0))
    np.testing.assert_allclose(wall.pos, (0.6, 0, 0))  # the wall body follows environment.position
    model = build_model(exp)
    handle = model.geom("master_handle")
    shape = {s.name: s for s in master.shapes}["master_handle"]
    assert shape.kind == "box" and shape.size == tuple(handle.size) and shape.pos == tuple(handle.pos)
    assert {s.name: s.kind for s in master.shapes} == {"master_handle": "box", "master_stick": "capsule"}
    np.testing.assert_allclose(master.positions(np.array([0.0, 0.25])), [[0.0, 0.4, 0.0], [0.25, 0.4, 0.0]])
    free = scene.from_experiment(experiment(environment={"type": "none"}))
    assert "wall" not in [b.name for b in free.bodies]
    with pytest.raises(KeyError, match="no body 'wall'"):
        free.body("wall")


@pytest.mark.parametrize("dt,rate,stride", [(1e-3, 50, 20), (1e-3, 60, 17), (1e-3, 2000, 1), (0.01, 50, 2)])
def test_display_stride(dt, rate, stride):
    assert scene.display_stride(dt, rate) == stride


def test_display_indices_blockwise_equal_the_whole_trace():
    whole = scene.display_indices(1003, 1e-3, 50)
    assert whole[0] == 0 and np.all(np.diff(whole) == 20) and whole[-1] == 1000
    parts = np.concatenate([scene.display_indices(min(k + 130, 1003), 1e-3, 50, start=k) for k in range(0, 1003, 130)])
    np.testing.assert_array_equal(parts, whole)
    with pytest.raises(ValueError, match="rate"):
        scene.display_stride(1e-3, 0)


@pytest.fixture(scope="module")
def recorded(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("scene") / "fig3"
    assert main(["run", str(FIG3), "--set", "sim.duration=3", "--out", str(out), "--quiet"]) == 0
    return out


def test_the_recording_has_the_scene_at_the_display_rate(recorded: Path):
    rrd = recorded / "recording.rrd"
    verify = rrd_verify(rrd)
    assert verify.returncode == 0, verify.stderr
    ents = read_scene(rrd)
    for static in ("/scene/master/master_handle", "/scene/master/master_stick", "/scene/slave/slave_body",
                   "/scene/wall/wall", "/scene/world/floor"):
        assert ents[static]["static"], static
    assert "Capsules3D:lengths" in ents["/scene/master/master_stick"]["static"]
    np.testing.assert_allclose(ents["/scene/wall"]["static:Transform3D:translation"], [[0.8, 0, 0]])

    trace = np.load(recorded / "trace.npz")
    duration, rate = 3.0, config.load(recorded / "config.yaml").recording.scene_rate
    assert rate == 50.0
    for body, sig, y in (("master", "x_m", 0.4), ("slave", "x_s", 0.0)):
        ent = ents[f"/scene/{body}"]
        assert len(ent["t"]) == int(duration * rate)  # 150 frames over 3 s, not 3000
        np.testing.assert_array_equal(np.diff(ent["t"]), int(1e9 / rate))  # every 20 ms of sim_time
        xyz = np.stack(ent["Transform3D:translation"])
        np.testing.assert_allclose(xyz[:, 0], trace[sig][::20], rtol=0, atol=1e-6)  # float32 in Rerun
        np.testing.assert_allclose(xyz[:, 1:], np.tile([y, 0.0], (len(xyz), 1)))
    f_e = np.stack(ents["/scene/slave/f_e"]["Arrows3D:vectors"])
    np.testing.assert_allclose(f_e[:, 0], trace["f_e"][::20] * 0.005, atol=1e-6)
    assert "3D" in view_classes(rrd) and "TimeSeries" in view_classes(rrd)


def test_scene_rate_is_configurable_and_cheap(tmp_path: Path, recorded: Path):
    slow = tmp_path / "slow"
    assert main(["run", str(FIG3), "--set", "sim.duration=3", "--set", "recording.scene_rate=10", "--out",
                 str(slow), "--quiet"]) == 0
    assert len(read_scene(slow / "recording.rrd")["/scene/slave"]["t"]) == 30
    none = tmp_path / "none"
    assert main(["run", str(FIG3), "--set", "sim.duration=3", "--set", "recording.scene_rate=0", "--out",
                 str(none), "--quiet"]) == 0
    assert read_scene(none / "recording.rrd") == {} and "3D" not in view_classes(none / "recording.rrd")
    added = (recorded / "recording.rrd").stat().st_size - (none / "recording.rrd").stat().st_size
    assert 0 < added < 100_000  # geometry + 150 frames of 2 transforms and 2 arrows (the plots: ~680 KB)
    assert main(["validate", str(FIG3), "--set", "recording.scene_rate=-1"]) == 2
