"""Rerun as its users expect: recording properties read back, one application id and one timeline across
the commands, and a real browser opening a recording through Rerun's web viewer.

The browser test needs Chromium (Debian's ``chromium`` package) and Playwright (``pip install -e
".[browser]"``); it skips cleanly without them. Playwright's own browser download is not used.
"""
from __future__ import annotations

import json
import os
import shutil
import signal
import socket
import subprocess
import time
import warnings
from pathlib import Path
from urllib.parse import quote, urlsplit

import numpy as np
import pytest

from teleop_mj import config
from teleop_mj.cli import main
from teleop_mj.output.recording import APPLICATION_ID, TIMELINE
from conftest import CONFIGS, rerun_cli
from test_live import grpc_server  # noqa: F401 - the fixture: a headless gRPC server that saves what it gets

FIG3 = CONFIGS / "fig03_four_channel_contact_sine.yaml"
#: The blueprint of a fig03 run (recording.blueprint(), with the 3D scene): view name -> view class.
FIG3_VIEWS = {"Positions [m]": "TimeSeries", "Velocities [m/s]": "TimeSeries", "Forces f_h, f_e [N]": "TimeSeries",
              "Actuator forces [N]": "TimeSeries", "Scene 3D": "3D", "Metrics": "TextDocument",
              "Config": "TextDocument"}


def read_recording(path: Path, *, store: str = "recording") -> dict:
    """What a viewer reads of a file: application id, recording name, properties, index columns, views.

    Returns ``{"application_id", "name", "properties": {property: {key: value}}, "indexes": set,
    "views": {display name: class}}`` (``views`` from the blueprint store, if any).
    """
    import rerun.chunk as rc

    reader = rc.RrdReader(str(path))
    (entry,) = reader.recordings() if store == "recording" else reader.blueprints()
    out = {"application_id": entry.application_id, "name": None, "properties": {}, "indexes": set(), "views": {}}
    for chunk in reader.stream(store=entry).to_chunks():
        rb = chunk.to_record_batch()
        if not chunk.entity_path.startswith("/__properties"):  # data: its index columns are timelines
            out["indexes"] |= {n for n in rb.schema.names if ":" not in n and n != "rerun.controls.RowId"}
            continue
        fields = {n: rb.column(n).to_pylist()[-1] for n in rb.schema.names if n != "rerun.controls.RowId"}
        if chunk.entity_path == "/__properties" and "RecordingInfo:name" in fields:
            out["name"] = fields["RecordingInfo:name"][0]
        elif chunk.entity_path.startswith("/__properties/"):
            prop = chunk.entity_path.split("/")[2]
            out["properties"].setdefault(prop, {}).update({k: v[0] for k, v in fields.items()})
    blueprints = reader.blueprints()
    if blueprints:
        for chunk in reader.stream(store=blueprints[0]).to_chunks():
            rb = chunk.to_record_batch()
            if "ViewBlueprint:display_name" in rb.schema.names:
                out["views"][rb.column("ViewBlueprint:display_name").to_pylist()[-1][0]] = (
                    rb.column("ViewBlueprint:class_identifier").to_pylist()[-1][0])
    return out


def _scalar_metrics(metrics: dict) -> dict:
    return {k: v for k, v in metrics.items() if v is not None and not isinstance(v, (dict, list))}


# ---------------------------------------------------------------------------------------------------
# Recording properties, application id, timeline


def test_a_run_recording_carries_its_name_config_and_metrics(tmp_path: Path):
    out = tmp_path / "run"
    # 2 s of fig03: the slave reaches the wall (contact_force_rmse is a number, not None)
    assert main(["run", str(FIG3), "--set", "sim.duration=2", "--out", str(out), "--quiet"]) == 0
    rec = read_recording(out / "recording.rrd")
    exp = config.load(FIG3, ["sim.duration=2"])
    assert rec["application_id"] == APPLICATION_ID == "teleop-mj"
    assert rec["name"] == exp.name == "fig03_four_channel_contact_sine"
    assert rec["indexes"] == {TIMELINE} == {"sim_time"}
    cfg = rec["properties"]["config"]
    assert cfg == {"name": exp.name, "command": "run", "architecture": "four_channel", "dt": exp.sim.dt,
                   "duration": 2.0, "delay_ms": exp.channel.delays[0], "delay_sm": exp.channel.delays[1],
                   "environment": "wall"}
    # the metrics property and metrics.json are two writes of the same numbers: equal, to the bit
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["contact_force_rmse"] is not None and metrics["contact_samples"] > 0
    assert rec["properties"]["metrics"] == _scalar_metrics(metrics)
    assert rec["views"] == FIG3_VIEWS


def test_a_metric_that_is_none_is_left_out_not_invented(tmp_path: Path):
    out = tmp_path / "free"
    assert main(["run", str(FIG3), "--set", "sim.duration=0.3", "--out", str(out), "--quiet"]) == 0
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["contact_force_rmse"] is None  # no contact in 0.3 s
    props = read_recording(out / "recording.rrd")["properties"]["metrics"]
    assert "contact_force_rmse" not in props and props["contact_samples"] == 0 and props["steps"] == 300


def test_estimate_shares_the_application_id_and_the_timeline(tmp_path: Path):
    run = tmp_path / "run"
    assert main(["run", str(FIG3), "--set", "sim.duration=1", "--out", str(run), "--no-rrd", "--quiet"]) == 0
    out = tmp_path / "est"
    assert main(["estimate", str(run / "trace.npz"), "--out", str(out)]) == 0
    rec = read_recording(out / "estimation.rrd")
    assert rec["application_id"] == APPLICATION_ID and rec["indexes"] == {TIMELINE}
    assert rec["name"] == "estimate trace"
    import rerun.chunk as rc

    (entry,) = rc.RrdReader(str(out / "estimation.rrd")).recordings()
    assert entry.recording_id.startswith("estimate_trace-")  # unique per write, no blanks
    report = json.loads((out / "estimation.json").read_text())
    assert rec["properties"]["config"] == {
        "name": "estimate trace", "command": "estimate", "input": str(run / "trace.npz"), "position": "x_m",
        "samples": report["samples"], "dt": report["dt"], "q": 1000.0, "r": 1.0, "p0": 0.1, "cutoff_hz": 5.0}
    want = {"spectral_radius": report["steady_state"]["spectral_radius"],
            **{f"{n}_{s}_rmse": v for n, by in report["rmse"].items() for s, v in by.items()}}
    assert rec["properties"]["metrics"] == want and "kf_velocity_rmse" in want
    # the log's time on the shared timeline: the last sample at the trace's last time [ns]
    last = max(max(c.to_record_batch().column(TIMELINE).cast("int64").to_pylist())
               for c in rc.RrdReader(str(out / "estimation.rrd")).stream().to_chunks()
               if not c.is_static and TIMELINE in c.to_record_batch().schema.names)
    t = np.load(run / "trace.npz")["t"]
    assert last == round(float(t[-1]) * 1e9)


def test_a_sweep_point_recording_names_its_point(tmp_path: Path):
    from teleop_mj.apps.sweep.point import evaluate, recording_name

    base = config.apply_overrides(config.loading._resolve_extends(FIG3), config.parse_overrides(["sim.duration=0.2"]))
    point = (("channel.delay", 3),)
    res = evaluate(base, point, name="sweep_fig03", rrd_dir=str(tmp_path))
    assert res["error"] == ""
    rec = read_recording(tmp_path / recording_name(point))
    assert rec["application_id"] == APPLICATION_ID and rec["indexes"] == {TIMELINE}
    assert rec["properties"]["config"]["command"] == "sweep"
    assert rec["properties"]["config"]["channel.delay"] == 3 == rec["properties"]["config"]["delay_ms"]
    assert rec["properties"]["metrics"]["steps"] == 200


def test_a_live_stream_sends_the_properties_too(grpc_server, tmp_path: Path):
    port, saved, _ = grpc_server
    out = tmp_path / "run"
    assert main(["run", str(FIG3), "--set", "sim.duration=0.5", "--out", str(out), "--quiet",
                 "--connect", str(port)]) == 0
    metrics = json.loads((out / "metrics.json").read_text())
    deadline = time.monotonic() + 30
    rec = {}
    while time.monotonic() < deadline:  # the server writes as it receives
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")  # a file still being written has no footer yet
                rec = read_recording(saved) if saved.exists() else {}
        except (RuntimeError, ValueError):  # caught mid-write: read again
            rec = {}
        if rec.get("properties", {}).get("metrics"):
            break
        time.sleep(0.3)
    assert rec["application_id"] == APPLICATION_ID and rec["name"] == "fig03_four_channel_contact_sine"
    assert rec["properties"]["config"]["command"] == "run"
    assert rec["properties"]["metrics"] == _scalar_metrics(metrics)


# ---------------------------------------------------------------------------------------------------
# A real browser: Rerun's web viewer in headless Chromium

CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")
#: Flags for a headless Chromium that reaches nothing but this machine (no DNS beyond loopback).
CHROMIUM_ARGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-background-networking",
                 "--disable-component-update", "--host-resolver-rules=MAP * ~NOTFOUND, EXCLUDE 127.0.0.1"]
#: Requests the viewer makes to the internet, answered here with an empty 204 (nothing leaves the
#: machine): usage analytics and the new-version check. Fonts are refused as if offline (the only error
#: the page may log).
_STUBBED_HOSTS = ("tel.rerun.io", "api.github.com", "app.rerun.io")
_FONT_HOSTS = ("fonts.googleapis.com", "fonts.gstatic.com")


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _listening(port: int, proc: subprocess.Popen, seconds: float) -> bool:
    deadline = time.monotonic() + seconds
    while time.monotonic() < deadline and proc.poll() is None:
        try:
            socket.create_connection(("127.0.0.1", port), timeout=0.2).close()
            return True
        except OSError:
            time.sleep(0.1)
    return False


def _stop(proc: subprocess.Popen) -> None:
    """Stop the server's process group (the ``rerun`` wrapper and the binary it starts)."""
    for sig in (signal.SIGTERM, signal.SIGKILL):
        try:
            os.killpg(proc.pid, sig)
        except ProcessLookupError:
            break
        try:
            proc.wait(timeout=5)
            break
        except subprocess.TimeoutExpired:
            continue


@pytest.fixture(params=["file", "connect"])
def served(request, tmp_path: Path):
    """A 1 s fig03 recording served by Rerun's web viewer, the two ways docs/viewer.md gives:
    ``rerun --web-viewer FILE`` (file), or ``rerun --serve-web`` then ``teleop-mj run --connect`` (connect).

    Yields (gRPC port, web port, the run's recording.rrd)."""
    if CHROMIUM is None:
        pytest.skip("no chromium here (Debian: apt-get install chromium)")
    pytest.importorskip("playwright.sync_api", reason="playwright is not installed (pip install -e '.[browser]')")
    exe = rerun_cli()
    if exe is None:
        pytest.skip("the rerun CLI is not installed")
    out = tmp_path / "run"
    grpc, web = _free_port(), _free_port()
    ports = ["--bind", "127.0.0.1", "--port", str(grpc), "--web-viewer-port", str(web)]
    if request.param == "file":
        assert main(["run", str(FIG3), "--set", "sim.duration=1", "--out", str(out), "--quiet"]) == 0
        cmd = [exe, "--web-viewer", *ports, str(out / "recording.rrd")]
    else:
        cmd = [exe, "--serve-web", *ports]
    log = open(tmp_path / "server.log", "w")
    # BROWSER=true: --web-viewer would also try to open a local browser; there is none to open here
    proc = subprocess.Popen(cmd, stdout=log, stderr=subprocess.STDOUT, start_new_session=True,
                            env={**os.environ, "BROWSER": "true"})
    try:
        if not (_listening(grpc, proc, 30) and _listening(web, proc, 30)):
            pytest.fail(f"{' '.join(cmd)} did not listen: {(tmp_path / 'server.log').read_text()[-500:]}")
        if request.param == "connect":
            assert main(["run", str(FIG3), "--set", "sim.duration=1", "--out", str(out), "--quiet",
                         "--connect", str(grpc)]) == 0
        yield grpc, web, out / "recording.rrd"
    finally:
        _stop(proc)
        log.close()


@pytest.mark.slow
@pytest.mark.browser
def test_a_recording_opens_in_the_web_viewer_in_headless_chromium(served, tmp_path: Path):
    from playwright.sync_api import sync_playwright

    grpc, web, rrd = served
    stored = read_recording(rrd)
    assert stored["views"] == FIG3_VIEWS

    errors, stubbed, refused = [], [], []
    url = f"http://127.0.0.1:{web}/?url={quote(f'rerun+http://127.0.0.1:{grpc}/proxy', safe='')}&hide_welcome_screen"

    def outside(u: str) -> bool:
        return urlsplit(u).hostname not in ("127.0.0.1", "localhost")

    def answer(route) -> None:
        host = urlsplit(route.request.url).hostname
        if host in _FONT_HOSTS:
            refused.append(route.request.url)
            route.abort("namenotresolved")
        else:
            stubbed.append(route.request.url)
            route.fulfill(status=204, body="")

    with sync_playwright() as pw:
        browser = pw.chromium.launch(executable_path=CHROMIUM, args=CHROMIUM_ARGS)
        try:
            page = browser.new_page(viewport={"width": 1400, "height": 900})
            page.on("console", lambda m: errors.append((m.text, m.location.get("url", ""))) if m.type == "error" else None)
            page.on("pageerror", lambda e: errors.append((f"page error: {e}", "")))
            page.route(outside, answer)
            page.goto(url, wait_until="load", timeout=120_000)
            # the app started: the wasm loaded, the canvas replaced the loading text
            page.wait_for_function("() => window._handle !== undefined", timeout=180_000)
            assert page.title() == "Rerun Viewer"
            assert page.locator("#the_canvas_id").is_visible()
            # the recording arrived and its stored blueprint is the active one
            blueprint = None
            deadline = time.monotonic() + 120
            while time.monotonic() < deadline:
                blueprint = page.evaluate("() => { try { return Array.from(window._handle.save_blueprint()) }"
                                          " catch (e) { return null } }")
                if blueprint:
                    (tmp_path / "active.rbl").write_bytes(bytes(blueprint))
                    if read_recording(tmp_path / "active.rbl", store="blueprint")["views"] == FIG3_VIEWS:
                        break
                time.sleep(1.0)
            assert blueprint, "the viewer never had an active recording"
            active = read_recording(tmp_path / "active.rbl", store="blueprint")
            assert active["views"] == stored["views"]
            # ... and the recording it holds has the properties its recording panel shows
            (tmp_path / "held.rrd").write_bytes(bytes(page.evaluate("() => Array.from(window._handle.save_recording())")))
            held = read_recording(tmp_path / "held.rrd")
            assert held["name"] == stored["name"] and held["properties"] == stored["properties"]
            time.sleep(2.0)  # a few frames with the data drawn
            page.screenshot(path=str(tmp_path / "viewer.png"))
            assert not page.evaluate("() => window._handle.has_panicked()")
        finally:
            browser.close()
    assert (tmp_path / "viewer.png").stat().st_size > 50_000  # a drawn page, not a blank one
    assert all(urlsplit(u).hostname in _STUBBED_HOSTS for u in stubbed), stubbed
    # every console error is an offline font fetch (its location is the refused font URL)
    unexpected = [(text, where) for text, where in errors if not (where in refused and "Failed to load" in text)]
    assert not unexpected, unexpected
