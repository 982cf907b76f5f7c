"""Tests of the lab's population as targets: which subjects and eyes condition ``posturob-mj fit`` takes
from the file, what the file's numbers say about its markers and units, the population fit spread over
processes or a Dask cluster, and the files ``--out`` writes (:mod:`posturob_mj.analysis.population`,
:mod:`posturob_mj.experiments.population_fit`)."""

from __future__ import annotations

import csv
import dataclasses
import json
from pathlib import Path

import numpy as np
import pytest
from comtest_octave import population_csv
from helpers import bench_script

from posturob_mj.analysis import human_fit, population
from posturob_mj.cli import main
from posturob_mj.experiments import curve_fit, population_fit
from posturob_mj.experiments.scenario import Scenario
from posturob_mj.io import toml_files

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def pop():
    return population.read(population_csv())


class _Captured(Exception):
    """Raised by the stand-in fit once it has seen what the command line passed it."""


@pytest.mark.parametrize(
    "who, eyes, expected",
    [
        ("np  BS", "closed", ["np  BS"]),
        ("np  BS, np  CM", "open", ["np  BS", "np  CM"]),
        ("all", "open", True),
        ("mean", "closed", False),
        ("np BS,  np CM ", "open", ["np  BS", "np  CM"]),
    ],
    ids=["one subject", "a list", "all", "the mean alone", "initials with the whitespace collapsed"],
)
def test_cli_passes_the_chosen_subjects_and_eyes_to_the_fit(monkeypatch, tmp_path, who, eyes, expected):
    """``--subjects`` and ``--eyes`` reach :func:`population_fit.fit_population` as the group of that
    eyes condition (all 49 subjects: its mean and SD are the yardstick) and the subjects chosen."""
    seen = {}

    def fake(group, **kw):
        seen.update(eyes=group.eyes, n=len(group.subjects), subjects=kw["subjects"])
        raise _Captured

    monkeypatch.setattr(population_fit, "fit_population", fake)
    args = ["fit", str(population_csv()), "--subjects", who, "--eyes", eyes, "--out", str(tmp_path / "o")]
    with pytest.raises(_Captured):
        main(args)
    assert seen == {"eyes": f"eyes_{eyes}", "n": 49, "subjects": expected}


def test_a_subject_is_named_by_its_identifier_or_with_its_whitespace_collapsed(pop):
    """``"np BS"`` and ``" np   BS"`` name the file's ``"np  BS"`` (the group keeps the file's identifier);
    a name two identifiers collapse to is refused as ambiguous, naming both."""
    for name in ("np  BS", "np BS", " np   BS"):
        assert pop.group("closed", [name]).subjects == ("np  BS",)
    assert pop.identify(["np CM", "np  BS"]) == ("np  CM", "np  BS")
    with pytest.raises(ValueError, match="np X"):
        pop.identify(["np X"])
    twins = population.Population(
        pop.path, {e: dataclasses.replace(g, subjects=("a  b", "a b")) for e, g in pop.groups.items()}
    )
    with pytest.raises(ValueError, match="ambiguous: a  b, a b"):
        twins.identify(["a   b"])
    assert twins.identify(["a b"]) == ("a b",)  # an identifier itself is never ambiguous


def test_one_subject_and_a_list_are_their_rows_of_the_file(pop):
    """A chosen subject's FRFs are that subject's rows of the file, for either eyes condition: the
    gain and phase of the hip at 0.5 deg, first bin, against the CSV's own cells (to the file's
    printed digits, 1e-6 relative)."""
    rows = list(csv.DictReader(population_csv().open()))
    for eyes in ("closed", "open"):
        g = pop.group(eyes, ["np  CM", "np  BS"])
        assert g.subjects == ("np  CM", "np  BS")
        for i, s in enumerate(g.subjects):
            row = next(
                r
                for r in rows
                if r["subject"] == s
                and r["eyes"] == f"eyes_{eyes}"
                and r["marker"] == "hip"
                and float(r["rot_amp_deg"]) == 0.5
            )
            assert abs(g.h[i, 0, 0, 0]) == pytest.approx(float(row["gain_1"]), rel=1e-6)
            assert np.degrees(np.angle(g.h[i, 0, 0, 0])) == pytest.approx(float(row["phase_1"]), rel=1e-6)
    assert not np.allclose(pop.group("closed").h, pop.group("open").h)


@pytest.mark.parametrize("cut", ["truncated", "short", "long"])
def test_a_truncated_or_broken_line_is_refused_naming_its_line(tmp_path, capsys, cut):
    """A file cut off mid-line (a copy interrupted), a line missing fields or with one too many is one
    line naming the file's line and the field counts, exit 2, nothing written (the csv module would pad
    the short line with None and keep the extra field aside)."""
    lines = population_csv().read_text().splitlines()
    fields = lines[4].split(",")
    if cut == "truncated":
        text = "\n".join(lines[:50]) + "\n" + ",".join(fields[:3])
        where, n = 51, 3
    else:
        lines[4] = ",".join(fields[:20] if cut == "short" else [*fields, "9"])
        text, where, n = "\n".join(lines), 5, 20 if cut == "short" else len(fields) + 1
    path = tmp_path / "np.csv"
    path.write_text(text)
    with pytest.raises(ValueError, match=rf"np\.csv:{where}: expected {len(fields)} fields .*, got {n} \("):
        population.read(path)
    out = tmp_path / "out"
    assert main(["fit", str(path), "--no-confirm", "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert f"np.csv:{where}: expected" in err and err.count("\n") == 1 and not out.exists()


def test_the_error_weighs_hip_and_shoulder_together():
    """The fit's error is the RMS over both markers' bins: a model exact on the hip and one SD off on
    every shoulder bin scores sqrt(1/2) (exact but for rounding, 1e-12)."""
    H = np.ones((2, 2, population.NBIN), dtype=complex)
    sd = np.full((2, 2, population.NBIN), 0.5)
    h = H.copy()
    h[:, 1] += 0.5  # the shoulder one SD off
    err, within = human_fit._errors(h, H, sd)
    assert err == pytest.approx([np.sqrt(0.5)] * 2, rel=1e-12)
    assert within == pytest.approx([1.0, 1.0])  # |z| = 1 counts as within one SD


def test_the_files_markers_move_in_phase_at_low_frequency(pop):
    """The evidence in the numbers for the deg/deg reading (docs/human-data.md). At 0.05 Hz the
    shoulder's FRF is in phase with the hip's (median over the subjects of their ratio, both amplitudes:
    within 20 deg; measured -7 to -18 deg), and eyes closed its gain is the hip's within 10 % (0.93-0.97):
    the angles of a body that sways as one segment at low frequency. Read as the markers' displacements
    (``units="cm"``) the same numbers make the trunk lag the legs by 58-150 deg at 0.05 Hz."""
    for eyes in ("closed", "open"):
        r = pop.group(eyes).h[:, :, 1, 0] / pop.group(eyes).h[:, :, 0, 0]  # (49, 2): shoulder / hip
        assert np.all(np.abs(np.degrees(np.median(np.angle(r), axis=0))) < 20.0), eyes
    r = pop.group("closed").h[:, :, 1, 0] / pop.group("closed").h[:, :, 0, 0]
    assert np.all(np.abs(np.median(np.abs(r), axis=0) - 1.0) < 0.10)
    cm = population.read(population_csv(), units="cm")
    for eyes in ("closed", "open"):
        r = cm.group(eyes).h[:, :, 1, 0] / cm.group(eyes).h[:, :, 0, 0]  # trunk / leg angle
        assert np.all(np.degrees(np.median(np.angle(r), axis=0)) < -50.0), eyes


def test_the_files_responses_are_in_space_not_against_the_platform(pop):
    """COMTEST's ``PRTS2012Fuss.m`` subtracts the platform's angle from the response; this file's are
    not so referenced: at 2.2 Hz, where the body's inertia keeps it nearly still in space, a response
    against the platform would have gain near 1, and the file's mean gains are 0.17-0.27 (bound 0.35)."""
    for eyes in ("closed", "open"):
        g = pop.group(eyes)
        assert np.all(np.abs(g.h[:, :, 0, -1]).mean(axis=0) < 0.35)


def _cheap_tasks(group):
    sd = group.sd()
    return [
        ((kind, s), (kind, group.h[i], sd, "joint", dict(human_fit.ROBUST_START[kind]), 1, 1, 0))
        for kind in human_fit.KINDS
        for i, s in enumerate(group.subjects[:1])
    ]


def test_fixed_parameters_are_reported_by_element_where_a_pair_is_freed_in_part():
    """Every parameter a population fit keeps fixed is reported with its value and source; a pair freed in
    part (the DEC's gravity model: the ankle's element free) by its fixed element, the hip's at 1, as
    ``posturob-mj fit``'s report gives it; the independent channel's is fixed at 0 with its source."""
    report = population_fit.fixed_parameters(human_fit.KINDS)
    for kind in human_fit.KINDS:
        assert all(p["source"] for p in report[kind].values())
        assert report[kind] == curve_fit.fixed_report(kind, human_fit.fixed(kind), list(human_fit.FREE[kind]))
        free = {n.partition(".")[0] for n in human_fit.FREE[kind]}
        whole = set(human_fit.fixed(kind)) - free
        assert whole <= set(report[kind]) and not (free & set(report[kind]))
    assert report["dec"]["gravity_compensation.1"]["value"] == 1.0
    assert "gravity_compensation.0" not in report["dec"]
    ic = report["independent_channel"]["gravity_compensation"]
    assert ic["value"] == 0.0 and "Peterka 2002" in ic["source"]


@pytest.mark.slow
def test_a_fit_does_not_depend_on_the_fits_its_process_ran_before(pop):
    """The independent channel's fit of the mean (the population fit's search, cut for time to 3 rounds of
    30 SLSQP iterations and a polish of 30), in a process that has fitted nothing, and again after the
    fits of two subjects (joint and held out): the same parameters, bit for bit. The process's evaluator
    keeps the plant's responses; its cache of linear forms starts again for each fit: a form from a model
    built at another fit's gains agrees with the direct form only to its rounding, and where the cost is
    flat that moves the search (kept across fits, the second fit's ankle kp was 193.6 against 191.3)."""
    group = pop.group("closed")
    sd, start = group.sd(), dict(human_fit.ROBUST_START["independent_channel"])
    population_fit._EVALUATOR.clear()

    def fit(H, what="joint", budget=(30, 3, 30)):  # SLSQP iterations, rounds, polish: a short search
        return population_fit._task("independent_channel", H, sd, what, start, *budget)

    short = (
        population_fit.SUBJECT_ITERATIONS,
        population_fit.SUBJECT_RESTARTS,
        population_fit.SUBJECT_POLISH,
    )

    first = fit(group.mean())
    for i in range(2):
        fit(group.h[i], budget=short)
        fit(group.h[i], "heldout", short)
    again = fit(group.mean())
    assert again.values == first.values
    assert np.array_equal(again.error, first.error)


@pytest.fixture
def integral_free():
    """``human_fit``'s free parameters and ``ROBUST_START`` as the fits with the integral gain free had
    them (``bench/integral_held.py``), for the tests of those fits' starts."""
    with bench_script("integral_held").integral_free():
        yield


#: The eyes-closed mean's held joint fits with the integral gain free (``docs/fits/
#: population_means_integral_free.json``: the refit with the refined grid margins, ``bench/population_refit.py
#: closed``, 2026-12-24 21:41 UTC on 07c1d93), the start of every eyes-closed subject's joint fit then: on
#: the held constraints' boundary (phase margin 22.13 deg and lower gain margin 0.678 bind), where SLSQP
#: alone does not move. (The means of the grid before its refinement lie outside by the refined lower
#: gain margin, the DEC's by 0.0086 of its slack, the independent channel's by 2e-6, so SLSQP moves from
#: them into the constraints: 0.015 and 0.32 of a bound. From the means with no integral SLSQP alone
#: moves np GK's DEC 0.46 of a bound.)
MEAN_CLOSED = {
    kind: rec["values"]
    for kind, rec in json.loads((ROOT / "docs" / "fits" / "population_means_integral_free.json").read_text())[
        "eyes_closed"
    ].items()
}


@pytest.mark.slow
@pytest.mark.parametrize("kind", human_fit.KINDS)
def test_a_subjects_search_leaves_the_means_fit_where_the_subject_asks_for_another(pop, kind, integral_free):
    """np GK eyes closed, joint fit, from the mean's held fit: SLSQP alone (the subjects' rounds without
    their polish, the search before it had one) stays within 1e-3 of every bound of its start (measured:
    2e-4 DEC, 0 independent channel); the subjects' search ends inside the held constraints (the fit's own
    test) at a cost at least 2 lower (measured 127.90 to 118.67 DEC, 142.17 to 133.61 independent channel,
    2026-12-24 22:52 UTC from these means; 131.10 to 122.16 and 140.15 to 127.75 at 12:02 UTC from an
    earlier refit's).
    2 is 2000 times the search's own convergence step (``CONVERGED_COST``) and under a quarter of either
    gain measured: it fails for a search that stays at its start, and for none that gets most of the way."""
    group = pop.group("closed")
    i = group.subjects.index("np  GK")
    H, sd, start = group.h[i], group.sd(), MEAN_CLOSED[kind]

    def fit(polish):
        return population_fit._task(
            kind,
            H,
            sd,
            "joint",
            start,
            population_fit.SUBJECT_ITERATIONS,
            population_fit.SUBJECT_RESTARTS,
            polish,
        )

    def cost(f):  # fit_subject's, over both amplitudes
        return 0.5 * float(np.sum(np.abs((f.h - H) / sd) ** 2))

    stuck, subject = fit(0), fit(population_fit.SUBJECT_POLISH)
    step = max(
        abs(stuck.values[n] - v) / (hi - lo) for n, v in start.items() for lo, hi in [human_fit.FREE[kind][n]]
    )
    assert step <= 1e-3
    assert human_fit.meets_held(stuck) and human_fit.meets_held(subject)
    assert cost(subject) <= cost(stuck) - 2.0


#: The eyes-open mean's held-out DEC fit of an earlier run (``bench/population_refit.py open --means-only``
#: on 69d972e, 2026-12-24 11:47-11:56 UTC): evaluated again in a fresh form cache its least slack reads
#: -2e-8, below the search's tolerance.
MEAN_OPEN_DEC_HELDOUT = {
    "gravity_compensation.0": 1.0975697091834848e-08,
    "kp.0": 827.0470827225339,
    "kd.0": 225.53048004015062,
    "ki.0": 6.746538445235181,
    "kp.1": 46.262667915384185,
    "kd.1": 23.47930826040694,
    "tilt_threshold_rad_s": 0.0017133363826498996,
}


@pytest.mark.slow
def test_a_start_a_rounding_outside_the_constraints_is_searched_from_next_to_it(pop, integral_free):
    """np BS eyes open, the DEC fitted to 0.5 deg alone from the mean's held-out fit, which lies outside the
    held constraints by a rounding (its least slack between -1e-5 and the tolerance ``_FEASIBLE``: -2e-8 by
    the grid it was fitted with, -1.4e-6 by the refined one, whose crossings near the margins are
    interpolated over a finer grid): the population fit's task searches from next to it and ends with a
    0.5 deg error no larger than the start's (1.884 SD; measured 1.874), not from ``ROBUST_START`` (where
    it ended at 2.465, 2026-12-24 12:38 UTC). The error is compared to the start's plus 1e-9, the rounding
    of the same sum. The fit of that run had the ankle's integral gain free and the ``ROBUST_START`` of the
    time, and so has this one."""
    group = pop.group("open")
    i = group.subjects.index("np  BS")
    H, sd, start = group.h[i], group.sd(), MEAN_OPEN_DEC_HELDOUT
    ev = population_fit._evaluator()
    problem = human_fit._Problem.held("dec", H, sd, [0], ev)
    least = float(np.min(problem.cached(problem.scaled(start))[1]))
    assert -1e-5 < least < human_fit._FEASIBLE
    _, h, _ = problem.evaluate(problem.scaled(start))  # the start's FRFs, as the fit computes them
    start_error = float(np.sqrt(np.mean(np.abs((h[0] - H[0]) / sd[0]) ** 2)))
    fit = population_fit._task(
        "dec",
        H,
        sd,
        "heldout",
        start,
        population_fit.SUBJECT_ITERATIONS,
        population_fit.SUBJECT_RESTARTS,
        population_fit.SUBJECT_POLISH,
    )
    assert human_fit.meets_held(fit)
    assert fit.error[0] <= start_error + 1e-9


@pytest.mark.slow
def test_fits_on_every_core_and_on_dask_are_the_serial_ones(pop):
    """One round of one SLSQP iteration (no polish) of each controller on one subject, run in this
    process, on 2 worker processes and on a 2-worker Dask cluster: the same parameters and errors, bit for
    bit (the same deterministic arithmetic in another process)."""
    distributed = pytest.importorskip("distributed")
    tasks = _cheap_tasks(pop.group("closed"))
    serial = dict(population_fit._run_tasks(tasks, 1, None, None))
    spread = dict(population_fit._run_tasks(tasks, 2, None, None))
    with distributed.LocalCluster(
        n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None
    ) as cluster:
        dask = dict(population_fit._run_tasks(tasks, 1, cluster.scheduler_address, None))
    assert serial and set(serial) == set(spread) == set(dask)  # every fit, in each way
    for key, fit in serial.items():
        for other in (spread[key], dask[key]):
            assert other.values == fit.values
            assert np.array_equal(other.error, fit.error)


@pytest.mark.slow
def test_cli_out_writes_population_csv_and_the_mean_dec_as_an_experiment(monkeypatch, tmp_path, capsys):
    """``fit CSV --subjects A,B --eyes open --out DIR``: DIR/population.csv has one row per subject and
    controller with every column, DIR/mean/fitted.toml is an experiment that loads, runs COMTEST's PRTS
    and carries the DEC fitted to the mean. Each fit is cut to one round of one SLSQP iteration here (the
    files are under test, not the optimum)."""
    task = population_fit._task
    monkeypatch.setattr(population_fit, "_task", lambda *a: task(*a[:5], 1, 1, 0))
    out = tmp_path / "pop"
    args = ["fit", str(population_csv()), "--subjects", "np  BS,np  CM", "--eyes", "open"]
    assert main([*args, "--no-confirm", "--workers", "1", "--out", str(out)]) == 0
    rows = list(csv.DictReader((out / "population.csv").open()))
    assert [(r["subject"], r["controller"]) for r in rows] == [
        (s, k) for s in ("np  BS", "np  CM") for k in human_fit.KINDS
    ]
    assert all(r["eyes"] == "eyes_open" for r in rows)
    assert list(rows[0]) == list(population_fit.COLUMNS)
    data = toml_files.read_toml(out / "mean" / "fitted.toml")
    assert data["controller"]["type"] == "dec"
    assert data["stimulus"]["tilt"]["type"] == "prts"
    scenario = Scenario.from_toml(out / "mean" / "fitted.toml")
    written = json.loads((out / "population.json").read_text())
    mean_dec = written["summary"]["mean"]["dec"]["values"]
    assert written["fixed"] == population_fit.fixed_parameters(human_fit.KINDS)
    expected = human_fit.build("dec", mean_dec)
    spec = scenario.controller
    assert spec.type == "dec"
    assert np.allclose(spec.kwargs["kp"], expected.kp, rtol=1e-9)  # written with repr's digits
    assert np.allclose(spec.kwargs["kd"], expected.kd, rtol=1e-9)
    capsys.readouterr()
