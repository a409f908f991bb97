"""Tests for teleop_mj.io.logs: the three input formats and every bad-input case."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from teleop_mj.io import logs
from teleop_mj.errors import InputError

MOTOR_LOGS = Path("/work/shared/data/motor_logs")


def motor_format(path: Path, n: int = 50, zeros: int = 5) -> Path:
    """A file in the motor-log format: %-header, whitespace, leading rows of zeros (except TIME/VOLT_REF)."""
    t = np.arange(n) * 0.002
    rows = np.zeros((n, 8))
    rows[:, 0] = t
    rows[:, 7] = 0.7
    rows[zeros:, 1] = np.linspace(0, 1, n - zeros)  # M_POS
    rows[zeros:, 3] = 0.9  # M_VOLT
    rows[zeros + 2:, 4] = 0.5  # S_POS starts moving two rows later
    rows[zeros:, 6] = 0.6  # S_VOLT
    lines = ["%TIME\tM_POS\tM_VEL\tM_VOLT\tS_POS\tS_VEL\tS_VOLT\tVOLT_REF"]
    lines += ["\t".join(f"{v:g}" for v in r) for r in rows]
    path.write_text("\n".join(lines) + "\n")
    return path


def test_motor_log_format_and_leading_zero_rows(tmp_path: Path) -> None:
    table = logs.read_table(motor_format(tmp_path / "log.txt"))
    assert table.names == ("TIME", "M_POS", "M_VEL", "M_VOLT", "S_POS", "S_VEL", "S_VOLT", "VOLT_REF")
    sig = logs.select_signals(table, time="TIME", position="M_POS", voltage="M_VOLT")
    assert sig.dropped_rows == 5 and sig.t[0] == pytest.approx(0.010) and sig.dt == pytest.approx(0.002)
    only_pos = logs.select_signals(table, time="TIME", position="S_POS")
    assert only_pos.dropped_rows == 7  # the rule looks at the selected columns only
    kept = logs.select_signals(table, time="TIME", position="M_POS", drop_leading_zeros=False)
    assert kept.dropped_rows == 0 and kept.t.size == 50


def test_csv_and_npz(tmp_path: Path) -> None:
    t = np.arange(20) * 0.01
    (tmp_path / "a.csv").write_text("t,position\n" + "\n".join(f"{a},{np.sin(a)}" for a in t) + "\n")
    sig = logs.select_signals(logs.read_table(tmp_path / "a.csv"), time="t", position="position")
    np.testing.assert_allclose(sig.position, np.sin(t)[1:])  # row 0 is an all-zero row: dropped
    np.savez(tmp_path / "trace.npz", t=t, x_m=np.cos(t), v_m=-np.sin(t), meta=np.zeros((2, 2)))
    table = logs.read_table(tmp_path / "trace.npz")
    assert set(table.names) == {"t", "x_m", "v_m"}  # 2-D arrays are not signals
    assert logs.resolve_columns(table) == {"time": "t", "position": "x_m", "velocity": "v_m",
                                           "acceleration": None, "voltage": None}


def test_resolve_columns_for_motor_logs(tmp_path: Path) -> None:
    table = logs.read_table(motor_format(tmp_path / "log.txt"))
    assert logs.resolve_columns(table)["voltage"] == "M_VOLT"
    cols = logs.resolve_columns(table, position="S_POS")
    assert cols["voltage"] == "S_VOLT" and cols["velocity"] is None  # S_VEL is the drive's estimate, no truth


@pytest.mark.parametrize(
    ("content", "match"),
    [
        ("t,position\n0,1\n0.1,nan\n" + "".join(f"{0.1 * i},{i}\n" for i in range(2, 20)),
         r"bad\.csv: column 'position' has NaN/inf at row 1"),
        ("t,position\n" + "".join(f"{0.1 * i},{i + 1}\n" for i in range(5)), r"bad\.csv: too few samples \(5\)"),
        ("t,position\n" + "".join(f"{0.1 * (i % 12)},{i + 1}\n" for i in range(20)),
         r"bad\.csv: column 't' is not strictly increasing at row 12"),
        ("t,position\n" + "".join(f"{0.1 * i + (0.05 if i > 15 else 0)},{i + 1}\n" for i in range(20)),
         r"not uniformly sampled"),
        ("t,position\n0,1\n0.1,abc\n", r"bad\.csv: cannot parse numbers"),
        ("t,position\n0,1,2\n", r"bad\.csv: header has 2 columns but rows have 3"),
        ("", r"bad\.csv: empty file"),
    ],
)
def test_bad_inputs_raise_one_line_input_error(tmp_path: Path, content: str, match: str) -> None:
    path = tmp_path / "bad.csv"
    path.write_text(content)
    with pytest.raises(InputError, match=match) as info:
        logs.select_signals(logs.read_table(path), time="t", position="position")
    assert "\n" not in str(info.value)


def test_missing_column_and_unreadable_files(tmp_path: Path) -> None:
    table = logs.read_table(motor_format(tmp_path / "log.txt"))
    with pytest.raises(InputError, match=r"log\.txt: no column 'X_POS' \(available: TIME, M_POS"):
        logs.select_signals(table, time="TIME", position="X_POS")
    with pytest.raises(InputError, match=r"nope\.txt: cannot read"):
        logs.read_table(tmp_path / "nope.txt")
    (tmp_path / "junk.npz").write_bytes(b"\x00\x01 not a zip")
    with pytest.raises(InputError, match=r"junk\.npz: cannot read"):
        logs.read_table(tmp_path / "junk.npz")
    (tmp_path / "bin.txt").write_bytes(b"\xff\xfe\x00garbage")
    with pytest.raises(InputError, match=r"bin\.txt"):
        logs.read_table(tmp_path / "bin.txt")


@pytest.mark.skipif(not MOTOR_LOGS.exists(), reason="shared motor logs not on this machine")
def test_real_motor_log_reads_with_the_documented_leading_zeros() -> None:
    table = logs.read_table(MOTOR_LOGS / "master_slave_1kHz.txt")
    sig = logs.select_signals(table, time="TIME", position="M_POS", voltage="M_VOLT")
    assert sig.dt == pytest.approx(1e-3) and sig.dropped_rows == 361 and sig.t[0] == pytest.approx(0.361)
