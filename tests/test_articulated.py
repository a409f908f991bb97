"""The articulated 3D scene and the plots per axis of a multi-DoF recording (issue 16, item 6).

Read back from real ``.rrd`` files with the SDK's chunk reader and compared with MuJoCo evaluated
independently (``mj_forward`` on a fresh ``MjData``, not the scene's ``mj_kinematics`` loop), with closed
forms (planar forward kinematics, the sphere-plane contact) and with the plain archetype forms.
"""
from __future__ import annotations

import tracemalloc
from pathlib import Path

import mujoco
import numpy as np
import pytest

import articulated_models as am
from teleop_mj.output import articulated as art
from teleop_mj.output import axes, recording
from conftest import rrd_verify

DT, RATE = 1e-3, 50.0
STRIDE = 20  # round(1 / (RATE * DT))


def trace(T: int, seed: int = 7) -> dict[str, np.ndarray]:
    """A seeded multi-DoF trace: smooth random joint paths, the slave's tip driven through the tilted plane."""
    rng = np.random.default_rng(seed)
    t = np.arange(T) * DT
    w = rng.uniform(0.5, 2.0, size=5)
    q_m = np.stack([0.8 * np.sin(w[0] * t + 0.3), 1.2 * np.sin(w[1] * t)], axis=1)
    s = t / max(t[-1], DT)
    q_s = np.stack([0.15 * np.sin(w[2] * t), 0.2 + 1.3 * s, 0.3 + 0.1 * np.sin(w[3] * t)], axis=1)
    f_h = rng.standard_normal((T, 2)).cumsum(axis=0) * 0.1
    f_e = np.abs(rng.standard_normal((T, 3))) * 2.0
    x_m = rng.standard_normal((T, 2))
    return {"t": t, "q_m": q_m, "q_s": q_s, "x_m": x_m, "f_h": f_h, "f_e": f_e,
            "tau_m": rng.standard_normal((T, 2)), "H_m": rng.uniform(0, 1, T), "x_wall_s": np.full(T, 0.1)}


def parts(models=None) -> list[art.Part]:
    master, slave = models or (am.planar2(), am.spatial3())
    return [art.Part("master", master, "q_m", site="ee", force="f_h", task=("x", "y")),
            art.Part("slave", slave, "q_s", offset=(0.0, 0.6, 0.0), site="ee", force="f_e", contact_geom="ee_tip")]


def write(path: Path, signals: dict, the_parts: list[art.Part]) -> Path:
    """What a multi-DoF run writes: the (T,) series as today, the (T, d) ones per axis, the scene, the layout."""
    import rerun as rr

    rec = recording.new_stream("mdof")
    rec.set_sinks(rr.FileSink(str(path)))
    panels = recording._send_series(rec, signals)
    vectors = axes.send_axes(rec, signals, axes={"x_m": ("x", "y")})
    art.send_articulated(rec, the_parts, signals, rate=RATE)
    rec.send_blueprint(axes.blueprint(panels, vectors, scene=True, eye=art.eye(the_parts)))
    rec.flush(timeout_sec=60)
    rec.disconnect()
    return path


def read(rrd: Path) -> dict[str, dict]:
    """entity -> {"static": {column: value}, "t": [ns], column: [row values]} of the recording store."""
    import rerun.chunk as rc

    out: dict[str, dict] = {}
    for chunk in rc.RrdReader(str(rrd)).stream().to_chunks():
        rb = chunk.to_record_batch()
        ent = out.setdefault(chunk.entity_path, {"static": {}, "t": []})
        cols = [n for n in rb.schema.names if ":" in n]
        if chunk.is_static:
            ent["static"].update({n: rb.column(n).to_pylist()[0] for n in cols})
            continue
        ent["t"] += rb.column("sim_time").cast("int64").to_pylist()
        for n in cols:
            ent.setdefault(n, []).extend(rb.column(n).to_pylist())
    for ent in out.values():
        order = np.argsort(ent["t"], kind="stable")
        for k, v in list(ent.items()):
            if k not in ("static", "t"):
                ent[k] = [v[i] for i in order]
        ent["t"] = np.asarray(ent["t"])[order] if ent["t"] else np.zeros(0)
    return out


def rows(values: list) -> np.ndarray:
    """Rows of one instance each -> (n, k)."""
    return np.array([v[0] for v in values], dtype=float)


@pytest.fixture(scope="module")
def recorded(tmp_path_factory) -> tuple[Path, dict]:
    signals = trace(2001)
    return write(tmp_path_factory.mktemp("mdof") / "both.rrd", signals, parts()), signals


def reference(model: mujoco.MjModel, q: np.ndarray) -> tuple[np.ndarray, np.ndarray, mujoco.MjData]:
    """xpos (nbody, 3) and xquat (nbody, 4) from a fresh MjData and mj_forward (the full pipeline)."""
    data = mujoco.MjData(model)
    data.qpos[:] = q
    mujoco.mj_forward(model, data)
    return data.xpos.copy(), data.xquat.copy(), data


def test_a_recording_with_both_devices_verifies(recorded):
    rrd, _ = recorded
    result = rrd_verify(rrd)
    assert result.returncode == 0, result.stderr
    ents = read(rrd)
    for ent in ("/scene/master/link1/link1_geom", "/scene/master/link2/stylus", "/scene/master/base/base_box",
                "/scene/master/world/floor", "/scene/slave/turret/wedge_geom", "/scene/slave/lower/ee_tip",
                "/scene/slave/lower/lower_geom", "/scene/slave/world/environment"):
        assert ents[ent]["static"], ent
    assert "Mesh3D:vertex_positions" in ents["/scene/slave/turret/wedge_geom"]["static"]
    assert "Ellipsoids3D:quaternions" in ents["/scene/slave/lower/lower_geom"]["static"]
    assert "Capsules3D:lengths" in ents["/scene/master/link1/link1_geom"]["static"]
    np.testing.assert_allclose(ents["/scene/slave"]["static"]["Transform3D:translation"], [[0.0, 0.6, 0.0]])


def test_the_logged_body_poses_are_mujocos_at_the_sampled_q(recorded):
    rrd, signals = recorded
    ents = read(rrd)
    idx = np.arange(0, 2001, STRIDE)
    assert idx.size == 101
    for part in parts():
        lay = art.layout(part)
        q = signals[part.q]
        ref = [reference(part.model, q[k]) for k in idx]
        for b, name, moving in zip(lay.bodies, lay.names, lay.moving):
            ent = ents[f"/scene/{part.prefix}/{name}"]
            xpos = np.array([r[0][b] for r in ref])
            xquat = np.array([r[1][b] for r in ref])[:, [1, 2, 3, 0]]  # MuJoCo (w, x, y, z) -> Rerun (x, y, z, w)
            if not moving:  # welded to the world: one static pose
                assert len(ent["t"]) == 0
                np.testing.assert_allclose(ent["static"]["Transform3D:translation"][0], xpos[0], atol=1e-7)
                continue
            np.testing.assert_array_equal(ent["t"], (idx * DT * 1e9).round().astype(np.int64))
            np.testing.assert_allclose(rows(ent["Transform3D:translation"]), xpos, rtol=0, atol=1e-6)  # float32
            np.testing.assert_allclose(rows(ent["Transform3D:quaternion"]), xquat, rtol=0, atol=1e-6)
    assert not ents["/scene/master/base"]["t"].size and ents["/scene/master/link2"]["t"].size == 101


def test_the_planar_arm_follows_its_closed_form_kinematics(recorded):
    """Link 2's origin and the tip: two-link planar trig, l1 = 0.2 m, l2 = 0.15 m, base at z = 0.12 m."""
    rrd, signals = recorded
    ents = read(rrd)
    q = signals["q_m"][::STRIDE]
    xyz = rows(ents["/scene/master/link2"]["Transform3D:translation"])
    np.testing.assert_allclose(xyz, np.stack([0.2 * np.cos(q[:, 0]), 0.2 * np.sin(q[:, 0]), np.full(len(q), 0.12)],
                                             axis=1), atol=1e-6)
    tip = rows(ents["/scene/master/f_h"]["Arrows3D:origins"])
    a = q[:, 0] + q[:, 1]
    np.testing.assert_allclose(tip[:, 0], 0.2 * np.cos(q[:, 0]) + 0.15 * np.cos(a), atol=1e-6)
    np.testing.assert_allclose(tip[:, 1], 0.2 * np.sin(q[:, 0]) + 0.15 * np.sin(a), atol=1e-6)


def test_the_arrows_are_the_force_traces_scaled(recorded):
    rrd, signals = recorded
    ents = read(rrd)
    idx = np.arange(0, 2001, STRIDE)
    f_h = rows(ents["/scene/master/f_h"]["Arrows3D:vectors"])
    np.testing.assert_allclose(f_h[:, :2], signals["f_h"][idx] * art.FORCE_SCALE, atol=1e-6)
    np.testing.assert_array_equal(f_h[:, 2], 0.0)  # a planar task: no force along z
    f_e = rows(ents["/scene/slave/f_e"]["Arrows3D:vectors"])
    np.testing.assert_allclose(f_e, signals["f_e"][idx] * art.FORCE_SCALE, atol=1e-6)
    assert ents["/scene/slave/f_e"]["static"]["Arrows3D:labels"] == ["f_e"]


def test_the_contact_point_is_drawn_only_in_contact_where_the_tip_meets_the_plane(recorded):
    """Sphere (centre c, radius r) on the plane through p0 with normal n: in contact iff h = n.(c - p0) < r;
    MuJoCo's contact point is midway between the two surfaces, c - n (r + h) / 2."""
    rrd, signals = recorded
    ents = read(rrd)
    slave = am.spatial3()
    idx = np.arange(0, 2001, STRIDE)
    n = np.array([0.0, -np.sin(0.3), np.cos(0.3)])  # the plane's z axis rotated 0.3 rad about x
    p0, r = np.array([0.25, 0.0, 0.0]), 0.01
    centres = np.array([reference(slave, signals["q_s"][k])[2].site_xpos[0] for k in idx])
    h = (centres - p0) @ n
    touching = h < r
    assert 10 < touching.sum() < len(idx) - 10  # the trace goes through the plane: both cases are checked
    points = ents["/scene/slave/contact"]["Points3D:positions"]
    assert [len(p) for p in points] == [int(k) for k in touching]
    expected = centres[touching] - n[None, :] * ((r + h[touching]) / 2)[:, None]
    np.testing.assert_allclose(np.array([p[0] for p in points if p]), expected, atol=1e-6)
    origins = rows(ents["/scene/slave/f_e"]["Arrows3D:origins"])
    np.testing.assert_allclose(origins[touching], expected, atol=1e-6)  # f_e acts at the contact point
    np.testing.assert_allclose(origins[~touching], centres[~touching], atol=1e-6)  # else at the tip's site
    # with a contact margin MuJoCo also reports the tip near the plane (dist > 0): not a contact drawn
    near = art.Part("slave", am.spatial3(margin=0.005), "q_s", site="ee", contact_geom="ee_tip")
    fr = art.frames(near, signals["q_s"], idx)
    np.testing.assert_array_equal(fr.count, touching)


def test_the_shared_model_with_prefixes_gives_the_separate_models_poses(tmp_path: Path):
    """Both devices in one model (names master/..., slave/..., the slave attached 0.6 m along +y): the same
    poses as the two models shown side by side with that offset."""
    signals = trace(401)
    both = am.combined()
    shared = [art.Part("master", both, "q_m", site="ee", force="f_h", task=("x", "y")),
              art.Part("slave", both, "q_s", site="ee", force="f_e", contact_geom="ee_tip")]
    a = read(write(tmp_path / "shared.rrd", signals, shared))
    b = read(write(tmp_path / "separate.rrd", signals, parts()))
    offset = {"master": np.zeros(3), "slave": np.array([0.0, 0.6, 0.0])}
    for prefix, body in (("master", "link1"), ("master", "link2"), ("slave", "turret"), ("slave", "lower")):
        got = rows(a[f"/scene/{prefix}/{body}"]["Transform3D:translation"])
        want = rows(b[f"/scene/{prefix}/{body}"]["Transform3D:translation"]) + offset[prefix]
        np.testing.assert_allclose(got, want, atol=1e-6)
        np.testing.assert_allclose(rows(a[f"/scene/{prefix}/{body}"]["Transform3D:quaternion"]),
                                   rows(b[f"/scene/{prefix}/{body}"]["Transform3D:quaternion"]), atol=1e-6)
    pa, pb = a["/scene/slave/contact"]["Points3D:positions"], b["/scene/slave/contact"]["Points3D:positions"]
    assert [len(p) for p in pa] == [len(p) for p in pb] and sum(map(len, pa)) > 3
    np.testing.assert_allclose([p[0] for p in pa if p], np.array([p[0] for p in pb if p]) + offset["slave"],
                               atol=1e-6)
    # the geoms lose their prefix; the world's geoms go to the part whose prefix they carry
    assert "/scene/master/world/floor" in a and "/scene/slave/world/environment" in a
    assert "/scene/slave/world/floor" not in a and "/scene/master/world/environment" not in a
    lay = art.layout(shared[1])
    np.testing.assert_array_equal(lay.qpos, [2, 3, 4])  # slave/yaw, slave/shoulder, slave/elbow


def test_frames_sent_block_by_block_equal_the_whole_trace(tmp_path: Path):
    """What a stream sending the scene during the run would do: blocks of 130 samples, their display indices."""
    import rerun as rr

    from teleop_mj.output.scene import display_indices

    signals = trace(1003)
    resolved = art.resolve(parts(), signals)
    rec = recording.new_stream("blocks")
    rec.set_sinks(rr.FileSink(str(tmp_path / "blocks.rrd")))
    art.send_static(rec, resolved)
    sent = sum(art.send_frames(rec, resolved, signals["t"], display_indices(min(k + 130, 1003), DT, RATE, start=k))
               for k in range(0, 1003, 130))
    rec.flush(timeout_sec=60)
    rec.disconnect()
    whole = read(write(tmp_path / "whole.rrd", signals, parts()))
    blocks = read(tmp_path / "blocks.rrd")
    assert sent == 51
    for ent in ("/scene/master/link2", "/scene/slave/lower", "/scene/slave/f_e", "/scene/slave/contact"):
        assert {k: v for k, v in blocks[ent].items() if k != "t"} == {k: v for k, v in whole[ent].items() if k != "t"}
        np.testing.assert_array_equal(blocks[ent]["t"], whole[ent]["t"])


def test_rerun_calls_do_not_grow_with_the_trace(tmp_path: Path):
    import rerun as rr

    class Counting:
        """A recording stream that counts the calls made on it."""

        def __init__(self, rec):
            self.rec, self.calls = rec, {}

        def __getattr__(self, name):
            target = getattr(self.rec, name)

            def call(*args, **kwargs):
                self.calls[name] = self.calls.get(name, 0) + 1
                return target(*args, **kwargs)
            return call

    counts = []
    for T in (501, 8001):
        rec = recording.new_stream("count")
        rec.set_sinks(rr.FileSink(str(tmp_path / f"{T}.rrd")))
        counting = Counting(rec)
        frames = art.send_articulated(counting, parts(), trace(T), rate=RATE)
        axes.send_axes(counting, trace(T))
        assert frames == (T - 1) // STRIDE + 1
        counts.append(counting.calls)
        rec.disconnect()
    assert counts[0] == counts[1], counts
    # one send_columns per moving body (2 + 3), arrow (2), contact (1), and per (T, d) series (6)
    assert counts[0]["send_columns"] == 5 + 2 + 1 + 6


def test_the_display_loop_allocates_nothing_per_sample():
    """Memory of frames(): its outputs, preallocated, and a constant; nothing that grows per sample beyond
    the outputs' own bytes (48 position + 64 quaternion per body, 24 site, 24 per contact slot, 8 count)."""
    part = parts()[1]
    lay = art.layout(part)
    q = trace(40001)["q_s"]
    peaks = {}
    for n in (200, 2000):
        idx = np.arange(n) * STRIDE
        tracemalloc.start()
        art.frames(part, q, idx, lay)
        peaks[n] = tracemalloc.get_traced_memory()[1]
        tracemalloc.stop()
    per_sample = (peaks[2000] - peaks[200]) / 1800
    outputs = lay.bodies.size * (24 + 32) + 24 + art.MAX_CONTACTS * 24 + 8 + q.shape[1] * 8  # + the gathered q
    assert per_sample <= outputs + 16, (per_sample, outputs)


def test_the_per_axis_series_are_the_traces(recorded):
    """A (T, d) signal is one entity of d scalars per row, named <signal>/<axis>; (T,) signals unchanged."""
    import rerun as rr

    rrd, signals = recorded
    ents = read(rrd)
    x_m = ents["/plots/position/x_m"]
    np.testing.assert_array_equal(np.array(x_m["Scalars:scalars"]), signals["x_m"])
    assert x_m["static"]["SeriesLines:names"] == ["x_m/x", "x_m/y"]
    assert ents["/plots/actuator/tau_m"]["static"]["SeriesLines:names"] == ["tau_m/j0", "tau_m/j1"]
    assert ents["/plots/force/f_e"]["static"]["SeriesLines:names"] == ["f_e/x", "f_e/y", "f_e/z"]
    np.testing.assert_array_equal(np.array(ents["/plots/energy/H_m"]["Scalars:scalars"])[:, 0], signals["H_m"])
    # the column sent equals the archetype's own multi-scalar form
    v = signals["f_e"][:5]
    (ref,) = list(rr.Scalars.columns(scalars=v.ravel()).partition([3] * 5))
    offsets = np.arange(6, dtype=np.int32) * 3
    got = rr.ComponentColumn(rr.Scalars.descriptor_scalars(), rr.components.ScalarBatch(v.ravel()), offsets=offsets)
    assert got.as_arrow_array().equals(ref.as_arrow_array())


def test_the_blueprint_has_a_panel_per_quantity(recorded):
    import rerun.chunk as rc

    rrd, _ = recorded
    reader = rc.RrdReader(str(rrd))
    views, queries = {}, []
    for store in reader.blueprints():
        for chunk in reader.stream(store=store).to_chunks():
            rb = chunk.to_record_batch()
            if "ViewBlueprint:display_name" in rb.schema.names:
                for name, origin in zip(rb.column("ViewBlueprint:display_name").to_pylist(),
                                        rb.column("ViewBlueprint:space_origin").to_pylist()):
                    views[name[0]] = origin[0]
            if "ViewContents:query" in rb.schema.names:
                queries += rb.column("ViewContents:query").to_pylist()
    assert views["x_m [m]"] == "plots/position/x_m" and views["f_h [N]"] == "plots/force/f_h"
    assert views["f_e [N]"] == "plots/force/f_e" and views["Energies [J]"] == "plots/energy"
    assert views["Scene 3D"] == "scene" and views["tau_m [N]"] == "plots/actuator/tau_m"
    # the (T,) x_wall_s keeps its panel, which leaves out the quantity with its own view; no empty panel
    assert views["Positions [m]"] == "plots/position" and "Actuator forces [N]" not in views
    assert ["+ $origin/**", "- $origin/x_m"] in queries, queries


@pytest.mark.parametrize("bad,match", [
    (dict(q=np.zeros((10, 3))), r"'master': joint trace of shape \(10, 3\), expected \(T, 2\)"),
    (dict(site="tip"), "no site 'tip'"),
    (dict(contact_geom="nope"), "no geom 'nope'"),
    (dict(offset=(0.0, 1.0)), r"offset \(0.0, 1.0\) is not a finite 3-vector"),
])
def test_a_part_that_does_not_fit_its_model_is_refused_before_anything_is_sent(bad, match, tmp_path: Path):
    import rerun as rr

    signals = trace(10)
    part = art.Part(**{"prefix": "master", "model": am.planar2(), "q": "q_m", "site": "ee", **bad})
    rec = recording.new_stream("bad")
    rec.set_sinks(rr.FileSink(str(tmp_path / "bad.rrd")))
    with pytest.raises(ValueError, match=match):
        art.send_articulated(rec, [part], signals, rate=RATE)
    with pytest.raises(ValueError, match="prefixes must be distinct"):
        art.send_articulated(rec, parts()[:1] * 2, signals, rate=RATE)
    rec.flush(timeout_sec=60)
    rec.disconnect()
    assert not [e for e in read(tmp_path / "bad.rrd") if e.startswith("/scene")]  # nothing half-sent


def test_geometry_in_the_body_frame():
    """The mesh's vertices as written in the MJCF, moved by the geom's pos; an infinite plane gets MuJoCo's
    rendered extent; hidden groups are left out."""
    slave = am.spatial3()
    (turret, wedge) = art.geoms(slave, slave.body("turret").id)
    assert wedge.shape.kind == "mesh" and wedge.triangles.shape == (4, 3)
    written = np.array([[0, 0, 0], [0.04, 0, 0], [0, 0.04, 0], [0, 0, 0.04]]) + [0, 0.05, 0]
    got = sorted(map(tuple, np.round(wedge.vertices, 6)))
    np.testing.assert_allclose(got, sorted(map(tuple, written)), atol=1e-8)  # mesh_vert is float32
    master = am.planar2()
    (floor,) = art.geoms(master, 0)
    assert floor.shape.kind == "plane" and floor.shape.size[:2] == (1.0, 1.0)  # max(stat.extent, 1)
    hidden = mujoco.MjModel.from_xml_string('<mujoco><worldbody><geom type="box" size=".1 .1 .1" group="3"/>'
                                            '<geom type="sphere" size=".1" rgba="1 0 0 0"/></worldbody></mujoco>')
    assert art.geoms(hidden, 0) == ()


def test_force_vectors_embed_the_task_axes():
    f = np.array([[1.0, 2.0], [3.0, 4.0]])
    np.testing.assert_array_equal(art.force_vectors(f, ("x", "z")), [[1, 0, 2], [3, 0, 4]])
    np.testing.assert_array_equal(art.force_vectors(np.array([5.0]), ("y",)), [[0, 5, 0]])
    for task in (("x",), ("x", "x"), ("x", "w")):
        with pytest.raises(ValueError, match="task axes"):
            art.force_vectors(f, task)


def test_the_camera_looks_across_the_parts():
    """Slave 0.6 m along +y of the master: the camera on the +x side, so +y (the slave) is on the right."""
    (px, py, pz), target = art.eye(parts())
    assert px - target[0] > 4 * abs(py - target[1]) and pz > target[2]
    right = np.cross(np.subtract(target, (px, py, pz)), (0.0, 0.0, 1.0))
    assert right[1] > 0
    (qx, qy, _), t1 = art.eye(parts()[:1])  # one part: from the front
    assert qy < t1[1] and abs(qx - t1[0]) < 1e-9


# --------------------------------------------------------------------------------------------------------
# Through the run command: two shipped devices, the run's own model


@pytest.fixture(scope="module")
def shipped_run(tmp_path_factory):
    """A 0.4 s free-motion run of the shipped phantom3 master driving the panda7 slave (the PID pulls the
    master's stylus along a 3-D line), written by ``run_experiment`` as ``teleop-mj run`` does."""
    import yaml

    from teleop_mj.cli.commands.run import run_experiment

    tmp = tmp_path_factory.mktemp("shipped")
    cfg = tmp / "phantom_panda.yaml"
    cfg.write_text(yaml.safe_dump(dict(
        name="phantom_panda", architecture={"type": "pp"}, sim={"duration": 0.4}, environment={"type": "none"},
        master={"model": "devices/phantom3.xml", "end_effector": "ee"},
        slave={"model": "devices/panda7.xml", "end_effector": "ee"},
        operator={"type": "pid", "kp": 200.0, "ki": 0.0, "kd": 4.0,
                  "reference": [{"type": "ramp", "amplitude": 0.04, "start": 0.0, "rise": 0.3},
                                {"type": "ramp", "amplitude": -0.03, "start": 0.0, "rise": 0.3},
                                {"type": "ramp", "amplitude": 0.02, "start": 0.0, "rise": 0.3}]})))
    result, out, _ = run_experiment(cfg, out=tmp / "run")
    return result, out


def test_a_run_of_shipped_devices_records_every_body_where_mujoco_puts_it(shipped_run):
    """Every body of both devices is in the run's recording, at MuJoCo's pose for the recorded q (fresh
    ``mj_forward`` on the model compiled again from the config), the master shifted by its offset; the
    arrows are the task forces; the file verifies."""
    from teleop_mj.core.task_space import build_model

    result, out = shipped_run
    rrd = out / "recording.rrd"
    assert rrd_verify(rrd).returncode == 0
    ents = read(rrd)
    model = build_model(result.experiment)
    sig = result.signals
    assert sig["q_m"].shape == (400, 3) and sig["q_s"].shape == (400, 7)
    offset = np.array(ents["/scene/master"]["static"]["Transform3D:translation"], dtype=float).ravel()
    assert offset[1] < -0.2 and offset[0] == offset[2] == 0.0  # beside the slave, not inside it
    assert np.ptp(sig["q_m"], axis=0).max() > 0.05  # the devices moved: the poses are not the rest pose
    jm = [j for j in range(model.njnt) if model.joint(j).name.startswith("master/")]
    js = [j for j in range(model.njnt) if model.joint(j).name.startswith("slave/")]
    for prefix, q, joints in (("master", sig["q_m"], jm), ("slave", sig["q_s"], js)):
        bodies = [b for b in range(model.nbody) if model.body(b).name.startswith(prefix + "/")
                  and model.body_weldid[b] != 0]
        assert len(bodies) == (3 if prefix == "master" else 8)  # turret, upper arm, forearm; link1..7, probe
        for b in bodies:
            ent = ents[f"/scene/{prefix}/{model.body(b).name[len(prefix) + 1:]}"]
            idx = np.rint(ent["t"] * 1e-9 / 1e-3).astype(int)
            assert idx.tolist() == list(range(0, 400, 20))  # 50 Hz of a 1 kHz run
            got = rows(ent["Transform3D:translation"])
            for row in range(0, idx.size, 5):
                data = mujoco.MjData(model)
                data.qpos[[model.jnt_qposadr[j] for j in joints]] = q[idx[row]]
                mujoco.mj_forward(model, data)
                np.testing.assert_allclose(got[row], data.xpos[b], atol=1e-6)
    # the arrows: f_h at the master's site, along the task's x, y, z, 5 mm per N
    arrows = ents["/scene/master/f_h"]
    idx = np.rint(arrows["t"] * 1e-9 / 1e-3).astype(int)
    np.testing.assert_allclose(rows(arrows["Arrows3D:vectors"]), sig["f_h"][idx] * art.FORCE_SCALE, atol=1e-6)
    assert np.abs(sig["f_h"][idx]).max() > 0.1
    assert "/scene/slave/f_e" in ents and "/scene/slave/contact" in ents  # free motion: an empty contact row
    assert all(len(v) == 0 for v in ents["/scene/slave/contact"]["Points3D:positions"])


def test_a_run_s_recording_has_one_panel_per_quantity_and_its_axes(shipped_run):
    """One multi-scalar entity per (T, d) signal with the task's axis names, the joint signals j0..; one
    view per quantity beside the scene; no per-axis entity of the old form."""
    import rerun.chunk as rc

    result, out = shipped_run
    rrd = out / "recording.rrd"
    ents = read(rrd)
    x_s = ents["/plots/position/x_s"]
    np.testing.assert_array_equal(np.array(x_s["Scalars:scalars"]), result.signals["x_s"])
    assert x_s["static"]["SeriesLines:names"] == ["x_s/x", "x_s/y", "x_s/z"]
    assert ents["/plots/actuator/tau_s"]["static"]["SeriesLines:names"] == [f"tau_s/j{i}" for i in range(7)]
    assert not [e for e in ents if e.startswith("/plots/") and e.count("/") > 3], "per-axis entities"
    reader = rc.RrdReader(str(rrd))
    views = {}
    for store in reader.blueprints():
        for chunk in reader.stream(store=store).to_chunks():
            rb = chunk.to_record_batch()
            if "ViewBlueprint:display_name" in rb.schema.names:
                for name, origin in zip(rb.column("ViewBlueprint:display_name").to_pylist(),
                                        rb.column("ViewBlueprint:space_origin").to_pylist()):
                    views[name[0]] = origin[0]
    vectors = [k for k, v in result.signals.items() if np.ndim(v) == 2]
    assert {"x_m", "x_s", "f_h", "f_e", "tau_m", "tau_s", "q_m", "q_s"} <= set(vectors)
    for name in vectors:
        assert f"plots/{recording.panel_of(name)}/{name}" in views.values(), name
    assert views["Scene 3D"] == "scene"


def test_streaming_an_mjcf_run_live_is_refused_before_any_work(tmp_path: Path):
    import yaml

    from teleop_mj.cli.commands.run import run_experiment
    from teleop_mj.errors import ConfigError

    cfg = tmp_path / "arms.yaml"
    cfg.write_text(yaml.safe_dump(dict(
        architecture={"type": "pp"}, sim={"duration": 0.1}, environment={"type": "none"},
        master={"model": "devices/phantom3.xml", "end_effector": "ee"},
        slave={"model": "devices/panda7.xml", "end_effector": "ee"},
        operator={"type": "force", "profile": {"type": "constant", "value": [0.0, 0.0, 0.0]}})))
    with pytest.raises(ConfigError, match=r"^recording\.connect: live streaming of MJCF devices"):
        run_experiment(cfg, out=tmp_path / "run", connect="9876")
    assert not (tmp_path / "run").exists()
