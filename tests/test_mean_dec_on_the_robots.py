"""The DEC fitted to the lab's population mean (eyes closed) in MuJoCo, on the ideal robot and on the robot as
built: the shares of bins within one population SD that ``docs/human-data.md`` ("On the robot") states,
measured (slow: one 44 s PRTS run per robot and amplitude, ``bench/population_dec_robots.py``'s)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from comtest_octave import population_csv
from helpers import bench_script

from posturob_mj.analysis import population

ROOT = Path(__file__).resolve().parents[1]
MEAN_DEC = ROOT / "docs" / "fits" / "population_mean_dec.toml"
NO_GRAVITY_MODEL = ROOT / "docs" / "fits" / "population_mean_dec_no_gravity_model.toml"
AS_BUILT = ROOT / "docs" / "fits" / "population_mean_dec_as_built.toml"

#: docs/human-data.md's figures: robot -> amplitude -> (share of the 14 bins up to 1 Hz, leg and trunk,
#: within one SD of the mean; share of the 7 trunk bins within the subjects' range); the ideal robot's of
#: 3 cycles, the robot as built's of these 2-cycle runs on its hysteresis that follows the muscles' motion.
DOCUMENTED = {
    "ideal": {0.5: (0.0, 2 / 7), 1.0: (0.0, 4 / 7)},
    "posturob2": {0.5: (0.0, 2 / 7), 1.0: (0.0, 3 / 7)},
}


@pytest.fixture(scope="module")
def group() -> population.Group:
    """The 49 subjects, eyes closed (the lab's file; skips where it is absent)."""
    return population.read(population_csv()).group("closed")


@pytest.mark.slow
@pytest.mark.parametrize("robot", sorted(DOCUMENTED))
def test_the_mean_dec_misses_the_humans_band(robot, group):
    """At 0.5 and 1 deg the share of bins up to 1 Hz within one SD is the documented one (0 %), far from the
    80 % asked, and so is the share of trunk bins within the subjects' range; the tolerance is one bin (of 14,
    of 7), for 2 cycles against the page's 3. On the ideal robot the leg's gain per degree at 0.05-0.3 Hz
    falls from 0.5 to 1 deg by less than 10 % (documented 3-5 %), where the humans' falls by 14-24 %."""
    bench = bench_script("population_dec_robots")
    controller = bench.controller_table(MEAN_DEC)
    leg = {}
    for amp in population.AMPLITUDES_DEG:
        h, fell = bench.frf(robot, amp, controller)
        assert not fell
        f = bench.against_humans(h, amp, group)
        want_within, want_range = DOCUMENTED[robot][amp]
        assert abs(f["within_sd"] - want_within) <= 1 / 14 + 1e-9 and f["within_sd"] < 0.8, (amp, f)
        assert abs(f["trunk_in_range"] - want_range) <= 1 / 7 + 1e-9, (amp, f)
        leg[amp] = np.asarray(f["leg_gain"])
    if robot == "ideal":
        ratio = leg[1.0] / leg[0.5]
        assert np.all((ratio > 0.9) & (ratio < 1.0)), ratio


@pytest.mark.slow
def test_without_the_gravity_model_the_mean_dec_meets_the_humans_band_on_the_ideal_robot(group):
    """The same DEC's fixed terms with its ankle's gravity model off and its gains searched at a phase margin
    of 10 deg and gain margins of 1.25 (``docs/fits/population_mean_dec_no_gravity_model.toml``; the
    fit's 30 deg and 2 are not met): on the ideal robot at least 80 % of the bins up to 1 Hz lie within one
    SD at 0.5 and 1 deg (measured 100 %, 2 cycles), its trunk within the subjects' range in at least 6 of 7
    bins (measured 7), and its leg's gain per degree falls from 0.5 to 1 deg by at least 5 % at 0.05-0.3 Hz
    (measured 10-13 %; the humans' mean ratio 0.86 / 0.86 / 0.76, SD 0.15 / 0.28 / 0.20)."""
    bench = bench_script("population_dec_robots")
    controller = bench.controller_table(NO_GRAVITY_MODEL)
    leg = {}
    for amp in population.AMPLITUDES_DEG:
        h, fell = bench.frf("ideal", amp, controller)
        assert not fell
        f = bench.against_humans(h, amp, group)
        assert f["within_sd"] >= 0.8 and f["trunk_in_range"] >= 6 / 7 - 1e-9, (amp, f)
        leg[amp] = np.asarray(f["leg_gain"])
    ratio = leg[1.0] / leg[0.5]
    assert np.all(ratio < 0.95), ratio


@pytest.mark.slow
def test_the_dec_searched_on_the_robot_as_built_stands_it_but_misses_the_band_at_1_deg(group):
    """The DEC searched on the linear loop of the robot as built at PM >= 20 deg, GM >= 1.5
    (``docs/fits/population_mean_dec_as_built.toml``, docs/human-data-history.md "On a linear model of the
    robot as built"), on ``preset = "posturob2"``, 3 cycles as the page: it stands the PRTS at 0.5, 1 and
    2 deg; its shares of the bins within one SD are the page's 29 % and 21 % (to one bin of 14: the
    sensors' noise is seeded, the runs are the page's; 64 % and 29 % on the hysteresis law of before), so
    1 deg misses the 80 % asked; its leg's gain per degree falls from 0.5 to 1 deg at 0.05-0.3 Hz
    (measured 0.85 / 0.95 / 0.89). The linear model predicts 86 % / 64 % without the frictions'
    describing function, 43 % / 71 % with it (``posturob_mj.analysis.as_built_loop.at_prts``;
    docs/robot.md)."""
    bench = bench_script("population_dec_robots")
    controller = bench.controller_table(AS_BUILT)
    assert bench.predicted("posturob2", controller, group) == pytest.approx([12 / 14, 9 / 14], abs=1e-9)
    with_frictions = bench.predicted("posturob2", controller, group, frictions=True)
    assert with_frictions == pytest.approx([6 / 14, 10 / 14], abs=1e-9)
    leg, within = {}, {}
    for amp, want in ((0.5, 4 / 14), (1.0, 3 / 14), (2.0, None)):
        h, fell = bench.frf("posturob2", amp, controller, cycles=3)
        assert not fell, amp
        f = bench.against_humans(h, amp, group)
        if want is not None:
            assert abs(f["within_sd"] - want) <= 1 / 14 + 1e-9, (amp, f)
        leg[amp], within[amp] = np.asarray(f["leg_gain"]), f["within_sd"]
    assert within[1.0] < 0.8
    assert np.all(leg[1.0] / leg[0.5] < 1.0), leg
    assert np.all(leg[2.0] < leg[1.0]), leg


PUBLISHED_SHARE = ROOT / "docs" / "fits" / "population_mean_dec_published_share.toml"
#: docs/human-data.md's figures of the DEC fitted to the eyes-closed mean at the published share (2 cycles;
#: the refit with no integral): robot -> amplitude -> (share of the 14 bins up to 1 Hz within one SD; share
#: of the 7 trunk bins within the subjects' range).
PUBLISHED_SHARE_DOCUMENTED = {
    "ideal": {0.5: (9 / 14, 7 / 7), 1.0: (2 / 14, 7 / 7)},
    "posturob2": {0.5: (3 / 14, 6 / 7), 1.0: (2 / 14, 7 / 7)},
}


@pytest.mark.slow
@pytest.mark.parametrize("robot", sorted(PUBLISHED_SHARE_DOCUMENTED))
def test_the_mean_dec_at_the_published_share_on_the_robots(robot, group):
    """The DEC fitted to the eyes-closed mean with every margin held at the published share
    (``bench/population_means.py --toml closed``): it stands 0.5, 1 and 2 deg; its shares of bins within
    one SD and of trunk bins within the subjects' range are the page's to one bin (the sensors' noise is
    seeded, the runs are the page's 2 cycles), below the 80 % asked at 1 deg; its leg's gain per degree at
    0.05-0.3 Hz falls from 0.5 to 1 deg and from 1 to 2 deg (measured 0.59-0.61 and 0.63-0.66 on the ideal
    robot, 0.71-0.77 and 0.77-0.86 on the robot as built; the humans' 0.76-0.86 from 0.5 to 1 deg)."""
    bench = bench_script("population_dec_robots")
    controller = bench.controller_table(PUBLISHED_SHARE)
    leg = {}
    for amp in (0.5, 1.0, 2.0):
        h, fell = bench.frf(robot, amp, controller, cycles=2)
        assert not fell, amp
        f = bench.against_humans(h, amp, group)
        if amp in PUBLISHED_SHARE_DOCUMENTED[robot]:
            want_within, want_range = PUBLISHED_SHARE_DOCUMENTED[robot][amp]
            assert abs(f["within_sd"] - want_within) <= 1 / 14 + 1e-9, (amp, f)
            assert abs(f["trunk_in_range"] - want_range) <= 1 / 7 + 1e-9, (amp, f)
        leg[amp] = np.asarray(f["leg_gain"])
    assert PUBLISHED_SHARE_DOCUMENTED[robot][1.0][0] < 0.8
    assert np.all(leg[1.0] < leg[0.5]) and np.all(leg[2.0] < leg[1.0]), leg


#: docs/human-data.md's single-pulse limits of that DEC (``bench/push_pulse_limits.py --controller FILE
#: --robot R``, bisection to 2 N): robot -> (a pulse it stands, one it falls at). Each bracket is the measured
#: limit less and more about 10 %: MuJoCo is deterministic here, and the margin is for another platform's
#: arithmetic, not for noise.
PUBLISHED_SHARE_PULSES_N = {"ideal": (56.0, 70.0), "posturob2": (120.0, 150.0)}


@pytest.mark.slow
@pytest.mark.parametrize("robot", sorted(PUBLISHED_SHARE_PULSES_N))
def test_the_mean_dec_s_largest_push(robot):
    """One 0.2 s raised-cosine push on the torso at 1 s, quiet stance, as ``push_pulse_limits.py`` pushes:
    the eyes-closed mean DEC stands about 62 N on the ideal robot, below the least a human is estimated to
    stand (73 N, ``docs/controllers.md``), and about 134 N on the robot as built, within the humans'
    100-184 N; both below ``push_pulses``' 220 N."""
    bench = bench_script("push_pulse_limits")
    controller = bench_script("population_dec_robots").controller_table(PUBLISHED_SHARE)
    stands, falls_at = PUBLISHED_SHARE_PULSES_N[robot]
    assert not bench.falls(stands, controller, robot)
    assert bench.falls(falls_at, controller, robot)
