"""``bench/population_refit.py --hold NAME=VALUE``: every fit of the population fit's tasks holds the
parameter, with the budgets the population fit gives each task."""

from __future__ import annotations

import numpy as np
import pytest
from helpers import bench_script

from posturob_mj.analysis import human_fit, population
from posturob_mj.experiments import population_fit


def _group() -> population.Group:
    rng = np.random.default_rng(0)
    h = rng.standard_normal((3, 2, 2, 11)) + 1j * rng.standard_normal((3, 2, 2, 11))
    return population.Group("closed", ("a", "b", "c"), h)


def test_held_tasks_keep_their_budgets_and_carry_the_hold(monkeypatch):
    refit = bench_script("population_refit")
    group, kinds, hold = _group(), ("independent_channel",), {"w_vest": 1.0}
    means = population_fit._mean_tasks(group, kinds, 0, 0)
    mean_budget = (population_fit.MEAN_ITERATIONS, population_fit.MEAN_RESTARTS, population_fit.MEAN_POLISH)
    for (key, args), (key2, held) in zip(means, refit._held(means, hold), strict=True):
        assert key == key2 and held[:5] == args and held[5:] == (*mean_budget, hold)
    fake = {
        (k, w): human_fit.SubjectFit(
            k, (0.5, 1.0), dict(human_fit.ROBUST_START[k]), None, None, None, [], True, 0
        )
        for k in kinds
        for w in ("joint", "heldout")
    }
    subjects = population_fit._subject_tasks(group, kinds, True, True, fake)
    for (_, args), (_, held) in zip(subjects, refit._held(subjects, hold), strict=True):
        # the subjects' tasks name their budgets; the mean's relaxed fit takes the mean's
        assert held == (*args, *mean_budget[len(args) - 5 :], hold)
    assert refit._held(subjects, {}) == subjects
    # and population_fit._task hands the hold to the search
    seen = {}
    monkeypatch.setattr(human_fit, "fit_from_starts", lambda *a, **kw: seen.update(kw))
    population_fit._task(*refit._held(means, hold)[0][1])
    assert seen["hold"] == hold and seen["max_nfev"] == population_fit.MEAN_ITERATIONS


@pytest.mark.parametrize("text", ["ki.0", "ki.0=x", "=", ""])
def test_a_malformed_hold_is_refused(text):
    import argparse

    with pytest.raises(argparse.ArgumentTypeError, match="NAME=VALUE"):
        bench_script("population_refit")._hold(text)
