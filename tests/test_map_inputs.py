"""``teleop-mj map`` on malformed sweep directories: one-line input errors (exit 2), no picture (issue 13.2)."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from teleop_mj import cli
from teleop_mj.errors import InputError
from teleop_mj.apps.sweep.stability_map import map_data

HEADER = ("channel.delay,master.mass,stable,reason,stability,stability_reason,contact_force_rmse,position_rmse,max_penetration,"
          "contact_samples,steps,us_per_step,wall_s,error")


def _row(delay: object, mass: object, rmse: object = 0.5) -> str:
    return f"{delay},{mass},true,completed,settled,at rest,{rmse},0.1,0.01,10,100,3.0,1.0,"


GOOD = "\n".join([HEADER] + [_row(d, m, 0.1 * d + m) for d in (1, 2, 3) for m in (0.5, 1.0)]) + "\n"


def _sweep(tmp_path: Path, results: bytes | str | None, manifest: bytes | None = None) -> Path:
    d = tmp_path / "sweep"
    d.mkdir()
    if results is not None:
        (d / "results.csv").write_bytes(results.encode() if isinstance(results, str) else results)
    if manifest is not None:
        (d / "sweep.json").write_bytes(manifest)
    return d


CASES = {
    "random bytes": (np.random.default_rng(5).bytes(3000), None, "results.csv: not a sweep results table ("),
    "latin-1 text": ((HEADER + "\n" + _row(1, 0.5)).encode() + "\ncompl\xe9ted\n".encode("latin-1"), None,
                     "not a sweep results table ('utf-8' codec"),
    "no stable column": ("a,b,c\n1,2,3\n", None, "not a sweep results table (no stable column)"),
    "empty file": ("", None, "not a sweep results table (no stable column)"),
    "repeated column": ("channel.delay,channel.delay,stable,reason,stability,error\n1,2,true,c,settled,\n", None,
                        "empty or repeated column names"),
    "ragged middle row": (HEADER + "\n1,0.5,true\n" + _row(2, 0.5) + "\n", None, "line 2 has 3 cells, the header 14"),
    "header only": (HEADER + "\n", None, "no complete row"),
    "non-numeric x": (HEADER + "\n" + _row("abc", 0.5) + "\n" + _row(1, 0.5) + "\n", None,
                      "--x/--y channel.delay: values are not numbers"),
    "nan x": (HEADER + "\n" + _row("nan", 0.5) + "\n" + _row(1, 0.5) + "\n", None,
              "--x/--y channel.delay: values are not finite numbers (nan)"),
    "random manifest": (GOOD, np.random.default_rng(6).bytes(100), "sweep.json: not a sweep manifest"),
    "list manifest": (GOOD, b"[1, 2]", "sweep.json: not a sweep manifest (not a JSON object)"),
}


@pytest.mark.parametrize("case", list(CASES))
def test_malformed_sweep_exits_2_with_one_line(tmp_path: Path, capsys, case: str) -> None:
    results, manifest, needle = CASES[case]
    d = _sweep(tmp_path, results, manifest)
    png = tmp_path / "map.png"
    assert cli.main(["map", str(d), "--x", "channel.delay", "--y", "master.mass", "--out", str(png)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and needle in err and "Traceback" not in err, err
    assert not png.exists()


@pytest.mark.parametrize(("axis", "key"), [("--x", "channel.dleay"), ("--y", "stable"), ("--y", "contact_force_rmse")])
def test_a_column_that_is_not_a_swept_parameter_is_named(tmp_path: Path, capsys, axis: str, key: str) -> None:
    d = _sweep(tmp_path, GOOD)
    argv = {"--x": "channel.delay", "--y": "master.mass", axis: key}
    assert cli.main(["map", str(d), "--x", argv["--x"], "--y", argv["--y"], "--out", str(tmp_path / "m.png")]) == 2
    err = capsys.readouterr().err
    assert f"--x/--y {key}: not a swept parameter (one of: channel.delay, master.mass)" in err
    assert err.count("\n") == 1 and not (tmp_path / "m.png").exists()


def test_a_truncated_last_line_is_dropped_and_the_map_built_from_the_rest(tmp_path: Path) -> None:
    d = _sweep(tmp_path, GOOD + "3,1.0,tr")  # a sweep killed while writing its last row
    (panel,) = map_data(d, x="channel.delay", y="master.mass", by=None)
    np.testing.assert_array_equal(panel.x, [1.0, 2.0, 3.0])
    np.testing.assert_array_equal(panel.y, [0.5, 1.0])
    np.testing.assert_allclose(panel.metric, [[0.1 * dl + m for dl in (1, 2, 3)] for m in (0.5, 1.0)])
    assert set(panel.state.ravel()) == {"settled"}
    with pytest.raises(InputError, match="no such file"):
        map_data(tmp_path, x="channel.delay", y="master.mass")
