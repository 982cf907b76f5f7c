"""Tests of :mod:`posturob_mj.analysis.form_cache`: linear forms from one bilinear model per structure."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from posturob_mj.analysis.form_cache import FormCache
from posturob_mj.control.dec import DEC
from posturob_mj.control.independent_channel import IndependentChannel
from posturob_mj.control.linear_form import LinearForm
from posturob_mj.physics.parameters import Parameters

MATRICES = ("A", "B", "C", "D", "D_passive")


def _worst(a: LinearForm, b: LinearForm) -> float:
    """The largest difference of the two forms' matrices relative to each matrix's largest entry."""
    assert a.A.shape == b.A.shape and a.delay_s == b.delay_s
    return max(
        float(np.max(np.abs(getattr(a, m) - getattr(b, m)), initial=0.0))
        / max(float(np.max(np.abs(getattr(b, m)), initial=0.0)), 1e-12)
        for m in MATRICES
    )


def _gains(rng, base):
    kp = tuple(float(v) for v in rng.uniform(10.0, 600.0, 2))
    kd = tuple(float(v) for v in rng.uniform(1.0, 400.0, 2))
    return dataclasses.replace(base, kp=kp, kd=kd)


@pytest.mark.parametrize(
    "base, ramp",
    [
        (DEC(ki=(5.0, 0.0)), True),
        (DEC(ki=(5.0, 0.0)), False),
        (DEC(ki=(5.0, 0.0)).without_thresholds(), False),
        (IndependentChannel(w_vest=0.8, ki=((3.0, 0.0), (0.0, 0.0))), False),
    ],
    ids=["dec at a ramp's velocity", "dec below its thresholds", "dec without thresholds", "independent"],
)
def test_cached_forms_equal_the_direct_ones(base, ramp):
    """Random gains (and for the DEC random PRTS velocities, i.e. tilt gains): the cache's form is the
    direct one to 1e-8 of each matrix's largest entry (the direct form's own rounding, central
    differences with a step of 1e-6), and after the model is built few forms are computed directly."""
    rng = np.random.default_rng(7)
    params = Parameters()
    cache = FormCache(params)
    worst = 0.0
    for _ in range(25):
        c = _gains(rng, base)
        if ramp:
            c = c.for_ramp_velocity(float(rng.uniform(0.006, 0.02)))
        worst = max(worst, _worst(cache.form(c), c.linear_form(params)))
    assert worst < 1e-8
    # Two direct forms before the third request builds the model (2p + 3 forms for p gains, with the
    # tilt gain), none afterwards: far fewer than the 25 asked for.
    assert cache.n_direct <= 2 + 2 * 9 + 3


def test_a_structure_change_gets_its_own_model_and_zero_gains_their_own():
    """A controller that differs in a field outside the gains (a filter's time constant) or has a gain
    set to exactly 0 (an integral whose state the form then drops) is answered for what it is."""
    params = Parameters()
    cache = FormCache(params)
    for c in (DEC(ki=(5.0, 0.0)), DEC(ki=(5.0, 0.0), filter_tc_s=3.0), DEC(ki=(0.0, 0.0))):
        for k in range(4):
            ck = dataclasses.replace(c, kp=(100.0 + 10 * k, 20.0))
            assert _worst(cache.form(ck), ck.linear_form(params)) < 1e-8


@dataclasses.dataclass(frozen=True)
class _SquaredGain(IndependentChannel):
    """An independent channel whose delayed torque grows with the square of the ankle's kp: a law that
    is not affine in its gains."""

    def linear_form(self, params):
        form = super().linear_form(params)
        D = form.D * (1.0 + self.kp[0][0] ** 2 / 1e4)
        return dataclasses.replace(form, D=D)


def test_a_law_not_affine_in_its_gains_is_answered_directly():
    """The model's check finds the square and the cache gives the direct form from then on."""
    params = Parameters()
    cache = FormCache(params)
    for k in range(6):
        c = _SquaredGain(kp=(100.0 + 50 * k, 25.0))
        assert _worst(cache.form(c), c.linear_form(params)) < 1e-12
    assert cache.n_direct >= 6


@pytest.mark.parametrize("base", [DEC(), IndependentChannel(w_vest=0.8)], ids=["dec", "independent"])
def test_a_model_built_where_a_gain_is_near_zero_holds_far_from_it(base):
    """A search passes through points where a gain is tiny but not 0 (a trunk damping of 2e-8 N m s/rad
    on a Nelder-Mead simplex's edge); a model built there must still give the direct form where that
    gain is of its usual size, to the 1e-8 of the test above: its slope is taken over a step that the
    direct forms' rounding does not swamp."""
    params = Parameters()
    cache = FormCache(params)
    for k in range(3):  # the third request builds the structure's model here
        c = dataclasses.replace(base, kp=(800.0 + 10 * k, 45.0), kd=(1.1, 1.8e-8))
        cache.form(c)
    far = dataclasses.replace(base, kp=(837.0, 45.4), kd=(227.7, 23.5))
    assert _worst(cache.form(far), far.linear_form(params)) < 1e-8
