"""``docs/human-data.md``'s comparison with published fits ("Against published fits") is what
``bench/published_fits.py`` computes from the sets it states and from the population means' fits of the
refit under the published share (``docs/fits/population_means_published_share.json``), and the sets'
numbers are those the page says their tables print."""

from __future__ import annotations

import csv
import json
import math
import re
from pathlib import Path

import numpy as np
import pytest
from comtest_octave import population_csv
from helpers import SEARCH_REL, bench_script

from posturob_mj.analysis import human_fit, population
from posturob_mj.analysis.loop_response import Evaluator

ROOT = Path(__file__).resolve().parents[1]
PAGE = (ROOT / "docs" / "human-data.md").read_text()


def _section() -> str:
    start = PAGE.index("\n## Against published fits")
    return PAGE[start : PAGE.index("\n## ", start + 1)]


def test_the_page_states_each_sets_numbers_as_the_script_uses_them():
    """Every number of each published set in the script (body, intrinsic terms, delay, weight, gains)
    appears, as printed, in the page's paragraph that cites that set's table: the script computes with
    what the page says was read."""
    bench = bench_script("published_fits")
    text = " ".join(_section().split())
    for name in bench.SETS:
        source = name.split(",")[0]
        i = text.index(source)
        paragraph = text[i : i + 700]
        numbers = set(re.findall(r"\d+(?:\.\d+)?", paragraph))
        s = bench.published(name)
        for key in ("J", "mgh", "passive_stiffness", "passive_damping", "delay_s", "Wp", "kp", "kd"):
            assert f"{s[key]:g}" in numbers, (name, key, s[key])
        assert s["ki"] == 0.0 and "no integral" in paragraph, name


@pytest.fixture(scope="module")
def tables():
    """The script's rows for both eyes conditions (with the subjects' medians), its groups and the
    amplitude table, as ``--markdown`` prints them."""
    data = population.read(population_csv())
    bench = bench_script("published_fits")
    ev = Evaluator()
    groups = {eyes: data.group(eyes) for eyes in bench.EYES}
    rows = {eyes: bench.rows(groups[eyes], ev, eyes, medians=True) for eyes in bench.EYES}
    return bench, groups, rows, bench.amplitude_table(groups, ev)


@pytest.fixture(scope="module")
def table(tables):
    """Eyes closed: the published sets and the means' fits (no medians), as the figure draws them."""
    bench, groups, rows, _ = tables
    return bench, groups["closed"], [r for r in rows["closed"] if "medians" not in r["short"]]


@pytest.mark.slow  # the robot's loop for 12 sets and the amplitude table's 14 DEC forms (about 3 s of CPU)
def test_the_page_holds_the_scripts_tables(tables):
    """The page's three tables are ``bench/published_fits.py --markdown``'s, character for character."""
    bench, groups, rows, amplitude = tables
    for eyes in bench.EYES:
        assert bench.markdown(rows[eyes], groups[eyes], eyes) in PAGE, eyes
    assert amplitude in PAGE


@pytest.mark.slow
def test_the_mean_fits_rows_reproduce_their_recorded_errors(tables):
    """The script's FRFs of the mean fits give back the errors and shares within one SD the file records
    (the same loop, the same population), eyes closed and open: the errors to ``SEARCH_REL`` (the search's
    own forms, after its path, differ from a fresh evaluator's by that much), the fit's error being a mean
    of squares of those FRFs; the shares exactly (counts of 14 bins)."""
    bench, _, rows, _ = tables
    for eyes in bench.EYES:
        ours = [r for r in rows[eyes] if r["set"].startswith("ours") and "medians" not in r["set"]]
        assert len(ours) == len(human_fit.KINDS)
        means = json.loads(bench.MEANS.read_text())[f"eyes_{eyes}"]
        for kind, r in zip(human_fit.KINDS, ours, strict=True):
            assert r["error"] == pytest.approx(means[kind]["error"], rel=SEARCH_REL), (eyes, kind)
            assert list(r["within"]) == means[kind]["within_sd"], (eyes, kind)


def test_the_medians_are_each_parameters_median_over_the_subjects():
    """A median row's set is, parameter by parameter, the median over the subjects' fits of the file
    (``np.median`` of the 49 values, exactly), and names every free parameter of the mean's fit."""
    bench = bench_script("published_fits")
    for eyes in bench.EYES:
        rows = list(csv.DictReader(open(str(bench.SUBJECTS).format(eyes=eyes), newline="")))
        for kind in human_fit.KINDS:
            med = bench.median_values(kind, eyes)
            assert med.pop("n") == 49
            assert set(med) == set(bench.mean_values(kind, eyes)["values"])
            for name, v in med.items():
                want = np.median([float(r[name]) for r in rows if r["controller"] == kind])
                assert v == want, (eyes, kind, name)


def test_the_decs_weight_on_the_joint_is_what_its_dead_zone_leaves():
    """The DEC's proprioceptive weight under a ramp of velocity v is ``min(1, v0/v)`` (its tilt dead zone
    passes ``1 - v0/v``), the independent channel's ``1 - w_vest`` at any ramp; Peterka's PRTS ramps at
    0.2353 deg/s per degree peak to peak (its 242-state sequence's position spans 17 of its 0.25 s
    states of ramp: 1 / 4.25 deg/s per deg), COMTEST's at 0.4444 (to 1e-4 deg/s: the quoted digits)."""
    bench = bench_script("published_fits")
    v0 = 0.003
    assert bench.joint_weight("dec", {"tilt_threshold_rad_s": v0}, 0.006) == pytest.approx(0.5, rel=1e-15)
    assert bench.joint_weight("dec", {"tilt_threshold_rad_s": v0}, 0.001) == 1.0
    assert bench.joint_weight("independent_channel", {"w_vest": 0.8}, 0.001) == pytest.approx(0.2, rel=1e-15)
    per_deg = math.degrees(bench.peterka_ramp_rad_s(1.0))
    assert per_deg == pytest.approx(0.2353, abs=1e-4)
    assert math.degrees(bench.peterka_ramp_rad_s(8.0)) == pytest.approx(8 * per_deg, rel=1e-12)
    assert math.degrees(human_fit.prts_ramp_rad_s(1.0)) == pytest.approx(0.4444, abs=1e-4)


#: How much farther from the mean than our nearer held fit a published set may lie and still be "as near"
#: as ours: half a unit of the page's 2 decimals (the eyes-closed DEC mean, 1.561 SD at 0.5 deg, and Pasma
#: 2017's set, 1.562, both read 1.56).
AS_NEAR_SD = 0.005


@pytest.mark.slow
def test_a_published_set_on_the_robot_lies_outside_the_held_constraints(table):
    """Eyes closed, both published sets on the robot fit the 49 subjects' mean as well as our nearer held
    mean fit or better: Pasma 2018's nearer at both amplitudes, Pasma 2017's nearer at 1 deg and as near
    at 0.5 deg (within :data:`AS_NEAR_SD`); and both lie outside the held constraints: held at the
    published share ``held`` (``human_fit.held_share``, 0.736) of the bounds, these allow a lower gain
    margin of at most 1 / (2 held) = 0.68, where the sets have 0.75-0.76. The page says so; this checks
    both halves from the script's numbers."""
    bench, _, rows = table
    published = [r for r in rows if not r["set"].startswith("ours")]
    ours = [r for r in rows if r["set"].startswith("ours")]
    best_ours = np.min([r["error"] for r in ours], axis=0)
    ev = Evaluator()
    for r in published:
        if r["set"].startswith("Pasma et al. 2018"):
            assert np.all(r["error"] < best_ours), r["set"]
        else:
            assert r["error"][1] < best_ours[1], r["set"]
            assert r["error"][0] < best_ours[0] + AS_NEAR_SD, r["set"]
        held = min(
            human_fit.held_share(k, human_fit.MIN_PHASE_MARGIN_DEG, human_fit.MIN_GAIN_MARGIN, ev)
            for k in human_fit.KINDS
        )
        assert r["robot_margins"][1] > 1.0 / (human_fit.MIN_GAIN_MARGIN * held), r["set"]
