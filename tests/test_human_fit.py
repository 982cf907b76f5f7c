"""Tests of the population targets (:mod:`posturob_mj.analysis.population`), the robust fits of
:mod:`posturob_mj.analysis.human_fit` and ``posturob-mj fit POPULATION.csv``."""

from __future__ import annotations

import csv
import math

import numpy as np
import pytest
from comtest_octave import population_csv

from posturob_mj.analysis import comtest, human_fit, margin_bounds, population, prediction
from posturob_mj.analysis.frf import COMTEST_PRTS_BINS
from posturob_mj.cli import main
from posturob_mj.control import stability
from posturob_mj.control.controllers import _gravity_stiffness
from posturob_mj.physics.parameters import Parameters


def test_population_file_reads_as_49_subjects_in_two_conditions():
    pop = population.read(population_csv())
    for eyes in ("closed", "open"):
        g = pop.group(eyes)
        assert len(g.subjects) == 49 and g.h.shape == (49, 2, 2, 11)
    # The README's figures of the file: eyes closed, peak-bin mean gain of the hip 3.65 at 0.5 deg
    # (of the mean gains, not the gain of the complex mean), to its printed 3 digits.
    g = pop.group("closed")
    assert np.max(np.abs(g.h[:, 0, 0]).mean(axis=0)) == pytest.approx(3.65, abs=0.005)
    assert pop.group("closed", [g.subjects[3]]).h.shape == (1, 2, 2, 11)


@pytest.mark.parametrize(
    "edit, match",
    [
        (lambda r: r.update(gain_3="abc"), "gain_3"),
        (lambda r: r.update(eyes="eyes_half"), "eyes"),
        (lambda r: r.update(rot_amp_deg="2"), "rot_amp_deg"),
    ],
    ids=["not a number", "unknown eyes", "unknown amplitude"],
)
def test_bad_population_file_names_line_and_column(tmp_path, edit, match):
    rows = list(csv.DictReader(population_csv().open()))
    edit(rows[5])
    path = tmp_path / "pop.csv"
    with path.open("w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)
    with pytest.raises(ValueError, match=rf"pop.csv:7: {match}"):
        population.read(path)


def test_unknown_subject_is_named():
    pop = population.read(population_csv())
    with pytest.raises(ValueError, match="nobody"):
        pop.group("closed", ["nobody"])


@pytest.mark.parametrize("kind", human_fit.KINDS)
def test_evaluator_frf_is_the_prediction_modules(evaluator, kind):
    """The fit's fast FRF is :func:`posturob_mj.analysis.prediction.predict_frf` of the leg and the
    trunk in space, to rounding (1e-12: the same arithmetic in another order)."""
    f = comtest._PRTS_HARMONICS / comtest.PRTS_PERIOD_S
    cycle = comtest.prts_stimulus()[:2000]
    power = np.abs(np.fft.fft(cycle)[comtest._PRTS_HARMONICS]) ** 2
    regimes = human_fit.regimes(kind, human_fit.ROBUST_START[kind], (0.5, 1.0))
    assert len(regimes) >= 1
    for ctrl in regimes:
        loop = prediction.closed_loop(ctrl)
        ref = [
            prediction.predict_frf(loop, f, power, bins=COMTEST_PRTS_BINS, response=r)
            for r in ("leg_in_space", "trunk_in_space")
        ]
        assert np.allclose(evaluator.frf(ctrl.linear_form(evaluator.params)), ref, rtol=1e-12, atol=1e-14)


def _defaults(kind: str) -> dict:
    """The class's default free values; for the independent channel, whose fits fix its gravity model at 0
    (the class's default is 1), with that model's static stiffness added to ``kp`` instead, so that the
    loop stands."""
    values = human_fit.start_values(kind)
    if kind == "independent_channel":
        ka, kb = _gravity_stiffness(Parameters())  # the gravity stiffness above each joint
        values["kp.0"] += ka
        values["kp.1"] += kb
    return values


@pytest.mark.slow
@pytest.mark.parametrize("kind", human_fit.KINDS)
def test_grid_margins_agree_with_the_exact_ones(evaluator, kind):
    """On the 400-point grid (linear interpolation between points 1.5 % apart) the margins agree with
    :func:`posturob_mj.control.stability.analyze` (Brent-refined on 20000 points): phase margin to
    0.05 deg, gain margins to 0.5 %, delay margin to 0.2 ms, at the robust start and at the class's
    default gains (for the independent channel, whose fits fix its gravity model at 0, with the model's
    static stiffness in its ``kp``)."""
    for values in (human_fit.ROBUST_START[kind], _defaults(kind)):
        ctrl = human_fit._margin_regimes(kind, human_fit.regimes(kind, values, (0.5, 1.0)))[0]
        grid = evaluator.margins(ctrl.linear_form(evaluator.params))
        exact = stability.analyze(ctrl)
        assert grid.stable == exact.stable
        assert grid.phase_margin_deg == pytest.approx(exact.phase_margin_deg, abs=0.05)
        assert grid.gain_margin_upper == pytest.approx(exact.gain_margin_upper, rel=5e-3)
        assert grid.gain_margin_lower == pytest.approx(exact.gain_margin_lower, rel=5e-3)
        assert grid.delay_margin_s == pytest.approx(exact.delay_margin_s, abs=2e-4)


def test_lower_gain_margin_where_a_real_pole_crosses_at_zero_with_an_integrator(evaluator):
    """A loop the subjects' searches visit (an independent channel with ``ki.0`` 65): a real pole crosses
    s = 0 at a torque gain of 0.742 (the hip's static stiffness), where the ankle's integrator makes the
    return ratio infinite, so no grid sees the crossing (it reported 0.6285). The margin is where the
    poles cross: the loop falls at 0.98 of it and stands at 1.02 (2 %: the Padé poles' crossing gain and
    the exact sampled loop's agree to 1e-4 here), the sampled loop's poles (z-plane) included."""
    values = {
        "w_vest": 0.4338,
        "gravity_compensation": 0.0791,
        "kp.0": 824.78,
        "kd.0": 236.53,
        "ki.0": 65.01,
        "kp.1": 127.64,
        "kd.1": 22.39,
    }
    form = human_fit.regimes("independent_channel", values, (0.5, 1.0))[0].linear_form(evaluator.params)
    lower = evaluator.margins(form).gain_margin_lower
    assert lower == pytest.approx(0.742, abs=0.002)  # the value of the unrounded search point, 0.74204
    for g, stable in ((0.98 * lower, False), (1.02 * lower, True)):
        assert (evaluator.poles(form, g)[0].real < 0.0) == stable
        z = stability.sampled_closed_loop_poles(form, evaluator.plant, evaluator.dt, gain=g)
        assert (abs(z[0]) < 1.0) == stable


@pytest.mark.slow  # the sampled loop's poles at two gains (about 1 s of CPU)
def test_lower_gain_margin_where_the_locus_grazes_the_axis_between_grid_points(evaluator, monkeypatch):
    """An eyes-closed DEC subject's fit (CM's, rounded): a branch of the return ratio's eigenvalues runs
    along the negative real axis near 0.27-0.28 rad/s and crosses it twice between two points of the
    400-point grid, so the grid alone reads the lower gain margin 0.6754, where the loop is stable
    again. Between the two crossings (torque gains 0.6823-0.6836) the sampled loop of the simulation
    has a pole pair outside the unit circle (by 1e-7 per step at 0.6830; eigenvalues of its matrix are
    good to ~1e-12), at 1.001 times the refined margin it has none; the refined margin is
    :func:`posturob_mj.control.stability.analyze`'s (20000 points, Brent-refined) to 1e-5 relative (both
    resolve the crossing to ~1e-7)."""
    values = {
        "gravity_compensation.0": 0.0,
        "kp.0": 837.96,
        "kd.0": 238.34,
        "ki.0": 33.74,
        "kp.1": 34.87,
        "kd.1": 24.25,
        "tilt_threshold_rad_s": 0.0027,
    }
    (ctrl,) = human_fit.margin_controllers("dec", values)
    form = ctrl.linear_form(evaluator.params)
    lower = evaluator.margins(form).gain_margin_lower
    assert lower == pytest.approx(stability.analyze(ctrl).gain_margin_lower, rel=1e-5)

    def largest_pole(gain):
        return abs(stability.sampled_closed_loop_poles(form, evaluator.plant, evaluator.dt, gain=gain)[0])

    assert largest_pole(0.6830) > 1.0
    assert largest_pole(1.001 * lower) < 1.0
    monkeypatch.setattr(type(evaluator), "GRAZE", 0.0)
    monkeypatch.setattr(type(evaluator), "BAND", -1.0)
    assert evaluator.margins(form).gain_margin_lower < 0.6830


@pytest.mark.parametrize("ki", [4e-9, 4e-4, 0.04])
def test_lower_gain_margin_of_a_small_integral_gain_is_where_the_poles_cross(evaluator, ki):
    """With a small ``ki`` the return ratio's crossing of the negative real axis lies far below 0.01 rad/s
    (near sqrt(ki / (kp a)): 1e-3 rad/s at ki = 4e-4); the lower gain margin is still where the Padé
    closed loop's poles cross, about that of the loop without the integrator (0.836 here), not ~0: the loop
    falls at 0.98 of the margin and stands at 1.02 of it (2 %: the margin moves by less than 1e-3 between
    these ``ki``, the grid's and the poles' crossing agree to about 1e-6), in the fit's grid margins and in
    :func:`posturob_mj.control.stability.gain_margins` alike."""
    values = {**human_fit.ROBUST_START["dec"], "kp.0": 622.0, "kd.0": 252.0, "ki.0": ki}
    form = human_fit.regimes("dec", values, (0.5, 1.0))[0].linear_form(evaluator.params)
    static = human_fit.regimes("dec", {**values, "ki.0": 0.0}, (0.5, 1.0))[0].linear_form(evaluator.params)
    lower = evaluator.margins(form).gain_margin_lower
    exact, _ = stability.gain_margins(form, evaluator.plant, dt=evaluator.dt)
    assert lower == pytest.approx(evaluator.margins(static).gain_margin_lower, rel=1e-3)
    for m in (lower, exact):
        assert evaluator.poles(form, 0.98 * m)[0].real > 0.0
        assert evaluator.poles(form, 1.02 * m)[0].real < 0.0


def test_dec_tilt_estimate_is_outside_the_loop(evaluator):
    """The margins of the DEC with its tilt estimate fully on and fully off are the same (the estimate
    reads the foot's rate in space, which the body's motion does not change), to 1e-9 relative."""
    on, off = human_fit.regimes("dec", human_fit.ROBUST_START["dec"], (0.5, 1.0))[-2:]
    a = evaluator.margins(on.linear_form(evaluator.params))
    b = evaluator.margins(off.linear_form(evaluator.params))
    for field in ("phase_margin_deg", "gain_margin_upper", "gain_margin_lower", "delay_margin_s"):
        assert getattr(a, field) == pytest.approx(getattr(b, field), rel=1e-9)


@pytest.mark.parametrize("kind", human_fit.KINDS)
def test_robust_start_reaches_the_share_of_the_constraints_stated(evaluator, kind):
    """At :data:`ROBUST_START` the worst ratio of a margin to its bound is :data:`REACHABLE` (to 1e-3:
    the table's rounding), below 1 (no controller found meets PM 30 deg and GM 2 both ways), and the
    start meets the constraints a fit holds (:func:`held_share`: the published human sets' share,
    0.736, below 99 % of the reachable one)."""
    start = human_fit.ROBUST_START[kind]
    ratio = human_fit._worst_ratio(kind, start, 30.0, 2.0, evaluator)
    assert ratio == pytest.approx(human_fit.REACHABLE[kind], abs=1e-3)
    assert ratio < 1.0
    held = human_fit.held_share(kind, 30.0, 2.0, evaluator)
    assert held == margin_bounds.published_share() < 0.99 * human_fit.REACHABLE[kind]
    for ctrl in human_fit._margin_regimes(kind, human_fit.regimes(kind, start, (0.5, 1.0))):
        m = evaluator.margins(ctrl.linear_form(evaluator.params))
        assert human_fit._meets(m, 30.0 * held, 2.0 * held), m
        assert not human_fit._meets(m, 30.0, 2.0), m


def test_gain_margin_is_constrained_both_ways():
    """A loop that stands twice the torque but falls at 0.6 of it violates a gain margin of 2 (the
    lower one, 1/2); at 0.45 it meets it. The search's constraint values say the same (>= 0 met)."""
    base = dict(
        stable=True, decay_excess=-0.1, phase_margin_deg=35.0, gain_margin_upper=2.5, delay_margin_s=0.1
    )
    weak = human_fit.GridMargins(gain_margin_lower=0.6, **base)
    firm = human_fit.GridMargins(gain_margin_lower=0.45, **base)
    assert not human_fit._meets(weak, 30.0, 2.0) and human_fit._meets(firm, 30.0, 2.0)
    assert human_fit._slack(weak, 30.0, 2.0)[3] < 0.0 <= human_fit._slack(firm, 30.0, 2.0).min()
    assert human_fit._slack(weak, 30.0, 2.0).size == human_fit.N_CONSTRAINTS


def test_dec_amplitude_equivalents_follow_the_threshold():
    """The PRTS's ramp velocity per deg (COMTEST's stimulus: 0.444 deg/s at 1 deg peak to peak) and the
    share of the tilt estimate it passes, 1 - v0/v."""
    assert math.degrees(human_fit.prts_ramp_rad_s(1.0)) == pytest.approx(0.4444, abs=1e-3)
    v = {**human_fit.ROBUST_START["dec"], "tilt_threshold_rad_s": human_fit.prts_ramp_rad_s(0.5)}
    half, one = human_fit.regimes("dec", v, (0.5, 1.0))[:2]
    assert half.tilt_gain == pytest.approx(0.0, abs=1e-12)
    assert one.tilt_gain == pytest.approx(0.5, rel=1e-9)


def _own_frf(evaluator, kind: str, values: dict):
    """The loop's FRFs at ``values`` (both amplitudes) and an SD of 5 % of their gain + 0.002."""
    ctrls = human_fit.regimes(kind, values, human_fit.AMPLITUDES_DEG)
    H = np.stack([evaluator.frf(evaluator.form(c)) for c in ctrls[:2]])
    return H, 0.05 * np.abs(H) + 0.002


def test_a_search_that_does_not_move_from_its_start_is_not_said_to_converge(evaluator):
    """The target is the independent channel's own FRF at :data:`ROBUST_START` (inside the held
    constraints), and the search starts there: its cost is 0, so its first round cannot lower it. It
    ends at its start and says so (``did not move``, not ``converged``; the search reported
    ``converged`` for such a round before). A search from elsewhere given one round (its first round
    moves: from ``w_vest`` 0.03 and the hip's ``kd`` 12, also inside them) ends at the round cap, not
    converged either."""
    kind = "independent_channel"
    start = dict(human_fit.ROBUST_START[kind])
    H, sd = _own_frf(evaluator, kind, start)
    kw = {"evaluator": evaluator, "max_nfev": 5, "polish": 0}
    still = human_fit.fit_subject(H, sd, kind, start=start, **kw)
    assert still.stop == "did not move" and not still.converged, still.stop
    # it is the start: to the rounding of the scaling to [0, 1] and back (a few ulps; 1e-12 of each value)
    assert still.values == pytest.approx(start, rel=1e-12), still.values
    away = dict(start, **{"w_vest": 0.03, "kd.1": 12.0})  # inside them too (test_fit_convergence.py)
    capped = human_fit.fit_subject(H, sd, kind, start=away, restarts=1, **kw)
    assert capped.stop == "round cap" and not capped.converged, capped.stop
    assert set(human_fit.STOPS) >= {still.stop, capped.stop}


@pytest.mark.slow
def test_a_fit_does_not_depend_on_the_fits_its_evaluator_served_before():
    """The DEC fitted to the eyes-closed mean from ``ROBUST_START`` (one round of 10 SLSQP iterations, no
    polish: about 110 evaluations) gives the same values to the last bit on a fresh evaluator and on one
    that first served a fit from another start (the hip's ``kp`` 10 % lower). The evaluator's form cache
    answers to about 1e-8 of the direct forms, from models built where the earlier search stood; that
    moved this fit's ``kp.0`` by 0.45 before every fit started the cache again (and the DEC mean's
    second start, after the first, from a cost of 73.85 to 77.95)."""
    group = population.read(population_csv()).group("closed")
    H, sd, kind = group.mean(), group.sd(), "dec"
    start = dict(human_fit.ROBUST_START[kind])
    kw = {"max_nfev": 10, "restarts": 1, "polish": 0}
    fresh = human_fit.fit_subject(H, sd, kind, start=start, evaluator=human_fit.Evaluator(), **kw)
    ev = human_fit.Evaluator()
    human_fit.fit_subject(H, sd, kind, start=dict(start, **{"kp.1": 0.9 * start["kp.1"]}), evaluator=ev, **kw)
    after = human_fit.fit_subject(H, sd, kind, start=start, evaluator=ev, **kw)
    assert after.values == fresh.values  # exactly: the same arithmetic, whatever came before


@pytest.mark.slow
def test_fit_recovers_an_independent_channel_and_holds_the_reachable_margins(evaluator):
    """FRFs made by a known stable independent channel (with a known SD) are fitted back without the
    margin constraints to within 0.05 SD (RMS) at both amplitudes; under the default constraints,
    which no controller meets, the fit holds the published human sets' share of every margin
    (:func:`held_share`) and says it is not feasible."""
    # ankle 42.1 and hip 50.65 N m/rad with the gravity model whole before the fits fixed it at 0: its
    # static stiffness (608 and 118 N m/rad, controllers._gravity_stiffness) moved into kp; no integral, as
    # the fits fix it
    true = {"w_vest": 0.976, "kp.0": 650.1, "kd.0": 300.5, "kp.1": 168.65, "kd.1": 19.87}
    ctrl = human_fit.build("independent_channel", true)
    assert evaluator.margins(ctrl.linear_form(evaluator.params)).stable
    h = evaluator.frf(ctrl.linear_form(evaluator.params))
    H = np.stack([h, h])
    sd = 0.3 * np.abs(H) + 0.01
    free = human_fit.fit_subject(
        H, sd, "independent_channel", evaluator=evaluator, min_phase_margin_deg=0.0, min_gain_margin=1.0
    )
    assert free.feasible and free.held == 1.0
    assert np.all(free.error < 0.05), free.error
    robust = human_fit.fit_subject(H, sd, "independent_channel", evaluator=evaluator)
    assert not robust.feasible
    assert robust.held == margin_bounds.published_share()
    for m in robust.margins:
        assert human_fit._meets(m, 30.0 * robust.held, 2.0 * robust.held), m


@pytest.mark.slow
def test_cli_fits_the_population_mean_and_writes_its_files(monkeypatch, tmp_path, capsys):
    """``fit POPULATION.csv --controller independent_channel --no-confirm``: the mean's fit, said not to
    meet the constraints (no controller does) with the share held, population.csv (no subject rows
    without --subjects), population.json, the Bode figure;
    again without --force exits 2 naming --force. Every fit's search is cut to one round of 30 SLSQP
    iterations without the polish (the command's outputs are under test, not the optimum)."""
    from posturob_mj.experiments import population_fit

    task = population_fit._task
    monkeypatch.setattr(population_fit, "_task", lambda *a: task(*a[:5], 30, 1, 0))
    out = tmp_path / "pop"
    args = [
        "fit",
        str(population_csv()),
        "--controller",
        "independent_channel",
        "--no-confirm",
        "--out",
        str(out),
    ]
    assert main([*args, "--workers", "1"]) == 0
    text = capsys.readouterr().out
    assert "VIOLATES the constraints" in text and "no independent_channel meets" in text
    for name in ("population.csv", "population.json", "bode_population.png"):
        assert (out / name).is_file(), name
    assert main([*args, "--workers", "1"]) == 2
    assert "--force" in capsys.readouterr().err


def test_cli_refuses_bad_population_options(tmp_path, capsys):
    csv_path = str(population_csv())
    out = tmp_path / "x"
    assert main(["fit", csv_path, "--subjects", "nobody", "--out", str(out)]) == 2
    assert main(["fit", csv_path, "--bootstrap", "-1", "--out", str(out)]) == 2
    assert main(["fit", csv_path, "--robots", "mars", "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert "nobody" in err and "--bootstrap" in err and "--robots" in err
    assert not out.exists()


@pytest.mark.slow
def test_bootstrap_intervals_of_the_mean_do_not_span_orders_of_magnitude():
    """The mean's 95 % intervals from 4 resampled means (over subjects, eyes closed, the independent
    channel), each fitted as the population fit fits the mean (its budgets, ``population_fit.MEAN_*``):
    finite, containing the fit of the mean itself or beside it by less than its own width, and
    identified by the rule of ``docs/human-data.md`` (*The population means' intervals*): upper / lower <
    10 where the interval lies clear of 0; an interval that reaches down to the bound 0 (its lower end
    nearer 0 than its own width: a parameter at or near its bound, as a small integral gain can be, where
    the ratio of the ends measures only how close to the bound the lower end falls) covers less than a
    tenth of the parameter's range (``human_fit.FREE``). With the searches cut to 3 rounds of 30 SLSQP
    iterations and a polish of 30 (this test before) the mean's own fit stopped at its round cap at a cost
    of 93.58 (``w_vest`` 0.37) against 73.71 converged (0.803; both with the gravity model share free),
    outside its resampled means' interval:
    the cut searches, not the data, made that interval."""
    from posturob_mj.experiments import population_fit

    group = population.read(population_csv()).group("closed")
    result = population_fit.fit_population(
        group, kinds=("independent_channel",), subjects=False, bootstrap=4, workers=1
    )
    entry = population_fit.summary(result)["mean"]["independent_channel"]
    # an interval for every fitted value (with none, the loop below would check nothing)
    assert entry["ci95"] and set(entry["ci95"]) == set(entry["values"]), entry
    for name, (lo, hi) in entry["ci95"].items():
        value = entry["values"][name]
        assert math.isfinite(lo) and math.isfinite(hi) and lo <= hi, (name, lo, hi)
        assert lo - (hi - lo) <= value <= hi + (hi - lo) + 1e-9, (name, value, lo, hi)
        if lo > hi - lo:
            assert hi / lo < 10.0, (name, lo, hi)
        else:
            bound = human_fit.FREE["independent_channel"][name]
            assert hi - lo < 0.1 * (bound[1] - bound[0]), (name, value, lo, hi)


def test_a_fits_cost_is_its_search_cost_over_the_fitted_amplitudes():
    """``SubjectFit.cost`` from the RMS errors equals ``0.5 sum |h - H|^2 / sd^2`` over the fitted
    amplitudes' bins and markers (rel 1e-12: the two differ by floating-point rounding alone)."""
    rng = np.random.default_rng(0)
    shape = (2, 2, 11)
    h, H = (rng.standard_normal(shape) + 1j * rng.standard_normal(shape) for _ in range(2))
    sd = rng.uniform(0.2, 2.0, shape)
    err, within = human_fit._errors(h, H, sd)
    z2 = np.abs((h - H) / sd) ** 2
    for amps, idx in (((0.5, 1.0), [0, 1]), ((0.5,), [0])):
        fit = human_fit.SubjectFit("dec", amps, {}, h, err, within, [], True, 0)
        assert fit.cost == pytest.approx(0.5 * float(np.sum(z2[idx])), rel=1e-12)
