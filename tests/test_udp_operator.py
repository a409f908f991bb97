"""operator.type: udp on loopback: the packets, a live session with the example client, the late and the
silent device.

The client (``teleop-mj device``) runs as a subprocess on 127.0.0.1 and the simulator binds an ephemeral
port (``operator.bind: 127.0.0.1:0``). What the client logged (what it sent, which seq each reply says
sample k used) is the independent side: the forces it sent, replayed offline through the plain force
operator, must give the live trace bit for bit.
"""
from __future__ import annotations

import json
import os
import socket
import struct
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from teleop_mj.cli import main
from teleop_mj.core import operator
from teleop_mj.core.loop import Simulation
from teleop_mj.core.realtime import run_realtime
from teleop_mj.errors import LiveError
from teleop_mj.io import device_packets as dp
from teleop_mj.io.device_link import DeviceLink
from conftest import ROOT, experiment


# -- packets ----------------------------------------------------------------------------------------------

def test_the_uplink_layout_byte_by_byte():
    data = dp.encode_uplink(7, 0.25, -3.5, 1.25, mode="state")
    manual = (b"TMJU" + (1).to_bytes(2, "little") + (2).to_bytes(2, "little") + (7).to_bytes(8, "little")
              + struct.pack("<d", 0.25) + struct.pack("<d", -3.5) + struct.pack("<d", 1.25))
    assert data == manual and len(data) == dp.UPLINK.size == 40
    p = dp.decode_uplink(data, mode="state", after=6)
    assert (p.mode, p.seq, p.t_dev, p.a, p.b) == ("state", 7, 0.25, -3.5, 1.25)


def test_the_downlink_layout_byte_by_byte_and_its_round_trip():
    values = (0.5, 12.0, -7.25, 0.125, -0.0625)
    data = dp.encode_downlink(41, -1, *values, flags=dp.HELD | dp.END)
    manual = (b"TMJS" + (1).to_bytes(2, "little") + (5).to_bytes(2, "little") + (41).to_bytes(8, "little")
              + (-1).to_bytes(8, "little", signed=True) + b"".join(struct.pack("<d", v) for v in values))
    assert data == manual and len(data) == dp.DOWNLINK.size == 64
    d = dp.decode_downlink(data)
    assert (d.flags, d.k, d.ack, d.t, d.tau_m, d.f_h, d.x_m, d.v_m) == (5, 41, -1, *values)


def _with(data: bytes, offset: int, raw: bytes) -> bytes:
    return data[:offset] + raw + data[offset + len(raw):]


@pytest.mark.parametrize("make, reason", [
    (lambda d: d[:-1], "size"),
    (lambda d: d + b"\0", "size"),
    (lambda d: _with(d, 0, b"TMJX"), "magic"),
    (lambda d: _with(d, 4, (2).to_bytes(2, "little")), "version"),
    (lambda d: _with(d, 6, (2).to_bytes(2, "little")), "mode"),  # a state packet to a force simulator
    (lambda d: _with(d, 6, (9).to_bytes(2, "little")), "mode"),
    (lambda d: _with(d, 24, struct.pack("<d", float("nan"))), "nonfinite"),
    (lambda d: _with(d, 32, struct.pack("<d", float("inf"))), "nonfinite"),
])
def test_malformed_uplinks_are_refused_with_their_reason(make, reason):
    good = dp.encode_uplink(3, 0.0, 1.0, mode="force")
    dp.decode_uplink(good, mode="force")
    with pytest.raises(dp.PacketError) as info:
        dp.decode_uplink(make(good), mode="force")
    assert info.value.reason == reason


def test_a_packet_not_newer_than_the_last_accepted_is_stale():
    data = dp.encode_uplink(10, 0.0, 1.0)
    assert dp.decode_uplink(data, after=9).seq == 10  # the boundary: one newer is fresh
    for after in (10, 11):
        with pytest.raises(dp.PacketError) as info:
            dp.decode_uplink(data, after=after)
        assert info.value.reason == "stale"


# -- the live session -------------------------------------------------------------------------------------

def _env() -> dict:
    env = dict(os.environ)
    env["PYTHONPATH"] = str(ROOT) + os.pathsep + env.get("PYTHONPATH", "")
    return env


def _client(port: int, trajectory: Path, log: Path, *args: str) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-m", "teleop_mj.cli", "device", str(trajectory), "--to",
                             f"127.0.0.1:{port}", "--log", str(log), "--quiet", *args], env=_env(),
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def _force_csv(path: Path, seconds: float) -> Path:
    t = np.arange(0.0, seconds, 1e-3)
    f = 3.0 * np.sin(2 * np.pi * 1.0 * t) + 1.0 * np.sin(2 * np.pi * 3.1 * t)  # zero mean: the master stays near 0
    np.savetxt(path, np.c_[t, f], delimiter=",", header="t,f", comments="", fmt="%.17g")
    return path


def _live(tmp_path: Path, duration: float, *client_args: str, mode: str = "force", timeout: float = 2000.0,
          trajectory: Path | None = None, architecture: str = "pp"):
    """A paced run of ``duration`` s driven by the example client; (result, link, client log, experiment).
    Position-position by default: it is stable with an open-loop force operator (the four-channel
    architecture relies on the hand's damping, which a force source does not have, and diverges)."""
    exp = experiment(sim={"duration": duration, "realtime": True}, architecture={"type": architecture},
                     operator={"type": "udp", "mode": mode, "bind": "127.0.0.1:0", "timeout": timeout,
                               "start_timeout": 60.0})
    sim = Simulation(exp)
    link = DeviceLink(exp.operator, steps=sim.steps, dt=sim.dt)
    log = tmp_path / "client.npz"
    trajectory = trajectory or _force_csv(tmp_path / "f.csv", duration + 1.0)
    proc = _client(link.address[1], trajectory, log, *client_args)
    try:
        result = run_realtime(sim, exchange=link)
        out, err = proc.communicate(timeout=60)
    finally:
        link.close()
        if proc.poll() is None:
            proc.kill()
            proc.communicate(timeout=30)  # reaped, its pipes closed
    assert proc.returncode == 0, err
    return result, link, np.load(log), exp


@pytest.mark.parametrize("duration", [1.0, pytest.param(5.0, marks=pytest.mark.slow)])  # 5 s: with --full (CI)
def test_a_live_force_session_is_the_offline_run_of_the_forces_the_client_sent(tmp_path, duration):
    # a 60 ms pause of the device at 0.5 s: held samples, within operator.timeout (2 s: a loaded machine's
    # stalls must not stop this run)
    r, link, log, exp = _live(tmp_path, duration, "--pause-at", "0.5", "--pause-for", "0.06")
    steps, dt = exp.sim.steps, exp.sim.dt
    assert r.reason == "completed" and r.metrics["steps"] == steps and not r.metrics["safe_stop"]
    # the client's view: a reply per sample, then END with zero forces
    k, ack, flags = log["recv_k"], log["recv_ack"], log["recv_flags"]
    assert bool(log["ended"]) and flags[-1] & dp.END and not flags[-1] & dp.STOP
    assert log["recv_tau_m"][-1] == 0.0 and log["recv_f_h"][-1] == 0.0
    k, ack, flags = k[:-1], ack[:-1], flags[:-1]
    # loopback rarely drops a datagram, but a client stalled for longer than its receive buffer lasts (a
    # loaded CI machine) may: the replies are compared where they came, and nearly all must come
    assert np.all(np.diff(k) > 0) and k[-1] <= steps - 1 and len(k) >= 0.9 * steps
    seq = link.seq[:steps]  # the seq each sample used, as the simulator recorded it
    assert np.array_equal(ack, seq[k])  # and as its replies told the device
    # the forces the simulator used are the client's, sample by sample
    sent = dict(zip(log["sent_seq"].tolist(), log["sent_a"].tolist()))
    f_client = np.array([sent[s] for s in seq.tolist()])
    assert np.array_equal(r.signals["f_h"], f_client)
    assert np.all(np.diff(seq) >= 0)  # never an older packet after a newer one
    # replayed offline through the plain force operator: the same run, bit for bit
    offline = Simulation(experiment(sim={"duration": duration}, operator={"type": "force"},
                                    architecture={"type": "pp"}))
    offline.operator = operator.Operator(operator.profile_force, np.zeros(1), 1, f_client.copy()[None], None)
    ref = offline.run()
    for name in ("x_m", "x_s", "v_m", "v_s", "f_h", "f_e", "tau_m", "tau_s"):
        assert np.array_equal(r.signals[name], ref.signals[name]), name
    # what the device was told to render is the trace's tau_m (and f_h, x_m, v_m), bit for bit
    for name in ("tau_m", "f_h", "x_m", "v_m"):
        assert np.array_equal(log[f"recv_{name}"][:-1], r.signals[name][k]), name
    # held samples: counted, flagged in the trace and in the replies, and exactly where no newer seq came
    held = np.r_[False, seq[1:] == seq[:-1]]
    assert np.array_equal(r.signals["device_held"].astype(bool), held)
    assert np.array_equal((flags & dp.HELD).astype(bool), held[k])
    assert r.metrics["held_samples"] == int(held.sum())
    assert r.metrics["held_samples"] >= 50  # the 60 ms pause, whatever the jitter around it
    assert r.metrics["max_silence_ms"] >= 50.0
    assert r.metrics["packets_rejected"] == 0
    assert r.metrics["packets_received"] >= len(np.unique(seq))
    # the pacing metrics are present and agree with the per-sample lateness
    lat = r.signals["rt_lateness"]
    assert r.metrics["deadline_misses"] == int(np.count_nonzero(lat > dt))
    assert r.metrics["max_lateness_ms"] == lat.max() * 1e3
    assert r.timing["loop_s"] >= (steps - 1) * dt + lat[-1]


def test_a_live_state_session_drives_the_master_through_the_virtual_coupling(tmp_path):
    t = np.arange(0.0, 2.0, 1e-3)
    x = 0.05 * np.sin(2 * np.pi * 1.0 * t)
    trajectory = tmp_path / "x.csv"
    np.savetxt(trajectory, np.c_[t, x], delimiter=",", header="t,x", comments="", fmt="%.17g")
    r, link, log, exp = _live(tmp_path, 0.6, "--mode", "state", mode="state", trajectory=trajectory,
                              architecture="four_channel")
    s = r.signals
    K, B = exp.operator.stiffness, exp.operator.damping
    # f_h is the coupling's force on the master, from the device state the sample held (closed form)
    assert np.array_equal(s["f_h"], K * (s["x_dev"] - s["x_m"]) + B * (s["v_dev"] - s["v_m"]))
    # the device state is what the client sent (x by interpolation of the file, v by central differences)
    sent = dict(zip(log["sent_seq"].tolist(), zip(log["sent_a"].tolist(), log["sent_b"].tolist())))
    used = np.array([sent[a] for a in link.seq[:exp.sim.steps].tolist()])  # the seq each sample used
    k = log["recv_k"][:-1]
    assert np.array_equal(log["recv_ack"][:-1], link.seq[k])  # as the replies that came told the device
    assert np.array_equal(s["x_dev"], used[:, 0]) and np.array_equal(s["v_dev"], used[:, 1])
    # the stiff coupling makes the simulated master follow the device: within a tenth of its 5 cm swing
    # (the offset is the coupling's deflection under the four-channel force, f/K_c)
    assert np.max(np.abs(s["x_m"] - s["x_dev"])[100:]) < 0.1 * 0.05
    assert np.ptp(s["x_m"]) >= 0.8 * np.ptp(s["x_dev"])
    # and the offline run of the same device states is the same run
    offline = Simulation(experiment(sim={"duration": 0.6}, operator={"type": "force"}))
    offline.operator = operator.Operator(operator.device_coupling, np.array([K, B]), 1,
                                         np.ascontiguousarray(used[:, :2].T), None)
    ref = offline.run()
    for name in ("x_m", "x_s", "f_h", "tau_m", "tau_s"):
        assert np.array_equal(s[name], ref.signals[name]), name


def _free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_a_silent_device_makes_the_safe_stop_and_the_outputs_are_written(tmp_path, capsys):
    port = _free_port()
    log = tmp_path / "client.npz"
    proc = _client(port, _force_csv(tmp_path / "f.csv", 4.0), log, "--stop-at", "0.4")
    out = tmp_path / "run"
    try:
        code = main(["run", str(ROOT / "configs" / "base" / "seed.yaml"), "--out", str(out), "--no-rrd",
                     "--set", "architecture.type=pp", "--set", "sim.duration=3",
                     "--set", "sim.realtime=true", "--set", "operator.type=udp",
                     "--set", f"operator.bind=127.0.0.1:{port}", "--set", "operator.timeout=150",
                     "--set", "operator.start_timeout=60"])
        proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate(timeout=30)  # reaped, its pipes closed
    assert code == 0 and proc.returncode == 0
    err = capsys.readouterr().err
    stops = [line for line in err.splitlines() if "safe stop" in line]
    assert len(stops) == 1 and "operator.timeout = 150 ms" in stops[0], err
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["safe_stop"] is True and metrics["reason"].startswith("safe stop at t = ")
    assert metrics["stability_reason"].startswith("safe stop at t = ")
    trace = np.load(out / "trace.npz")
    n = metrics["steps"]
    assert len(trace["t"]) == n < 3000
    z = np.load(log)
    assert bool(z["ended"]) and z["recv_flags"][-1] & dp.STOP and z["recv_flags"][-1] & dp.END
    assert z["recv_tau_m"][-1] == 0.0
    # the client went silent once it saw the simulator reach 0.4 s: the last fresh sample used the last
    # packet it sent, and the run held from there until the timeout. (Where that sample lies depends on the
    # client's scheduling: a client stalled at 0.3 s and woken after 0.4 s sends nothing more, so no fixed
    # sample index is asserted: the test must pass on a loaded machine.)
    silent_from = int(np.flatnonzero(trace["device_held"] == 0)[-1]) + 1
    assert 0 < silent_from < n and np.all(trace["device_held"][silent_from:] == 1)
    ack = z["recv_ack"][:-1]
    assert len(ack) == n and ack[silent_from - 1] == z["sent_seq"][-1] and np.all(ack[silent_from:] == ack[silent_from - 1])
    assert metrics["max_silence_ms"] > 150.0 and metrics["held_samples"] >= n - silent_from


def test_no_device_is_exit_1_with_one_line_and_nothing_written(tmp_path, capsys):
    port = 0  # any free port: nothing is to reach it (a port picked and released could be taken meanwhile)
    out = tmp_path / "run"
    t0 = time.monotonic()
    code = main(["run", str(ROOT / "configs" / "base" / "seed.yaml"), "--out", str(out),
                 "--set", "architecture.type=four_channel", "--set", "sim.realtime=true",
                 "--set", "operator.type=udp", "--set", f"operator.bind=127.0.0.1:{port}",
                 "--set", "operator.start_timeout=0.3"])
    assert code == 1 and time.monotonic() - t0 < 30
    err = capsys.readouterr().err.strip().splitlines()
    assert err[-1].startswith("teleop-mj: error: operator.start_timeout: no packet from the device on 127.0.0.1:")
    assert not out.exists()


def test_packets_refused_before_the_first_are_counted_and_named(tmp_path):
    exp = experiment(sim={"duration": 0.1, "realtime": True},
                     operator={"type": "udp", "bind": "127.0.0.1:0", "start_timeout": 0.3})
    link = DeviceLink(exp.operator, steps=exp.sim.steps, dt=exp.sim.dt)
    try:
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
            s.sendto(dp.encode_uplink(0, 0.0, 1.0, mode="state"), link.address)  # wrong mode
            s.sendto(b"hello", link.address)
            with pytest.raises(LiveError, match=r"within 0\.3 s \(2 packet\(s\) refused: size 1, mode 1\)"):
                link.start()
    finally:
        link.close()


# -- the link, sample by sample (no pacing: the times are given) ----------------------------------------

def test_the_link_takes_the_newest_packet_holds_refuses_stale_and_foreign_and_stops_on_silence():
    exp = experiment(sim={"duration": 0.01, "realtime": True},
                     operator={"type": "udp", "bind": "127.0.0.1:0", "timeout": 100.0, "start_timeout": 5.0})
    link = DeviceLink(exp.operator, steps=10, dt=1e-3)
    ref, base = np.zeros((1, 10)), np.arange(80.0).reshape(8, 10)
    link.prepare(ref, base)
    device = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    other = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    device.bind(("127.0.0.1", 0))
    device.settimeout(5.0)

    def settle():  # loopback delivers at once; a short wait makes it certain on a loaded machine
        time.sleep(0.05)

    try:
        device.sendto(dp.encode_uplink(5, 0.0, 1.5), link.address)
        link.start()
        assert link.peer == device.getsockname()  # learned from the first packet
        t = 100.0
        assert link.receive(0, t) is None and ref[0, 0] == 1.5 and link.held[0] == 0
        for seq, f in ((3, 9.0), (7, 2.5), (6, 3.5)):  # 3: older; 6 after 7: overtaken
            device.sendto(dp.encode_uplink(seq, 0.0, f), link.address)
        other.sendto(dp.encode_uplink(8, 0.0, 4.0), link.address)  # not the device
        settle()
        assert link.receive(1, t + 0.001) is None and ref[0, 1] == 2.5 and link.held[1] == 0
        assert link.rejected["stale"] == 2 and link.rejected["peer"] == 1
        assert link.receive(2, t + 0.002) is None and ref[0, 2] == 2.5 and link.held[2] == 1  # held
        # silent for 100 ms after the last packet: still held; just over it: the safe stop
        assert link.receive(3, t + 0.001 + 0.100) is None and link.held[3] == 1
        reason = link.receive(4, t + 0.001 + 0.1001)
        assert reason.startswith("safe stop at t = 0.004 s (sample 4): no packet from the device for 100 ms")
        assert link.metrics(4) == {"held_samples": 2, "packets_received": 2, "packets_rejected": 3,
                                   "max_silence_ms": pytest.approx(100.1)}
        # the replies: sample 1's results, then the last packet (STOP | END, zero forces)
        link.send(1)
        d = dp.decode_downlink(device.recv(2048))
        assert (d.k, d.ack, d.flags, d.t) == (1, 7, 0, 0.001)
        assert (d.tau_m, d.f_h, d.x_m, d.v_m) == (base[6, 1], base[4, 1], base[0, 1], base[2, 1])
        link.send(2)
        assert dp.decode_downlink(device.recv(2048)).flags == dp.HELD
        link.finish(4, stopped=True)
        d = dp.decode_downlink(device.recv(2048))
        assert d.flags == dp.STOP | dp.END and d.k == 3 and d.tau_m == 0.0 and d.f_h == 0.0
    finally:
        link.close()
        device.close()
        other.close()


def test_the_client_reads_a_trace_or_a_csv_and_refuses_a_bad_file(tmp_path):
    from teleop_mj.apps.device_client import load_trajectory
    from teleop_mj.errors import InputError

    t = np.arange(5) * 1e-3
    np.savez(tmp_path / "trace.npz", t=t, f_h=t * 2, x_m=t * 3, v_m=t * 4)
    force = load_trajectory(tmp_path / "trace.npz", mode="force")
    assert np.array_equal(force.a, t * 2) and np.array_equal(force.b, np.zeros(5))
    state = load_trajectory(tmp_path / "trace.npz", mode="state")
    assert np.array_equal(state.a, t * 3) and np.array_equal(state.b, t * 4)
    (tmp_path / "x.csv").write_text("t,x\n0,0\n0.5,1\n1,4\n")
    csv = load_trajectory(tmp_path / "x.csv", mode="state")
    assert np.allclose(csv.b, np.gradient([0.0, 1.0, 4.0], [0.0, 0.5, 1.0]))  # v by central differences
    assert csv.at(np.array([0.25, 2.0]))[0].tolist() == [0.5, 4.0]  # interpolated, the end held
    for text, match in (("t,f\n0,1\n", "at least two rows"), ("time,f\n0,1\n1,2\n", "header must start with t,f"),
                        ("t,f\n0,1\n0,2\n", "increasing"), ("t,f\n0,1\n1,nan\n", "non-finite")):
        (tmp_path / "bad.csv").write_text(text)
        with pytest.raises(InputError, match=match):
            load_trajectory(tmp_path / "bad.csv", mode="force")
    with pytest.raises(InputError, match="no signal f_h"):
        np.savez(tmp_path / "no.npz", t=t)
        load_trajectory(tmp_path / "no.npz", mode="force")


def test_a_live_run_that_diverges_ends_the_session_without_a_safe_stop(tmp_path):
    t = np.arange(0.0, 3.0, 1e-3)
    trajectory = tmp_path / "push.csv"
    np.savetxt(trajectory, np.c_[t, np.full_like(t, 400.0)], delimiter=",", header="t,f", comments="")
    r, link, log, exp = _live(tmp_path, 2.0, trajectory=trajectory)  # 400 N: out of the workspace in < 1 s
    n = r.metrics["steps"]
    assert r.reason.startswith("diverged at t = ") and "master.workspace" in r.reason and n < exp.sim.steps
    assert r.metrics["stability"] == "diverged" and not r.metrics["safe_stop"]
    flags, k = log["recv_flags"], log["recv_k"]
    assert flags[-1] == dp.END and k[-1] == n - 1  # the last packet: END, not STOP, zero forces
    assert log["recv_tau_m"][-1] == 0.0
    assert np.array_equal(k[:-1], np.arange(n - 1))  # every sample before the one that left was answered


def test_the_client_reads_the_csv_the_replay_operator_reads(tmp_path):
    """One CSV convention for a recorded trajectory: ``#`` comment lines and blank lines are skipped and the
    column may carry the trace's name (``f_h``; ``x_m``, ``v_m``), so the shipped replay recording is also a
    device trajectory, value for value."""
    from teleop_mj.apps.device_client import load_trajectory
    from teleop_mj.config.recorded import read_recording

    shipped = ROOT / "configs" / "data" / "f_h_pf_contact_sine_100hz.csv"
    traj = load_trajectory(shipped, mode="force")
    t, f = read_recording(shipped, "f_h")
    assert np.array_equal(traj.t, t) and np.array_equal(traj.a, f) and not traj.b.any()
    (tmp_path / "x.csv").write_text("# a state trajectory\n\nt,x_m,v_m\n0,0,1\n# mid-file comment\n1,1,1\n")
    state = load_trajectory(tmp_path / "x.csv", mode="state")
    assert state.a.tolist() == [0.0, 1.0] and state.b.tolist() == [1.0, 1.0]


@pytest.mark.parametrize("option, value", [("--duration", "-1"), ("--duration", "0"), ("--pause-for", "-0.1"),
                                           ("--pause-at", "nan"), ("--stop-at", "-1"), ("--dt", "inf")])
def test_the_clients_bad_options_are_exit_2_with_one_line_before_anything_is_sent(tmp_path, capsys, option, value):
    traj = _force_csv(tmp_path / "f.csv", 0.1)
    log = tmp_path / "log.npz"
    assert main(["device", str(traj), "--to", "127.0.0.1:9", "--log", str(log), option, value]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith(f"teleop-mj: error: {option}: must be a finite number"), err
    assert not log.exists()


@pytest.mark.parametrize("to, words", [("127.0.0.1:0", "the simulator's port must be 1..65535"),
                                       ("127.0.0.1", "must be HOST:PORT"), (":5000", "must be HOST:PORT")])
def test_the_clients_address_is_checked_as_operator_peer_is(tmp_path, capsys, to, words):
    traj = _force_csv(tmp_path / "f.csv", 0.1)
    assert main(["device", str(traj), "--to", to]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith(f"teleop-mj: error: --to: {words}"), err
