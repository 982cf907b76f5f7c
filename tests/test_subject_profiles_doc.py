"""The subjects' own profile-likelihood intervals, as ``docs/human-data.md`` (*Subjects' own intervals*)
quotes them, are the files the command it shows wrote (``bench/population_mean_intervals.py EYES KIND
--subject NAME --profile --scaled-only``, ``docs/fits/subject_profiles/<eyes>_<kind>_<subject>.json``): the
page's tables are ``--table``'s of those files, and each file is one subject's fit (N = 1) from that
subject's shipped joint fit, profiled with the steps the page states."""

from __future__ import annotations

import json
import math
from pathlib import Path

import pytest
from helpers import bench_script

from posturob_mj.analysis import human_fit, profile

ROOT = Path(__file__).resolve().parents[1]
PAGE = (ROOT / "docs" / "human-data.md").read_text()
FILES = sorted((ROOT / "docs" / "fits" / "subject_profiles").glob("*.json"))
#: The eyes conditions profiled (a file's name starts with its condition).
EYES = sorted({p.name.split("_")[0] for p in FILES})
#: The profile's steps the page states: 0.005 of a range first, 3 bisections, the scaled threshold only,
#: inner fits of at most 10 rounds (30 where the page says so).
STEPS = {"first_step": 0.005, "bisections": 3, "plain": False}


def _records(eyes: str, kind: str) -> list[dict]:
    recs = [json.loads(p.read_text()) for p in FILES]
    return [r for r in recs if r["eyes"] == eyes and r["kind"] == kind]


def test_there_are_subjects_profiles():
    """The page's section quotes files (with none, the parametrized tests below would check nothing)."""
    assert EYES, "no docs/fits/subject_profiles/*.json"


@pytest.mark.parametrize("eyes", EYES)
def test_there_are_subjects_profiles_of_both_controllers(eyes):
    """Both controllers have files, of the same subjects (else the tests below check less than the page)."""
    subjects = {kind: [r["subject"] for r in _records(eyes, kind)] for kind in human_fit.KINDS}
    assert all(subjects.values()), subjects
    assert subjects[human_fit.KINDS[0]] == subjects[human_fit.KINDS[1]]


@pytest.mark.parametrize("eyes", EYES)
@pytest.mark.parametrize("kind", human_fit.KINDS)
def test_the_page_holds_each_controller_s_table(eyes, kind):
    """The page's table is ``--table``'s rendering of the files, character for character."""
    bench = bench_script("population_mean_intervals")
    assert bench.markdown_subjects(_records(eyes, kind)) in PAGE


@pytest.mark.parametrize("path", FILES, ids=[p.stem for p in FILES])
def test_each_file_is_one_subject_s_fit_and_profile(path):
    """One subject (N = 1: -2 log L is 4 times the cost), profiled with :data:`STEPS` and every free
    parameter; the fit no worse than the shipped fit it started from (to ``CONVERGED_COST``, a round's
    gain that ends a search: in a fresh form cache the start, on the constraints' boundary, can read just
    outside them and the search then starts next to it); the scaled threshold chi2_1(0.95) times the
    misfit, above the plain one (the misfit above 1, where the scaled interval does not depend on N);
    every interval holding the fitted value."""
    rec = json.loads(path.read_text())
    prof = rec["profile"]
    assert rec["n_subjects"] == 1 and path.stem.endswith("_" + "".join(rec["subject"].split()))
    assert path.stem.startswith(f"{rec['eyes']}_{rec['kind']}_")
    assert rec["start_from"] == f"docs/fits/population_eyes_{rec['eyes']}.csv"
    assert rec["fit"]["m2ll"] == pytest.approx(4.0 * rec["fit"]["cost"], rel=1e-12)
    assert {k: prof["steps"][k] for k in STEPS} == STEPS
    # 10 rounds, or 30 for a parameter profiled again where its 10-round inner fits had one at its cap
    # outside the interval (the page names it), as the means' profiles.
    assert all(run["inner_rounds"] in (10, 30) for run in prof["runs"].values())
    assert set(prof["scaled"]) == set(human_fit.FREE[rec["kind"]])
    assert rec["fit"]["cost"] <= rec["start_cost"] + human_fit.CONVERGED_COST
    assert prof["misfit"] > 1.0
    assert prof["thresholds"][1] == pytest.approx(profile.CHI2_1_95 * prof["misfit"], rel=1e-12)
    for name, value in rec["fit"]["values"].items():
        lo, hi = prof["scaled"][name]["ci95"]
        assert lo is not None and math.isfinite(lo) and lo <= value <= hi, (name, lo, value, hi)
