"""The ankle's integral gain of the population mean's fits (``docs/human-data.md``, *The integral gain
held at its cited values*): why its profile ends at about 6 N m/(rad s), and what holding it at a cited
value costs (``bench/integral_held.py``'s record, ``docs/fits/population_integral_held_closed.json``)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from comtest_octave import population_csv
from helpers import SEARCH_REL, bench_script

from posturob_mj.analysis import fit, human_fit, population
from posturob_mj.analysis.loop_response import Evaluator

ROOT = Path(__file__).resolve().parents[1]
FITS = ROOT / "docs" / "fits"
PAGE = ROOT / "docs" / "human-data.md"
EYES = ("closed", "open")


@pytest.mark.parametrize("kind", human_fit.KINDS)
def test_a_small_integral_adds_a_slow_real_mode_that_no_integral_does_not_have(kind):
    """At the shipped eyes-closed mean's other parameters, an integral gain of 1 N m/(rad s) adds a real
    closed-loop mode slower than the 0.02 1/s that the fits ask of real modes (``fit._REAL_MODE_FLOOR``):
    ``decay_excess`` > 0, so the fit's constraint excludes it. Its decay grows about in proportion to the
    gain (the rate at 4 is 3.5-4.5 times the rate at 1), and with no integral there is no such mode: every
    mode meets its floor (``decay_excess`` < 0). So the profile's lower end (6.2 eyes closed) is that
    floor's, and no integral, the cited value, is a separate point the profile did not step to."""
    values = bench_script("population_means").means("closed")[kind]["values"]
    ev = Evaluator()

    def margins_and_slowest(ki):
        ctrl = human_fit.margin_controllers(kind, dict(values, **{"ki.0": ki}))[0]
        form = ev.form(ctrl)
        return ev.margins(form), -float(np.max(ev.poles(form).real))

    none, _ = margins_and_slowest(0.0)
    small, rate_1 = margins_and_slowest(1.0)
    _, rate_4 = margins_and_slowest(4.0)
    assert none.stable and none.decay_excess < 0.0
    assert small.stable and small.decay_excess > 0.0
    assert rate_1 < fit._REAL_MODE_FLOOR and 3.5 < rate_4 / rate_1 < 4.5


@pytest.mark.parametrize("eyes", EYES)
def test_the_pages_table_is_the_records(eyes):
    held = bench_script("integral_held")
    record = FITS / f"population_integral_held_{eyes}.json"
    assert held.markdown(json.loads(record.read_text())) in PAGE.read_text()


@pytest.mark.parametrize("eyes", EYES)
def test_the_records_fits_hold_the_cited_values_and_score_what_it_says(eyes):
    """Every held fit has ``ki.0`` exactly at its cited value (0 or 77), lies inside the held constraints,
    and its parameters give back the recorded errors on the lab's mean (``SEARCH_REL``: the search's form
    cache) and its recorded cost (``human_fit.search_cost``)."""
    held, means = bench_script("integral_held"), bench_script("population_means")
    data = json.loads((FITS / f"population_integral_held_{eyes}.json").read_text())
    group = population.read(population_csv()).group(data["eyes"])
    assert data["eyes"] == eyes
    ev = Evaluator()
    assert {(r["kind"], r["ki.0"]) for r in data["fits"]} == {
        (k, v) for k in human_fit.KINDS for v in held.CITED
    }
    for r in data["fits"]:
        assert r["values"]["ki.0"] == r["heldout_values"]["ki.0"] == r["ki.0"]
        assert r["meets_held"] and r["heldout_meets_held"]
        err, within = human_fit._errors(means.frf(r["kind"], r["values"], ev), group.mean(), group.sd())
        np.testing.assert_allclose(err, r["error"], rtol=SEARCH_REL)
        np.testing.assert_allclose(within, r["within_sd"], rtol=SEARCH_REL)
        assert human_fit.search_cost(r["error"]) == pytest.approx(r["cost"], rel=1e-12)


@pytest.mark.parametrize("eyes", EYES)
def test_the_subjects_table_is_the_records_and_the_files_with_the_integral_free(eyes):
    """The page's comparison of the subjects' fits with no integral and with the integral free is
    ``markdown_subjects`` of the record (which reads the per-subject file of the fits with it free)."""
    held = bench_script("integral_held")
    record = FITS / f"population_eyes_{eyes}_no_integral.json"
    assert held.markdown_subjects(json.loads(record.read_text())) in PAGE.read_text()


@pytest.mark.parametrize("eyes", EYES)
def test_the_subjects_fits_have_no_integral_and_score_what_the_record_says(eyes):
    """All 49 subjects per controller, each joint fit with ``ki.0`` exactly 0 and inside the held
    constraints; every fifth subject's recorded errors are its parameters' on its own FRF
    (``SEARCH_REL``, as above; the SD is the group's)."""
    means = bench_script("population_means")
    data = json.loads((FITS / f"population_eyes_{eyes}_no_integral.json").read_text())
    assert data["eyes"] == eyes
    group = population.read(population_csv()).group(data["eyes"])
    ev = Evaluator()
    for kind, subjects in data["subjects"].items():
        assert sorted(subjects) == sorted(group.subjects), kind
        assert all(r["values"]["ki.0"] == 0.0 and r["meets_held"] for r in subjects.values()), kind
        for who in group.subjects[::5]:
            r = subjects[who]
            h = means.frf(kind, r["values"], ev)
            err, _ = human_fit._errors(h, group.h[group.subjects.index(who)], group.sd())
            np.testing.assert_allclose(err, r["error"], rtol=SEARCH_REL, err_msg=f"{kind} {who}")
