"""``bench/refit_against_file.py``: a refit's log against a shipped per-subject file. A log that holds the
file's own fits changes nothing; one held-out error moved across the other controller's flips that
subject in the held-out count and nothing else."""

from __future__ import annotations

import types
from pathlib import Path

import numpy as np
from helpers import bench_script

ROOT = Path(__file__).resolve().parents[1]
FILE = ROOT / "docs" / "fits" / "population_eyes_closed.csv"


def _fits_of(rows: dict, kind: str, subjects: list) -> dict:
    """A log's entries (``(subject, kind, what)``: what ``compare`` reads of a ``SubjectFit``) holding the
    file's own fits of ``subjects``, the first also standing in for the mean."""
    bench = bench_script("refit_against_file")
    log = {}
    for i, s in enumerate(subjects):
        row = rows[kind][s]
        values = {n: float(row[n]) for n in bench.human_fit.FREE[kind]}
        joint = types.SimpleNamespace(
            cost=bench.joint_cost(row),
            error=np.array([float(row["fit_error_0.5deg"]), float(row["fit_error_1deg"])]),
            stop="converged",
            values=values,
        )
        held = types.SimpleNamespace(error=np.array([np.nan, float(row["heldout_error_1deg"])]))
        log[(s, kind, "joint")], log[(s, kind, "heldout")] = joint, held
        if i == 0:
            log[("mean", kind, "joint")], log[("mean", kind, "heldout")] = joint, held
    return log


def test_the_file_s_own_fits_change_nothing_and_one_flip_counts_once():
    bench = bench_script("refit_against_file")
    rows = bench.read_population_csv(FILE)
    subjects = sorted(rows["dec"])[:6]
    log = _fits_of(rows, "dec", subjects)
    lines = bench.compare(log, rows, "dec")
    assert "joint cost change median +0.000, +0.000 to +0.000; lower for 0, higher for 0" in lines[1]
    assert "+0.0000 to +0.0000 SD" in lines[3]
    n_file, n_refit, n = bench.heldout_counts(log, rows)
    assert n_file == n_refit and n == len(rows["dec"])
    # Move one subject's DEC held-out error to the other side of its independent channel's.
    s = subjects[0]
    ic = float(rows["independent_channel"][s]["heldout_error_1deg"])
    dec = log[(s, "dec", "heldout")].error[1]
    log[(s, "dec", "heldout")].error[1] = ic + (0.01 if dec < ic else -0.01)
    n_file2, n_refit2, _ = bench.heldout_counts(log, rows)
    assert n_file2 == n_file and abs(n_refit2 - n_refit) == 1
