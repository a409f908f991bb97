"""Progress on stderr: a bar on a terminal, a line every 10 % otherwise, nothing for short runs or --quiet."""
from __future__ import annotations

import io
import re

import pytest

from teleop_mj.core import progress as progress_module
from teleop_mj.cli import main
from teleop_mj.core.progress import Progress
from teleop_mj.core.loop import CHUNK, Simulation
from conftest import CONFIGS, experiment

FIG3 = CONFIGS / "fig03_four_channel_contact_sine.yaml"
PP = CONFIGS / "pp_contact_sine.yaml"
LINE = re.compile(r"^(?P<desc>.+): +(?P<pct>\d+) % \((?P<done>\d+)/(?P<total>\d+) (?P<unit>\S+), .* s(, ~.* s left)?\)$")


class Tty(io.StringIO):
    def isatty(self) -> bool:
        return True


def _lines(text: str) -> list[re.Match]:
    lines = text.strip().splitlines()
    matches = [LINE.match(line) for line in lines]
    assert all(matches), lines
    return matches


@pytest.mark.parametrize("total, step", [(100, 1), (100, 7), (7, 1), (123457, 4096)])
def test_a_line_at_every_10_percent_whatever_the_update_sizes(total, step):
    out = io.StringIO()
    p = Progress(total, desc="job", unit="samples", stream=out)
    for done in list(range(step, total, step)) + [total]:
        p.update(done)
    p.close()
    got = _lines(out.getvalue())
    pcts = [int(m["pct"]) for m in got]
    # One line per 10 % crossed (an update that jumps over several gives the highest one only).
    assert pcts == sorted(set(pcts)) and pcts[-1] == 100 and len(pcts) <= 10
    if step == 1 and total >= 10:
        assert pcts == list(range(10, 101, 10))
    for m in got:  # the percentage shown is the count's, rounded down
        assert int(m["pct"]) == int(m["done"]) * 100 // int(m["total"]) and m["unit"] == "samples"
    assert len({int(m["pct"]) // 10 for m in got}) == len(got)  # never two lines in one 10 % step
    assert "\r" not in out.getvalue()


def test_a_resumed_task_starts_at_its_initial_count():
    out = io.StringIO()
    p = Progress(10, desc="sweep", unit="pt", initial=4, stream=out)
    for done in range(5, 11):
        p.update(done)
    assert [int(m["pct"]) for m in _lines(out.getvalue())] == [50, 60, 70, 80, 90, 100]


def test_nothing_before_the_delay_and_nothing_on_close():
    out = io.StringIO()
    p = Progress(100, desc="run", unit="samples", after=3600.0, stream=out)
    for done in range(1, 101):
        p.update(done)
    p.close()
    assert out.getvalue() == ""


def test_on_a_terminal_a_bar_that_ends_its_line():
    out = Tty()
    p = Progress(50, desc="run x", unit="samples", stream=out)
    assert p.bar
    for done in range(1, 51):
        p.update(done)
    p.close()
    text = out.getvalue()
    assert "\r" in text and text.endswith("\n") and "run x" in text and "100%" in text.replace(" ", "")
    assert not LINE.match(text.strip().splitlines()[-1])  # not the 10 % lines


def test_the_loop_reports_once_per_block_not_per_sample():
    """Simulation.run updates the progress at block ends only: ceil(steps / CHUNK) calls plus the final one."""
    calls: list[int] = []

    class Spy:
        def update(self, done: int) -> None:
            calls.append(done)

        def close(self) -> None:
            calls.append(-1)

    steps = 2 * CHUNK + 100
    Simulation(experiment(sim={"duration": steps / 1000})).run(progress=Spy())
    assert calls == [CHUNK, 2 * CHUNK, steps, steps, -1]


def test_run_prints_progress_lines_on_stderr_when_long(tmp_path, monkeypatch, capsys):
    """A run longer than RUN_PROGRESS_AFTER (set to 0 here) writes 10 % lines to a non-terminal stderr;
    stdout keeps only the summary."""
    monkeypatch.setattr(progress_module, "RUN_PROGRESS_AFTER", 0.0)
    assert main(["run", str(FIG3), "--set", "sim.duration=41", "--out", str(tmp_path / "a"), "--no-rrd"]) == 0
    cap = capsys.readouterr()
    got = _lines(cap.err)
    # 41 000 samples in blocks of 4096: one line per 10 % step, at the first block past it.
    assert [int(m["pct"]) // 10 for m in got] == list(range(1, 11))
    assert [int(m["done"]) for m in got] == [4096 * i for i in range(2, 11)] + [41000]
    assert {m["desc"] for m in got} == {"run fig03_four_channel_contact_sine"}
    assert all(m["total"] == "41000" for m in got)
    assert "%" not in cap.out


def test_run_quiet_or_short_prints_no_progress(tmp_path, monkeypatch, capsys):
    monkeypatch.setattr(progress_module, "RUN_PROGRESS_AFTER", 0.0)
    assert main(["run", str(FIG3), "--set", "sim.duration=5", "--out", str(tmp_path / "q"), "--no-rrd",
                 "--quiet"]) == 0
    cap = capsys.readouterr()
    assert cap.err == "" and cap.out == ""
    monkeypatch.setattr(progress_module, "RUN_PROGRESS_AFTER", 3600.0)  # a short run: under the delay
    assert main(["run", str(FIG3), "--set", "sim.duration=5", "--out", str(tmp_path / "s"), "--no-rrd"]) == 0
    assert capsys.readouterr().err == ""


def test_sweep_reports_every_10_percent_of_its_points_unless_quiet(tmp_path, capsys):
    grid = ["--grid", "channel.delay=0:9:10"]
    short = ["--set", "sim.duration=0.05", "--workers", "1"]
    assert main(["sweep", str(PP), *grid, *short, "--out", str(tmp_path / "a")]) == 0
    got = _lines(capsys.readouterr().err)
    assert [int(m["pct"]) for m in got] == list(range(10, 101, 10))
    assert {(m["desc"], m["unit"], m["total"]) for m in got} == {("sweep", "pt", "10")}
    assert main(["sweep", str(PP), *grid, *short, "--out", str(tmp_path / "b"), "--quiet"]) == 0
    assert capsys.readouterr().err == ""
