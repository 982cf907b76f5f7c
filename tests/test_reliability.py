"""Regression tests of faults a user meets: unreadable results folders, start states the controller
cannot hold, pushes shorter than a step, output folders that cannot be written, interrupted writes,
states that cannot exist. Each test is named after the behaviour it holds; every bad input must give one
line on stderr naming the file or option, exit code 2, and leave nothing behind."""

from __future__ import annotations

import shutil
import textwrap
import zipfile

import numpy as np
import pytest

from posturob_mj import cli

SHORT = textwrap.dedent("""\
    name = "short"
    duration_s = 0.2
    engine = "mujoco"
    foot = "contact"

    [stimulus.tilt]
    type = "sine"
    amplitude_deg = 1.0
    freq_hz = 2.0
    """)


def run_cli(capsys, *argv):
    """``posturob-mj ARGV`` in-process: (exit code, stdout, stderr)."""
    rc = cli.main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return rc, out, err


def one_line_error(rc, err, *names):
    """Exit code 2 and one line on stderr that names each of ``names``."""
    assert rc == 2, err
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert "Traceback" not in err
    for name in names:
        assert str(name) in lines[0], (name, err)


@pytest.fixture(scope="module")
def results_folder(tmp_path_factory):
    """A complete results folder of a 0.2 s MuJoCo run (read only by the tests: copy it to change it)."""
    base = tmp_path_factory.mktemp("results")
    (base / "short.toml").write_text(SHORT)
    assert cli.main(["run", str(base / "short.toml"), "--out", str(base / "run")]) == 0
    return base / "run"


def _copy(folder, tmp_path):
    dest = tmp_path / "copy"
    shutil.copytree(folder, dest)
    return dest


# ---- analyze and replay: what they read -------------------------------------------------------------
def test_analyze_refuses_a_foreign_npz_naming_it(tmp_path, capsys):
    path = tmp_path / "foreign.npz"
    np.savez(path, a=np.arange(3))
    rc, _, err = run_cli(capsys, "analyze", path, "--out", tmp_path / "a")
    one_line_error(rc, err, path)
    assert not (tmp_path / "a").exists()


def test_analyze_refuses_a_truncated_trajectory_naming_it(results_folder, tmp_path, capsys):
    folder = _copy(results_folder, tmp_path)
    npz = folder / "trajectory.npz"
    npz.write_bytes(npz.read_bytes()[:3000])
    before = sorted(p.name for p in folder.iterdir())
    rc, _, err = run_cli(capsys, "analyze", folder)
    one_line_error(rc, err, npz)
    assert sorted(p.name for p in folder.iterdir()) == before


def test_analyze_refuses_a_pickled_npz_naming_it(tmp_path, capsys):
    path = tmp_path / "pickled.npz"
    np.savez(path, **{"header.json": np.array([{"a": 1}], dtype=object)})
    rc, _, err = run_cli(capsys, "analyze", path, "--out", tmp_path / "a")
    one_line_error(rc, err, path)


def test_analyze_refuses_a_binary_file_naming_it(tmp_path, capsys):
    path = tmp_path / "noise.csv"
    path.write_bytes(bytes(range(256)) * 8)
    rc, _, err = run_cli(capsys, "analyze", path, "--out", tmp_path / "a")
    one_line_error(rc, err, path)


def test_analyze_refuses_an_unknown_response_naming_the_option(results_folder, capsys):
    rc, _, err = run_cli(capsys, "analyze", results_folder, "--response", "bogus", "--out", "/nonexistent/x")
    one_line_error(rc, err, "--response", "bogus")


def test_analyze_refuses_a_tampered_trajectory_naming_it(results_folder, tmp_path, capsys):
    """Every array present but one of the wrong length: not a record."""
    folder = _copy(results_folder, tmp_path)
    npz = folder / "trajectory.npz"
    with np.load(npz) as z:
        data = {k: z[k] for k in z.files}
    data["state/theta2"] = data["state/theta2"][:-1]
    np.savez(npz, **data)
    rc, _, err = run_cli(capsys, "analyze", folder)
    one_line_error(rc, err, npz)


def test_replay_refuses_a_truncated_trajectory_naming_it(results_folder, tmp_path, capsys):
    folder = _copy(results_folder, tmp_path)
    npz = folder / "trajectory.npz"
    npz.write_bytes(npz.read_bytes()[:3000])
    out = tmp_path / "r.rrd"
    rc, _, err = run_cli(capsys, "replay", folder, "-o", out)
    one_line_error(rc, err, npz)
    assert not out.exists()


def test_a_complete_results_folder_is_a_zip_of_npy_arrays(results_folder):
    """The format every reader relies on: a plain zip of ``.npy`` members, readable without us."""
    with zipfile.ZipFile(results_folder / "trajectory.npz") as z:
        assert all(n.endswith(".npy") for n in z.namelist())
