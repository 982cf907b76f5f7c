r"""Profile-likelihood intervals of a controller fitted to a target that carries an error estimate.

The target is a group's mean FRF (:mod:`posturob_mj.analysis.population`), whose error in each bin is
the subjects' SD over :math:`\sqrt N`. Taking the error of a bin as complex normal (real and imaginary
parts each of variance :math:`\sigma^2/2`, :math:`\sigma = SD/\sqrt N`),

.. math::

    -2\log L(\theta) = \sum \frac{|h(\theta) - H|^2}{\sigma^2/2} = 2N \sum z^2 = 4N\,c(\theta),
    \qquad z = \frac{|h - H|}{SD},

over the fitted bins, with :math:`c` the cost of :func:`posturob_mj.analysis.human_fit.fit_subject`.
The profile of a free parameter is :math:`P(v) = \min -2\log L` over the other free parameters with this
one held at :math:`v`, under the same margin constraints as the fit; its 95 % interval is where
:math:`P(v) - P_{min} \le \chi^2_{1,0.95} = 3.841`.

That interval presumes the model describes the mean to within its error. The misfit
:math:`\chi^2_{min}/\nu` (:math:`\nu` = twice the fitted bins, real and imaginary, less the free
parameters) says whether it does; where it is above 1 the *scaled* interval multiplies the threshold by it
(quasi-likelihood: the residuals taken as the error), which is the one to read then.

Each end of an interval says what ended it: ``likelihood`` (the threshold), ``constraint`` (no
parameter set inside the fit's margin constraints lies beyond it: the inner fit ends outside them) or
``bound`` (the parameter's range, :data:`posturob_mj.analysis.human_fit.FREE`). An interval is ``empty``
(``nan``, ``nan``) where no point of the parameter's profile lies within the threshold of the least
:math:`-2\log L` found, which then came from another parameter's inner fits: the fit and the inner fits
did not reach the same minimum, and the profile measures the search rather than the data.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence

import numpy as np

from posturob_mj.analysis import human_fit

__all__ = ["CHI2_1_95", "Interval", "Profile", "profile", "as_dict", "verdict", "rough", "capped_outside"]

#: The 0.95 quantile of chi-squared with one degree of freedom.
CHI2_1_95 = 3.841458820694124
#: First step out from the fitted value, as a share of the parameter's range; each next step doubles.
_FIRST_STEP = 1e-3
#: Bisection steps between the last point inside a threshold and the first beyond it.
_BISECTIONS = 5
#: The inner fits' stops counted per parameter (:attr:`Profile.runs`' order after the count of all).
_COUNTED_STOPS = ("round cap", "did not move", "no point inside")


@dataclasses.dataclass(frozen=True)
class Interval:
    """One parameter's interval: ``lo``, ``hi`` and what ended each (module docstring)."""

    lo: float
    hi: float
    lo_end: str
    hi_end: str


@dataclasses.dataclass(frozen=True)
class Profile:
    """:func:`profile`'s outcome.

    Attributes
    ----------
    intervals, scaled : dict of str to Interval
        Per parameter: the 95 % interval at the target's error, and with the threshold scaled by the
        misfit.
    misfit : float
        :math:`\\chi^2_{min}/\\nu` of the fit at the target's error.
    dof : int
    n_fits : int
        Inner fits run.
    n_unconverged : int
        Inner fits whose search stopped at its round cap
        (:attr:`~posturob_mj.analysis.human_fit.SubjectFit.stop`): their -2 log L is an upper bound of
        the profile's there.
    n_unmoved : int
        Inner fits whose first round did not lower the cost from their start (``did not move``): the
        neighbour's optimum, moved to the new value, is a fixed point of the search there.
    runs : dict of str to tuple of int
        Per parameter: its inner fits, of which at their round cap, of which did not move, of which saw
        no point inside the constraints (``no point inside``: read as outside them, a ``constraint``
        end where it is the next point out).
    capped : dict of str to tuple of float
        Per parameter: the values it was held at in the inner fits that stopped at their round cap.
    kind : str
        The fit's controller (its parameters' bounds: :data:`posturob_mj.analysis.human_fit.FREE`).
    points : dict of str to list of (float, float)
        The profile evaluated, sorted: ``(value, P(value) - P_min)``, ``inf`` outside the constraints.
        :math:`P_{min}` is the least of the fit's and every inner fit's (an inner fit that finds less
        than the fit shows the fit short of its minimum).
    shortfall : float
        How far the fit's own :math:`-2\\log L` lies above :math:`P_{min}`: 0 where the fit is the least
        found; an interval is worth quoting only where this is well below the threshold it is read at.
    """

    intervals: dict
    scaled: dict
    misfit: float
    dof: int
    n_fits: int
    points: dict
    shortfall: float = 0.0
    n_unconverged: int = 0
    n_unmoved: int = 0
    runs: dict = dataclasses.field(default_factory=dict)
    kind: str = ""
    capped: dict = dataclasses.field(default_factory=dict)


def profile(
    H: np.ndarray,
    sd: np.ndarray,
    n_subjects: int,
    fit: human_fit.SubjectFit,
    *,
    names: Sequence[str] | None = None,
    evaluator: human_fit.Evaluator | None = None,
    max_nfev: int = 15,
    restarts: int = 3,
    polish: int = 30,
    level_chi2: float = CHI2_1_95,
    first_step: float = _FIRST_STEP,
    bisections: int = _BISECTIONS,
    plain: bool = True,
) -> Profile:
    """Profile-likelihood intervals of ``fit``'s free parameters (module docstring).

    Parameters
    ----------
    H, sd : ndarray, shape (2, 2, 11)
        The group's mean FRF and its SD (the subjects'), as :func:`~posturob_mj.analysis.human_fit.
        fit_subject` takes them.
    n_subjects : int
        :math:`N`: the mean's error is ``sd / sqrt(N)``. With 1 (one subject's FRF, for which the SD is
        no error) read the scaled interval: it does not depend on :math:`N` where the misfit is above 1.
    fit : SubjectFit
        The fit to ``H`` (its margin constraints are held in every inner fit, at its share ``held``).
    names : sequence of str, optional
        The parameters to profile (default every free one).
    first_step, bisections : float, int
        The first step out from the fitted value, as a share of the parameter's range (each next step
        doubles), and the bisections of each threshold's crossing.
    plain : bool
        Bisect the crossing of the plain threshold too (False: only the one scaled by the misfit; the
        plain interval is then read from the points the steps and that bisection leave).
    max_nfev, restarts, polish : int
        Each inner fit's search (:func:`~posturob_mj.analysis.human_fit.fit_subject`): SLSQP iterations
        per round, rounds, Nelder-Mead evaluations per free parameter in a round's polish. Each inner fit
        starts from its neighbour's result (the first from the fit's), or where that lies outside the
        constraints with the parameter held at its new value, from the last point inside them on the
        segment to it from the robust start (``fit_subject(near_start=True)``).
    """
    if not (n_subjects >= 1 and n_subjects == int(n_subjects)):
        raise ValueError(f"n_subjects: expected a whole number of at least 1, got {n_subjects!r}")
    H, sd = np.asarray(H, complex), np.asarray(sd, float)
    ev = evaluator if evaluator is not None else human_fit.Evaluator()
    bounds = human_fit.FREE[fit.kind]
    names = tuple(names) if names is not None else tuple(bounds)
    to_m2ll = 4.0 * n_subjects  # -2 log L per unit of the fit's cost
    n_bins = 2 * 11 * len(fit.amplitudes_deg)  # complex residuals: markers x bins x amplitudes
    dof = 2 * n_bins - len(bounds)
    m2ll_fit = to_m2ll * fit.cost  # the fit's cost is against H and sd, as every inner fit's
    best = [m2ll_fit]  # the least -2 log L seen (an inner fit may find less)
    misfit = best[0] / dof
    # The inner fits hold the default margin constraints where the fit held them (fit.held).
    kw = {"amplitudes_deg": fit.amplitudes_deg, "evaluator": ev, "max_nfev": max_nfev, "near_start": True}
    kw.update(restarts=restarts, polish=polish)
    runs, capped = {n: [0] * 4 for n in names}, {n: [] for n in names}  # Profile.runs, Profile.capped

    def m2ll(name: str, value: float, start: dict) -> tuple[float, dict]:
        """-2 log L of the inner fit with ``name`` held at ``value`` (inf outside the constraints), from
        ``start``."""
        inner = human_fit.fit_subject(H, sd, fit.kind, start=start, hold={name: value}, **kw)
        v = _counted(inner, value, to_m2ll, runs[name], capped[name])
        best[0] = min(best[0], v)
        return v, inner.values

    thresholds = (level_chi2, level_chi2 * max(1.0, misfit))
    points = {}
    for name in names:
        points[name] = [(float(fit.values[name]), m2ll_fit)]
        for side in (-1.0, 1.0):
            steps = (first_step, bisections, thresholds if plain else thresholds[1:])
            points[name] += _side(m2ll, name, fit, side, bounds[name], thresholds[1], steps, best)
        points[name].sort()
    return _read(points, best[0], m2ll_fit, dof, thresholds, runs, fit.kind, capped)


def _counted(inner: human_fit.SubjectFit, value: float, to_m2ll: float, run: list, capped: list) -> float:
    """``inner``'s -2 log L (``inf`` outside the constraints), its stop counted into ``run``
    (:attr:`Profile.runs`' order) and its held ``value`` into ``capped`` where it stopped at its round cap.
    A search that saw no point inside the constraints it aims at (0.2 % inside the margins) returns its
    first SLSQP end, which may still meet the margins themselves: it did not search the set, so it is read
    as outside it, as it is counted."""
    run[0] += 1
    for i, stop in enumerate(_COUNTED_STOPS, 1):
        run[i] += inner.stop == stop
    if inner.stop == "round cap":
        capped.append(float(value))
    inside = inner.stop != "no point inside" and human_fit.meets_held(inner)
    return to_m2ll * inner.cost if inside else math.inf


def _read(
    points: dict, p_min: float, m2ll_fit: float, dof: int, thresholds, runs, kind: str, capped: dict
) -> Profile:
    """The :class:`Profile` of ``points`` (absolute -2 log L) read against ``p_min``, the least found."""
    bounds = human_fit.FREE[kind]
    intervals, scaled, deltas = {}, {}, {}
    for name, pts in points.items():
        deltas[name] = [(v, d - p_min) for v, d in pts]
        intervals[name] = _interval(deltas[name], thresholds[0], bounds[name])
        scaled[name] = _interval(deltas[name], thresholds[1], bounds[name])
    n = [sum(r[i] for r in runs.values()) for i in range(3)]
    runs = {k: tuple(r) for k, r in runs.items()}
    capped = {k: tuple(v) for k, v in capped.items()}
    shortfall = m2ll_fit - p_min
    return Profile(
        intervals, scaled, p_min / dof, dof, n[0], deltas, shortfall, n[1], n[2], runs, kind, capped
    )


def _side(m2ll, name, fit, side, bound, last, steps, best) -> list[tuple[float, float]]:
    """The profile's points on one ``side`` of the fit: steps out (the first ``steps[0]`` of the range),
    doubling, until -2 log L exceeds the best seen by the threshold ``last`` (or leaves the constraints,
    or reaches the bound), then the crossing of each threshold of ``steps[2]`` bisected ``steps[1]``
    times, then :func:`_backfill`."""
    first, bisections, thresholds = steps
    edge = bound[0] if side < 0 else bound[1]
    v0, start = float(fit.values[name]), dict(fit.values)
    step = first * (bound[1] - bound[0])
    seen = [(v0, -math.inf, start)]  # the fit itself: inside every threshold
    while True:
        v = v0 + side * step
        at_bound = (v - edge) * side >= 0.0
        v = edge if at_bound else v
        d, values = m2ll(name, v, start)
        seen.append((v, d, values))
        if d - best[0] > last or at_bound:
            break
        start, step = values, 2.0 * step
    out = seen[1:]
    for threshold in thresholds:
        i = next((k for k, s in enumerate(seen) if s[1] - best[0] > threshold), None)
        if i is None:
            continue
        a, start_a = seen[i - 1][0], seen[i - 1][2]
        b = seen[i][0]
        for _ in range(bisections):
            mid = 0.5 * (a + b)
            d, values = m2ll(name, mid, start_a)
            out.append((mid, d, values))
            if d - best[0] <= threshold:
                a, start_a = mid, values
            else:
                b = mid
    return [(v, d) for v, d, _ in _backfill(m2ll, name, v0, out)]


def _backfill(m2ll, name, v0, points: list) -> list:
    """``points`` (``(value, -2 log L, values)`` on one side of ``v0``) with each inner fit that found no
    point inside the constraints (``inf``) searched again from the nearest point farther out that did.
    Each inner fit starts from its neighbour nearer the fit, so one that fails where a farther one finds a
    point inside shows its own search failing, not the constraints; from the other side it is a
    neighbour's start like any other. The result replaces the ``inf`` where it lies inside."""
    points = sorted(points, key=lambda p: abs(p[0] - v0))
    for i in range(len(points) - 2, -1, -1):
        v, d, _ = points[i]
        if math.isinf(d) and math.isfinite(points[i + 1][1]):
            d2, values2 = m2ll(name, v, points[i + 1][2])
            if math.isfinite(d2):
                points[i] = (v, d2, values2)
    return points


def _interval(deltas: list, threshold: float, bound: tuple) -> Interval:
    """The run of profile points around its least that lie within ``threshold``; each end the last point
    inside, ended by the first beyond (``likelihood``, or ``constraint`` where it lies outside the
    constraints) or by the parameter's ``bound``."""
    v = np.array([x for x, _ in deltas])
    d = np.array([y for _, y in deltas])
    i0 = int(np.argmin(d))
    if d[i0] > threshold:  # the least was found in another parameter's profile: no point of this one is in
        return Interval(math.nan, math.nan, "empty", "empty")
    ends = []
    for step, edge in ((-1, bound[0]), (1, bound[1])):
        i = i0
        while 0 <= i + step < len(v) and d[i + step] <= threshold:
            i += step
        j = i + step
        if 0 <= j < len(v):
            ends.append((float(v[i]), "constraint" if math.isinf(d[j]) else "likelihood"))
        else:
            ends.append((float(v[i]), "bound" if math.isclose(v[i], edge) else "likelihood"))
    return Interval(ends[0][0], ends[1][0], ends[0][1], ends[1][1])


def rough(deltas: Sequence, threshold: float) -> bool:
    """The profile ``deltas`` (``(value, P - P_min)``) falls, going out from its least, by more than
    ``threshold`` somewhere (an inner fit that found a lower point farther out than its neighbour: the
    inner fits ended in different minima, and the profile measures the search)."""
    d = [y for _, y in sorted(deltas)]
    i0 = int(np.argmin(d))
    for side in (d[i0::-1], d[i0:]):
        high = -math.inf
        for y in side:
            if high - y > threshold:
                return True
            high = max(high, y)
    return False


def capped_outside(iv: Interval, capped: Sequence[float]) -> int:
    """How many of the values ``capped`` (held in inner fits that stopped at their round cap) lie outside
    ``iv`` (all of them where it is empty). Such a fit's -2 log L is an upper bound of the profile's: one
    inside the interval leaves it at least as wide as read, one outside could hide a wider one."""
    if not (math.isfinite(iv.lo) and math.isfinite(iv.hi)):
        return len(capped)
    return sum(not (iv.lo <= v <= iv.hi) for v in capped)


def verdict(iv: Interval, bound: tuple, n_capped_outside: int = 0, is_rough: bool = False) -> str:
    """What an interval says of its parameter, so that no interval quoted spans orders of magnitude (for
    bounded parameters): ``not quotable`` where an inner fit held outside it stopped at its round cap
    (``n_capped_outside``, :func:`capped_outside`), the profile is
    ``is_rough`` (:func:`rough`: the profile then measures the search) or an end is not the profile's
    (another fit's value, with no profile beyond it); ``identified`` where it ends clear
    of the parameter's ``bound`` and its ends lie within a factor of 10; ``at its bound`` where an end is
    the bound and it covers less than a tenth of the range (the data say "at most this much"); else ``not
    identified`` (empty, reaching a bound over more of the range, or an order of magnitude or more between
    its ends)."""
    if not (math.isfinite(iv.lo) and math.isfinite(iv.hi)):
        return "not identified"
    if n_capped_outside or is_rough or not {iv.lo_end, iv.hi_end} <= {"likelihood", "constraint", "bound"}:
        return "not quotable"
    if "bound" in (iv.lo_end, iv.hi_end):
        return "at its bound" if iv.hi - iv.lo < 0.1 * (bound[1] - bound[0]) else "not identified"
    return "identified" if iv.lo > 0 and iv.hi / iv.lo < 10.0 else "not identified"


def as_dict(p: Profile) -> dict:
    """``p`` in JSON types: per parameter its intervals (``ci95``, ``ci95_scaled``), ends, inner fits
    (``runs``: fits, at their round cap, did not move, no point inside; ``capped``: the values of those at
    the cap) and the scaled interval's :func:`verdict`."""
    out: dict = {
        "misfit": p.misfit,
        "dof": p.dof,
        "n_fits": p.n_fits,
        "shortfall": p.shortfall,
        "n_unconverged": p.n_unconverged,
        "n_unmoved": p.n_unmoved,
        "parameters": {},
    }
    for name, iv in p.intervals.items():
        sc = p.scaled[name]
        out["parameters"][name] = {
            "ci95": [iv.lo, iv.hi],
            "ends": [iv.lo_end, iv.hi_end],
            "ci95_scaled": [sc.lo, sc.hi],
            "ends_scaled": [sc.lo_end, sc.hi_end],
        }
        if name in p.runs:
            capped = p.capped.get(name, ())
            out["parameters"][name]["runs"] = list(p.runs[name])
            out["parameters"][name]["capped"] = list(capped)
            bound = human_fit.FREE[p.kind][name]
            is_rough = rough(p.points[name], CHI2_1_95 * max(1.0, p.misfit))
            out["parameters"][name]["verdict"] = verdict(sc, bound, capped_outside(sc, capped), is_rough)
    return out
