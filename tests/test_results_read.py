"""Reading a result back (posturob_mj.experiments.results.read): every bad file is one ValueError naming
it, and the commands that read results (analyze, replay) turn it into one line and exit code 2."""

from __future__ import annotations

import json

import numpy as np
import pytest

from posturob_mj import cli
from posturob_mj.experiments import results
from posturob_mj.simulation import analytic_engine
from posturob_mj.simulation.trajectory import Trajectory


@pytest.fixture(scope="module")
def record() -> Trajectory:
    """A 50 ms analytic run (any record will do)."""
    return analytic_engine.simulate(duration_s=0.05)


@pytest.fixture
def folder(tmp_path, record):
    """A results folder holding a good trajectory.npz, summary.json and com.csv."""
    out = tmp_path / "res"
    record.save_npz(out / "trajectory.npz")
    (out / "summary.json").write_text(json.dumps({"scenario": "x"}))
    (out / "com.csv").write_text("time,COM_x\n0,0.1\n0.01,0.2\n")
    return out


def test_a_good_folder_and_a_good_file(folder, record):
    res = results.read(folder)
    assert res.path == folder and len(res.trajectories) == 1
    np.testing.assert_array_equal(res.trajectory.state, record.state)
    assert res.trajectory.meta == json.loads(json.dumps(record.meta))
    assert res.summary == {"scenario": "x"} and res.com.com_x.tolist() == [0.1, 0.2]
    one = results.read(folder / "trajectory.npz")
    assert one.summary is None and one.com is None and len(one.trajectories) == 1


def _foreign(p):
    np.savez(p, a=np.arange(3))


def _no_column(p, record):
    d = record.to_npz_dict()
    del d["state/theta2"]
    np.savez(p, **d)


def _no_header(p, record):
    d = record.to_npz_dict()
    del d["header.json"]
    np.savez(p, **d)


def _bad_header(p, record):
    d = record.to_npz_dict()
    d["header.json"] = np.array("{not json")
    np.savez(p, **d)


def _truncated(p, record):
    record.save_npz(p)
    data = p.read_bytes()
    p.write_bytes(data[: len(data) // 2])


BAD_NPZ = {
    "not-a-zip": (lambda p, r: p.write_text("hello"), "not an .npz archive"),
    "foreign": (lambda p, r: _foreign(p), "no header.json"),
    "truncated": (_truncated, "not a trajectory file"),
    "no-header": (_no_header, "no header.json"),
    "bad-header": (_bad_header, "not a trajectory file"),
    "no-column": (_no_column, "no column state/theta2"),
}


@pytest.mark.parametrize("make, match", BAD_NPZ.values(), ids=BAD_NPZ.keys())
def test_a_bad_trajectory_names_the_file(folder, record, make, match):
    bad = folder / "trajectory.npz"
    bad.unlink()
    make(bad, record)
    for target in (folder, bad):
        with pytest.raises(ValueError, match=match) as err:
            results.read(target)
        assert str(err.value).startswith(f"{bad}: ") and "\n" not in str(err.value)


BAD_FOLDER = {
    "missing": (lambda d: d / "nowhere", "no such results folder"),
    "empty": (lambda d: (d / "empty").mkdir() or d / "empty", "not a results folder"),
    "not-npz": (lambda d: (d / "notes.txt").write_text("x") and d / "notes.txt", "expected a results folder"),
}


@pytest.mark.parametrize("make, match", BAD_FOLDER.values(), ids=BAD_FOLDER.keys())
def test_not_a_result(tmp_path, make, match):
    target = make(tmp_path)
    with pytest.raises(ValueError, match=match) as err:
        results.read(target)
    assert str(err.value).startswith(f"{target}: ")


@pytest.mark.parametrize(
    "name, content, match",
    [
        ("summary.json", b"{truncated", "not valid JSON"),
        ("summary.json", b"[1, 2]", "expected a JSON object"),
        ("com.csv", b"\xff\xfe\x00binary", "not a text"),
        ("com.csv", b"time,COM_x\n0,abc\n", "line 2"),
    ],
    ids=["summary-truncated", "summary-list", "csv-binary", "csv-text"],
)
def test_a_bad_summary_or_com_csv_names_the_file(folder, name, content, match):
    (folder / name).write_bytes(content)
    with pytest.raises(ValueError, match=match) as err:
        results.read(folder)
    assert str(err.value).startswith(f"{folder / name}")


def test_analytic_record_without_its_main_record(folder, record):
    (folder / "trajectory.npz").rename(folder / "trajectory_analytic.npz")
    with pytest.raises(ValueError, match="trajectory.npz: missing"):
        results.read(folder)


@pytest.mark.parametrize("command", ["analyze", "replay"])
def test_commands_report_a_bad_file_in_one_line(folder, command, capsys):
    (folder / "trajectory.npz").write_bytes(b"PK\x03\x04 truncated")
    assert cli.main([command, str(folder), "--out", str(folder / "out.rrd")]) == 2
    err = capsys.readouterr().err
    assert err.startswith(f"posturob-mj {command}: error: {folder / 'trajectory.npz'}: ")
    assert len(err.strip().splitlines()) == 1
