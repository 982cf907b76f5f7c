"""The profile-likelihood intervals of the population means under the held share, as
``docs/human-data.md`` (*The population means' intervals*) quotes them, are the files the command it shows
wrote (``bench/population_mean_intervals.py ... --scaled-only``, ``docs/fits/population_profile_<eyes>_<kind>
.json``; with ``--held-out``, the means' fits to 0.5 deg alone, ``population_profile_heldout_<eyes>_<kind>
.json``): each parameter's fitted value, interval scaled by the misfit, its ends, its inner fits' stops and
the verdict of :func:`posturob_mj.analysis.profile.verdict` on it."""

from __future__ import annotations

import json
import math
from pathlib import Path

import pytest
from helpers import QUOTED_REL, bench_script, numbers_in, quoted_section, table_row

from posturob_mj.analysis import human_fit, profile

ROOT = Path(__file__).resolve().parents[1]
PAGE = (ROOT / "docs" / "human-data.md").read_text()
FILES = sorted((ROOT / "docs" / "fits").glob("population_profile_*.json"))
REL = QUOTED_REL  # the page quotes 4 significant digits


def _section(path: Path) -> str:
    """The page's text about ``path``: from the paragraph naming it to the next bold heading or section."""
    return quoted_section(PAGE, f"docs/fits/{path.name}")


def test_there_are_profiles_to_check():
    """The page's section quotes profiles (with none, the parametrized test below would check nothing)."""
    assert FILES, "no docs/fits/population_profile_*.json"


@pytest.mark.parametrize("path", FILES, ids=[p.stem for p in FILES])
def test_the_page_quotes_the_profiles(path):
    """Every parameter's row is the file's, to the page's 4 significant digits (:data:`REL`), its inner
    fits' stops the file's, and its verdict :func:`~posturob_mj.analysis.profile.verdict`'s on the file's
    interval, with the inner fits at their round cap held outside it."""
    bench = bench_script("population_mean_intervals")
    rec = json.loads(path.read_text())
    section = _section(path)
    prof = rec["profile"]
    assert prof["steps"]["plain"] is False  # the page reads the scaled interval only
    for name, value in rec["fit"]["values"].items():
        cells = table_row(section, f"`{name}`")
        assert numbers_in(cells[1]) == pytest.approx([value], rel=REL, abs=1e-12), cells
        sc, run = prof["scaled"][name], prof["runs"][name]
        lo, hi = (math.nan, math.nan) if sc["ci95"][0] is None else sc["ci95"]
        if math.isfinite(lo):
            assert numbers_in(cells[2]) == pytest.approx([lo, hi], rel=REL, abs=1e-12), cells
        else:
            assert cells[2] == "empty", cells
        assert cells[3] == "/".join(sc["ends"]), cells
        iv = profile.Interval(lo, hi, *sc["ends"])
        outside = bench.n_capped_outside(run, iv)
        want = [run["n_unconverged"], outside, run["n_no_point"], run["n_unmoved"], run["n_fits"]]
        assert numbers_in(cells[4]) == want, cells
        boot = rec.get("bootstrap", {}).get("ci95", {}).get(name)
        if boot:
            assert numbers_in(cells[5]) == pytest.approx(boot, rel=REL, abs=1e-12), cells
        else:
            assert cells[5] == "-", cells  # no bootstrap in the file: the page quotes none
        bound = human_fit.FREE[rec["kind"]][name]
        deltas = [(v, d - prof["p_min"]) for v, d in prof["points"][name]]
        rough = profile.rough(deltas, prof["thresholds"][1])
        assert cells[6] == profile.verdict(iv, bound, outside, rough), cells


@pytest.mark.parametrize("path", FILES, ids=[p.stem for p in FILES])
def test_the_profiles_hold_their_fit(path):
    """Each scaled interval contains the fitted value (its points start there), and the file's -2 log L
    is 4 N times the cost (``analysis/profile.py``: the mean's error is the SD over sqrt(N))."""
    rec = json.loads(path.read_text())
    assert rec["fit"]["m2ll"] == pytest.approx(4.0 * rec["n_subjects"] * rec["fit"]["cost"], rel=1e-12)
    for name, iv in rec["profile"]["scaled"].items():
        lo, hi = iv["ci95"]
        if lo is not None and math.isfinite(lo):
            assert lo <= rec["fit"]["values"][name] <= hi, (name, lo, hi)


@pytest.mark.parametrize("path", FILES, ids=[p.stem for p in FILES])
def test_the_profiles_are_of_the_tabled_means(path):
    """Each profile is of the mean's fit the page's means table quotes
    (``docs/fits/population_means_published_share.json``, the refit's ``summary.mean``): the same search
    of the same mean, on an empty form cache in both processes, so the same values. rel 1e-12: JSON keeps
    a float64 exactly, so they are equal; any other fit of the mean (the DEC's other start's minimum, a
    search with other budgets) differs from it from the fourth digit on. A held-out profile's fit is the
    refit's held-out mean, whose values that file does not keep: its error at the 1 deg it predicts is
    the same to 0.01 SD, and it started from the joint profile's fit. The refit's held-out means were
    searched on the form cache of before 7ad50a9; the same search on the mended cache ends within 0.002
    SD of them (``docs/human-data.md``, *The form cache's slopes at gains near 0*: 2.136 against 2.138
    eyes closed), and the other minima the held-out starts reach lie 0.09 SD or more away (eyes closed
    2.049 against 2.138, eyes open 3.39 against 2.64), so 0.01 SD tells the same mean's fit from
    another."""
    means = json.loads((ROOT / "docs" / "fits" / "population_means_published_share.json").read_text())
    rec = json.loads(path.read_text())
    tabled = means[f"eyes_{rec['eyes']}"][rec["kind"]]
    if rec.get("amplitudes_deg", [0.5, 1.0]) == [0.5]:
        assert rec["fit"]["error"][1] == pytest.approx(tabled["heldout_error_1deg"], abs=0.01)
        joint = json.loads((ROOT / rec["start_from"]).read_text())
        assert rec["start_from"] == f"docs/fits/population_profile_{rec['eyes']}_{rec['kind']}.json"
        assert joint["fit"]["values"] in [s["start"] for s in rec["starts"]]
    else:
        assert rec["fit"]["values"] == pytest.approx(tabled["values"], rel=1e-12, abs=1e-15)
