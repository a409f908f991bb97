"""Live streaming: the loop's block hook, and a run streamed to a Rerun gRPC server on loopback."""
from __future__ import annotations

import json
import os
import signal
import socket
import subprocess
import time
import warnings
from pathlib import Path

import numpy as np
import pytest

from teleop_mj.cli import main
from teleop_mj.output.recording import has_display, normalise_address
from teleop_mj.core.loop import BASE_SIGNALS, Simulation
from conftest import CONFIGS, experiment, rerun_cli

FIG3 = CONFIGS / "fig03_four_channel_contact_sine.yaml"


class Blocks:
    """A hook that records what it was given (copies of the new rows)."""

    def __init__(self) -> None:
        self.calls: list[tuple[int, int]] = []
        self.rows: list[np.ndarray] = []

    def __call__(self, k0: int, k1: int, rows: np.ndarray) -> None:
        self.calls.append((k0, k1))
        assert rows.shape[1] == 8 and rows.dtype == np.float64  # the run's (steps, 8) trace
        self.rows.extend(np.array(rows[k0:k1]))  # copied now: what the hook saw at the call


def test_the_hook_sees_every_sample_once_in_blocks_and_changes_nothing():
    exp = experiment(sim={"duration": 1.05})
    plain = Simulation(exp).run()
    hook = Blocks()
    hooked = Simulation(exp).run(on_block=hook, block_steps=200)
    assert hook.calls == [(k, min(k + 200, 1050)) for k in range(0, 1050, 200)]  # last block partial
    table = np.array(hook.rows)
    for j, name in enumerate(BASE_SIGNALS):
        np.testing.assert_array_equal(table[:, j], plain.signals[name])
    for name, values in plain.signals.items():
        np.testing.assert_array_equal(hooked.signals[name], values)
    assert hooked.metrics["contact_force_rmse"] == plain.metrics["contact_force_rmse"]


def test_the_hook_gets_the_block_cut_short_by_a_divergence():
    exp = experiment(architecture={"type": "four_channel", "gamma": 1.0})  # diverges (see test_cli)
    hook = Blocks()
    result = Simulation(exp).run(on_block=hook, block_steps=64)
    n = result.metrics["steps"]
    assert not result.stable and n < exp.sim.steps
    assert hook.calls[-1][1] == n and hook.calls[0][0] == 0
    assert all(a[1] == b[0] for a, b in zip(hook.calls, hook.calls[1:]))  # contiguous, no gap, no repeat
    assert len(hook.rows) == n


def test_a_hook_needs_a_block_size():
    with pytest.raises(ValueError, match="block_steps"):
        Simulation(experiment(sim={"duration": 0.01})).run(on_block=Blocks())


@pytest.mark.parametrize("given,url", [
    ("9876", "rerun+http://127.0.0.1:9876/proxy"),
    ("localhost:9000", "rerun+http://localhost:9000/proxy"),
    ("rerun+http://10.0.0.2:9877/proxy", "rerun+http://10.0.0.2:9877/proxy"),
])
def test_addresses(given, url):
    assert normalise_address(given) == url


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_connect_to_nothing_exits_2_with_one_line_and_writes_nothing(tmp_path: Path, capsys):
    out = tmp_path / "never"
    port = _free_port()
    assert main(["run", str(FIG3), "--set", "sim.duration=0.5", "--out", str(out), "--connect", str(port)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and f"127.0.0.1:{port}" in err[0] and "no Rerun viewer" in err[0]
    assert not out.exists()
    assert main(["run", str(FIG3), "--out", str(out), "--connect", "ftp://x:1"]) == 2


@pytest.mark.skipif(has_display(), reason="a display is present: --spawn would open a real viewer")
def test_spawn_without_a_display_exits_2(tmp_path: Path, capsys):
    assert main(["run", str(FIG3), "--set", "sim.duration=0.5", "--out", str(tmp_path / "x"), "--spawn"]) == 2
    assert "--spawn: no display" in capsys.readouterr().err


@pytest.fixture
def grpc_server(tmp_path: Path):
    """``rerun --port P --bind 127.0.0.1 --save FILE``: a headless gRPC server that saves what it receives."""
    exe = rerun_cli()
    if exe is None:
        pytest.skip("the rerun CLI is not installed")
    port = _free_port()
    saved = tmp_path / "received.rrd"
    log = open(tmp_path / "server.log", "w")
    # In its own session: the ``rerun`` entry point is a wrapper that starts the real binary as a child,
    # so the whole process group (this fixture's, id = proc.pid) is stopped at the end.
    proc = subprocess.Popen([exe, "--port", str(port), "--bind", "127.0.0.1", "--save", str(saved)],
                            stdout=log, stderr=subprocess.STDOUT, start_new_session=True)
    deadline = time.monotonic() + 20
    while time.monotonic() < deadline:
        if proc.poll() is not None:
            pytest.skip(f"rerun gRPC server did not start (exit {proc.returncode}): "
                        f"{(tmp_path / 'server.log').read_text()[-300:]}")
        try:
            socket.create_connection(("127.0.0.1", port), timeout=0.2).close()
            break
        except OSError:
            time.sleep(0.1)
    else:
        _stop(proc)
        pytest.skip("rerun gRPC server did not listen within 20 s")
    try:
        yield port, saved, proc
    finally:
        _stop(proc)
        log.close()


def _stop(proc: subprocess.Popen) -> None:
    """Stop the server's process group (the wrapper and the binary it started): TERM, then KILL leftovers."""
    try:
        os.killpg(proc.pid, signal.SIGTERM)
    except ProcessLookupError:
        return
    try:
        proc.wait(timeout=5)
    except subprocess.TimeoutExpired:
        pass
    time.sleep(0.3)
    try:
        os.killpg(proc.pid, signal.SIGKILL)  # whatever of the group is still there
    except ProcessLookupError:
        pass
    proc.wait(timeout=5)


def _received(saved: Path, deadline_s: float = 10.0) -> dict[str, dict]:
    """entity -> {"t": [...], "v": [...]} of the scalars and transforms the server saved."""
    import rerun.chunk as rc

    out: dict[str, dict] = {}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # a file still being written has no footer yet
        for chunk in rc.RrdReader(str(saved)).stream().to_chunks():
            rb = chunk.to_record_batch()
            ent = out.setdefault(chunk.entity_path, {"t": [], "v": [], "static": {}})
            if chunk.is_static:
                ent["static"].update({n: rb.column(n).to_pylist()[0] for n in rb.schema.names if ":" in n})
                continue
            col = next((n for n in ("Scalars:scalars", "Transform3D:translation") if n in rb.schema.names), None)
            if col is not None:
                ent["t"] += rb.column("sim_time").cast("int64").to_pylist()
                ent["v"] += [v[0] for v in rb.column(col).to_pylist()]
    return out


def test_a_run_streams_live_to_a_grpc_server(grpc_server, tmp_path: Path, capsys):
    port, saved, proc = grpc_server
    out = tmp_path / "run"
    assert main(["run", str(FIG3), "--set", "sim.duration=2", "--set", "recording.stream_block=0.25",
                 "--out", str(out), "--connect", f"rerun+http://127.0.0.1:{port}/proxy"]) == 0
    assert "wrote" in capsys.readouterr().out
    trace = np.load(out / "trace.npz")
    deadline = time.monotonic() + 30
    got: dict = {}
    while time.monotonic() < deadline:  # the server writes as it receives
        try:
            got = _received(saved) if saved.exists() else {}
        except RuntimeError:  # caught the file mid-write: its last frame is cut; read again
            got = {}
        if len(got.get("/plots/position/x_m", {}).get("t", [])) >= 2000 and "/metrics" in got:
            break
        time.sleep(0.3)
    for sig in ("x_m", "x_s", "f_h", "f_e", "x_ref"):
        ent = got[f"/plots/{'position' if sig.startswith('x') else 'force'}/{sig}"]
        order = np.argsort(ent["t"])
        np.testing.assert_array_equal(np.asarray(ent["v"])[order], trace[sig])  # all 2000 samples, once
    slave = got["/scene/slave"]
    assert len(slave["t"]) == 100  # 2 s at 50 Hz, streamed block by block
    assert json.loads(got["/metrics"]["static"]["TextDocument:text"][0])["steps"] == 2000  # sent at the end
    assert (out / "recording.rrd").is_file()  # the file is written as usual


def test_blocks_reach_the_server_while_the_run_is_still_going(grpc_server):
    from teleop_mj import config
    from teleop_mj.output.recording import LiveStream

    port, saved, _ = grpc_server
    exp = config.load(FIG3, ["sim.duration=1", "recording.stream_block=0.1"])
    sim = Simulation(exp)
    live = LiveStream(str(port), experiment=exp, x_ref=sim.operator.x_ref)
    assert live.block_steps == 100
    mid_run: dict[str, int] = {}

    def hook(k0: int, k1: int, rows: list) -> None:
        live(k0, k1, rows)
        if k1 == 500:  # halfway: blocks must already be at the server while the loop is paused here
            live.flush()
            # The server saves what it receives with its own buffering, and on 2 loaded cores that can
            # lag by seconds: wait generously, and ask only that data of this run arrived mid-run.
            deadline = time.monotonic() + 30
            n = 0
            while time.monotonic() < deadline:
                try:
                    n = len(_received(saved).get("/plots/position/x_m", {}).get("t", [])) if saved.exists() else 0
                except RuntimeError:  # the server is writing the file: its last frame may be cut
                    n = 0
                if n >= 500:
                    break
                time.sleep(0.2)
            mid_run["x_m"] = n

    result = sim.run(on_block=hook, block_steps=live.block_steps)
    live.close()
    assert 100 <= mid_run["x_m"] <= 500 and result.metrics["steps"] == 1000  # at least the first block
    assert live.blocks == 10 and live.frames == 50  # 1 s at 50 Hz
