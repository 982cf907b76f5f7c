"""Profile-likelihood intervals (analysis/profile.py) on a target the model makes exactly."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from posturob_mj.analysis import human_fit, profile
from posturob_mj.control.independent_channel import IndependentChannel


@pytest.mark.slow
def test_the_profile_interval_holds_the_truth_and_is_narrow():
    """The target is the independent channel's own FRF at ROBUST_START (inside the held constraints),
    with an SD of 0.5 in every bin, as a mean of 49: the fit from the truth stays there, and the profile
    interval of w_vest (the weight a tilt response identifies, outside the loop; at ROBUST_START on its
    lower bound, 0) holds the truth and is finite and narrow: a few hundredths of its range 0-1, not
    orders of magnitude."""
    kind = IndependentChannel.NAME
    ev = human_fit.Evaluator()
    truth = dict(human_fit.ROBUST_START[kind])
    ctrls = human_fit.regimes(kind, truth, human_fit.AMPLITUDES_DEG)
    H = np.stack([ev.frf(ev.form(c)) for c in ctrls[:2]])
    sd = np.full(H.shape, 0.5)
    fit = human_fit.fit_subject(H, sd, kind, evaluator=ev, start=truth, max_nfev=5)
    assert human_fit.meets_held(fit)
    p = profile.profile(H, sd, 49, fit, names=["w_vest"], evaluator=ev)
    iv = p.intervals["w_vest"]
    assert iv.lo <= truth["w_vest"] <= iv.hi
    # Exact target: the misfit is the search's residual only (measured 1e-9).
    assert p.misfit < 0.01
    assert 0.0 < iv.hi - iv.lo < 0.05  # 5 % of w_vest's range
    assert all(e in ("likelihood", "constraint", "bound") for e in (iv.lo_end, iv.hi_end))
    # Every profile point inside the interval is within the threshold; the next ones out are beyond it.
    for v, d in p.points["w_vest"]:
        if iv.lo <= v <= iv.hi:
            assert d <= profile.CHI2_1_95 + 1e-9
    outside = [d for v, d in p.points["w_vest"] if v < iv.lo or v > iv.hi]
    assert outside and all(d > profile.CHI2_1_95 or math.isinf(d) for d in outside)


#: The inner fits of the two tests below: one round of SLSQP each, no polish, two bisections, the scaled
#: threshold only, the trunk's ``kp.1`` (what the profile reads of them is under test, not the optimum).
_CUT = {"names": ["kp.1"], "restarts": 1, "polish": 0, "bisections": 2, "plain": False}


def _off_target():
    """The independent channel's FRF at ROBUST_START with its gains 5 % higher, an SD of 0.05 (the misfit
    of a fit well above 1 at N = 1), the fit to it from ROBUST_START, and the evaluator."""
    kind = IndependentChannel.NAME
    ev = human_fit.Evaluator()
    truth = dict(human_fit.ROBUST_START[kind])
    ctrls = human_fit.regimes(kind, truth, human_fit.AMPLITUDES_DEG)
    H = 1.05 * np.stack([ev.frf(ev.form(c)) for c in ctrls[:2]])
    sd = np.full(H.shape, 0.05)
    return H, sd, human_fit.fit_subject(H, sd, kind, evaluator=ev, start=truth, max_nfev=20, restarts=2), ev


@pytest.mark.slow
def test_one_subject_s_scaled_interval_does_not_depend_on_n():
    """A subject's FRF is profiled with N = 1 (``bench/population_mean_intervals.py --subject``): the
    interval scaled by the misfit is the same as at N = 49 wherever the misfit is above 1 at both, as the
    module says, since every point, threshold and step then scales with N alike (:func:`_off_target`,
    :data:`_CUT`). Equal to 1e-9 relative: the same inner fits, their -2 log L 49 times larger."""
    H, sd, fit, ev = _off_target()
    one, many = (profile.profile(H, sd, n, fit, evaluator=ev, **_CUT) for n in (1, 49))
    assert one.misfit > 1.0
    a, b = one.scaled["kp.1"], many.scaled["kp.1"]
    assert math.isfinite(a.lo) and a.hi > a.lo
    assert (a.lo, a.hi) == pytest.approx((b.lo, b.hi), rel=1e-9)
    assert (a.lo_end, a.hi_end) == (b.lo_end, b.hi_end)


@pytest.mark.slow
def test_an_inner_fit_that_saw_no_point_inside_reads_outside(monkeypatch):
    """An inner fit whose search saw no point inside the constraints it aims at (``no point inside``)
    is read as outside them (``inf``), as the profile counts it, even where its end meets the margins
    themselves (``meets_held``): here every inner fit above the fitted ``kp.1`` is marked so, and its
    ends met the margins, so the points above read ``inf``, the interval's upper end is the constraints'
    and the count of such fits is the number of those points (:func:`_off_target`, :data:`_CUT`)."""
    H, sd, fit, ev = _off_target()
    real, marked = human_fit.fit_subject, []

    def fit_subject(*args, hold, **kwargs):
        inner = real(*args, hold=hold, **kwargs)
        if hold["kp.1"] > fit.values["kp.1"]:
            marked.append(human_fit.meets_held(inner))
            return dataclasses.replace(inner, stop="no point inside")
        return inner

    monkeypatch.setattr(human_fit, "fit_subject", fit_subject)
    p = profile.profile(H, sd, 1, fit, evaluator=ev, **_CUT)
    above = [d for v, d in p.points["kp.1"] if v > fit.values["kp.1"]]
    assert marked and all(marked)
    assert above and all(math.isinf(d) for d in above)
    assert p.scaled["kp.1"].hi_end == "constraint"
    assert p.runs["kp.1"][3] == len(marked) == len(above)


@pytest.mark.parametrize("n", [0, 1.5, -1])
def test_the_profile_refuses_a_mean_of_no_whole_number_of_subjects(n):
    with pytest.raises(ValueError, match="n_subjects"):
        profile.profile(np.zeros((2, 2, 11)), np.ones((2, 2, 11)), n, None)


@pytest.mark.slow
def test_the_population_fit_reports_the_mean_s_profile_intervals(monkeypatch):
    """fit_population(profile=...) puts the mean's profile intervals into the summary (population.json):
    finite, of positive width, holding the fitted value, with the misfit. The mean's fit is cut to one
    round of 30 SLSQP iterations without the polish here (with 2, as the inner fits, it stops far from the
    optimum, and the profile's least point, found away from it, is then the whole interval), each of the
    profile's inner fits to one round of 2, with two bisections of each crossing (the report is under
    test, not the optimum)."""
    import functools

    from comtest_octave import population_csv

    from posturob_mj.analysis import population
    from posturob_mj.experiments import population_fit

    group = population.read(population_csv()).group("closed")
    task = population_fit._task
    monkeypatch.setattr(population_fit, "_task", lambda *a: task(*a[:5], 30, 1, 0))
    cut = functools.partial(profile.profile, max_nfev=2, restarts=1, polish=0, bisections=2)
    monkeypatch.setattr(population_fit.profile_intervals, "profile", cut)
    result = population_fit.fit_population(
        group, kinds=(IndependentChannel.NAME,), subjects=False, profile=("w_vest",), workers=1
    )
    entry = population_fit.summary(result)["mean"][IndependentChannel.NAME]
    p = entry["profile"]
    lo, hi = p["parameters"]["w_vest"]["ci95_scaled"]
    assert math.isfinite(lo) and math.isfinite(hi) and lo < hi
    assert lo <= entry["values"]["w_vest"] <= hi
    assert p["misfit"] > 1.0  # the model does not describe the mean to its error (measured ~190)
    assert set(p["parameters"]) == {"w_vest"}
    # Each inner fit stops one way; those at their one-round cap say where they were held.
    w = p["parameters"]["w_vest"]
    n_fits, n_cap, n_unmoved, n_no_point = w["runs"]
    assert n_cap + n_unmoved + n_no_point <= n_fits and len(w["capped"]) == n_cap
    iv = profile.Interval(lo, hi, *w["ends_scaled"])
    # Measured: 8 of 17 at the cap, two of them held below the scaled interval: not quotable.
    assert profile.capped_outside(iv, w["capped"]) > 0 and w["verdict"] == "not quotable"


def test_an_inner_fit_from_outside_the_constraints_starts_on_the_way_to_its_start():
    """A start outside the held constraints (the independent channel's ``ROBUST_START`` with its ankle
    ``kp`` 20 % lower, on the eyes-closed mean: the held lower gain margin excludes it from about 15 %):
    with no search (0 rounds), ``fit_subject`` stands at ``ROBUST_START``; with ``near_start`` (the
    profile's inner fits) at a point inside the constraints on the segment from it to the start, strictly
    between them in ``kp.0`` and equal in every other parameter (to 1e-9: the scaling of the search and
    back)."""
    from comtest_octave import population_csv

    from posturob_mj.analysis import population

    group = population.read(population_csv()).group("closed")
    kind = IndependentChannel.NAME
    robust = dict(human_fit.ROBUST_START[kind])
    start = dict(robust, **{"kp.0": 0.8 * robust["kp.0"]})
    kw = {"start": start, "restarts": 0, "polish": 0}
    far = human_fit.fit_subject(group.mean(), group.sd(), kind, **kw)
    near = human_fit.fit_subject(group.mean(), group.sd(), kind, near_start=True, **kw)
    assert far.values == pytest.approx(robust, abs=1e-9)
    assert human_fit.meets_held(near)
    assert start["kp.0"] < near.values["kp.0"] < robust["kp.0"]
    others = {n: v for n, v in near.values.items() if n != "kp.0"}
    assert others == pytest.approx({n: robust[n] for n in others}, abs=1e-9)


@pytest.mark.slow
def test_an_inner_fit_held_where_the_robust_start_is_outside_finds_its_way_in():
    """The eyes-closed mean's independent channel (``docs/fits/population_means_published_share.json``,
    on the held constraints' boundary) with ``w_vest`` held 0.001 higher, as a profile's first step
    holds it: its warm start (the fit's other values) lies just outside the held constraints (a slack of
    -5e-4) and so does ``ROBUST_START`` with that ``w_vest`` (-0.3). The inner fit searches from the
    warm start and ends inside them, converged, within the profile's plain threshold (3.84 in -2 log L)
    of the fit's cost; it went to ``ROBUST_START`` before and found no point inside (every point of this
    profile read ``inf``)."""
    import json
    from pathlib import Path

    from comtest_octave import population_csv

    from posturob_mj.analysis import population

    group = population.read(population_csv()).group("closed")
    H, sd, n = group.mean(), group.sd(), len(group.subjects)
    kind = IndependentChannel.NAME
    means = Path(__file__).resolve().parents[1] / "docs" / "fits" / "population_means_published_share.json"
    values = json.loads(means.read_text())["eyes_closed"][kind]["values"]
    ev = human_fit.Evaluator()
    fit = human_fit.fit_subject(H, sd, kind, start=values, evaluator=ev, restarts=0, polish=0)
    assert human_fit.meets_held(fit)  # the file's fit, evaluated again: inside
    held = {"w_vest": values["w_vest"] + 0.001}
    kw = {"evaluator": ev, "max_nfev": 15, "restarts": 3, "polish": 30, "near_start": True}
    inner = human_fit.fit_subject(H, sd, kind, start=values, hold=held, **kw)
    assert human_fit.meets_held(inner) and inner.converged, inner.stop
    cost = [0.5 * float(np.sum(np.abs((f.h - H) / sd) ** 2)) for f in (fit, inner)]
    assert 4.0 * n * (cost[1] - cost[0]) < profile.CHI2_1_95, cost


@pytest.mark.parametrize(
    "deltas, expected",
    [
        ([(0.0, 50.0), (1.0, 0.0), (2.0, 30.0), (3.0, 900.0)], False),
        ([(0.0, 100.0), (1.0, 900.0), (2.0, 0.0), (3.0, 40.0)], True),
        ([(0.0, 0.0), (1.0, 700.0), (2.0, 650.0)], False),
        ([(0.0, 0.0), (1.0, math.inf), (2.0, 20.0)], True),
    ],
    ids=["rising both ways", "falls by 800 going out", "falls by 50", "a point outside, then inside"],
)
def test_a_profile_is_rough_where_it_falls_going_out_by_more_than_the_threshold(deltas, expected):
    """:func:`~posturob_mj.analysis.profile.rough` at a threshold of 682 (the eyes-closed means' scaled
    one): a fall of 50 going out is the search's tolerance, one of 800 (or from outside the constraints
    back inside) says the inner fits ended in different minima."""
    assert profile.rough(deltas, 682.0) is expected


def test_an_inner_fit_that_saw_no_point_inside_is_searched_again_from_farther_out():
    """One side's points at 1-4 from the fit at 0: the inner fit at 2 found no point inside the
    constraints where the one at 3 did, so it is searched again from 3's values (and reads 30 there); the
    one at 4 has no farther point to start from and stays outside; one at -1, searched again and still
    outside, stays ``inf``."""
    calls = []

    def m2ll(name, value, start):
        calls.append((value, start))
        return (30.0, "from 3") if value == 2.0 else (math.inf, None)

    pts = [(3.0, 50.0, "v3"), (1.0, 10.0, "v1"), (4.0, math.inf, None), (2.0, math.inf, None)]
    out = profile._backfill(m2ll, "x", 0.0, pts)
    assert [(v, d) for v, d, _ in out] == [(1.0, 10.0), (2.0, 30.0), (3.0, 50.0), (4.0, math.inf)]
    assert calls == [(2.0, "v3")]
    calls.clear()
    out = profile._backfill(m2ll, "x", 0.0, [(-1.0, math.inf, None), (-2.0, 80.0, "v-2")])
    assert [(v, d) for v, d, _ in out] == [(-1.0, math.inf), (-2.0, 80.0)] and calls == [(-1.0, "v-2")]


def test_only_the_capped_inner_fits_outside_an_interval_count():
    """An inner fit at its round cap reads an upper bound of the profile: held inside the interval it
    leaves the interval at least as wide as read; held outside it, it could hide a wider one. An empty
    interval counts them all."""
    iv = profile.Interval(0.72, 0.98, "likelihood", "likelihood")
    assert profile.capped_outside(iv, []) == 0
    assert profile.capped_outside(iv, [0.72, 0.8, 0.98]) == 0  # the ends are inside
    assert profile.capped_outside(iv, [0.7, 0.8, 0.99]) == 2
    assert profile.capped_outside(profile.Interval(math.nan, math.nan, "empty", "empty"), [0.8]) == 1


@pytest.mark.parametrize(
    "iv, n_capped_outside, is_rough, expected",
    [
        (profile.Interval(0.72, 0.98, "likelihood", "likelihood"), 0, False, "identified"),
        (profile.Interval(0.72, 0.98, "likelihood", "likelihood"), 1, False, "not quotable"),
        (profile.Interval(0.72, 0.98, "likelihood", "likelihood"), 0, True, "not quotable"),
        (profile.Interval(0.05, 0.98, "likelihood", "likelihood"), 0, False, "not identified"),
        (profile.Interval(0.0, 0.04, "bound", "likelihood"), 0, False, "at its bound"),
        (profile.Interval(0.0, 0.36, "bound", "likelihood"), 0, False, "not identified"),
        (profile.Interval(math.nan, math.nan, "empty", "empty"), 0, False, "not identified"),
        (profile.Interval(0.2, 0.98, "another start", "likelihood"), 0, False, "not quotable"),
    ],
    ids=["identified", "cap", "rough", "factor 20", "at its bound", "bound, wide", "empty", "not its end"],
)
def test_the_verdict_rule(iv, n_capped_outside, is_rough, expected):
    """:func:`~posturob_mj.analysis.profile.verdict` on a parameter of range 0-1 (``docs/human-data.md``,
    *The population means' intervals*, states the rule)."""
    assert profile.verdict(iv, (0.0, 1.0), n_capped_outside, is_rough) == expected
