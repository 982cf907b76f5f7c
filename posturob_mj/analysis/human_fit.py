r"""A controller fitted to one person's tilt responses: both markers, both amplitudes, robust by construction.

The target is a subject's (or a group mean's) FRFs of the lab's normal population
(:mod:`posturob_mj.analysis.population`): the leg and the trunk in space (hip and shoulder markers) per deg
of PRTS tilt, at 0.5 and 1 deg peak to peak, in COMTEST's 11 bins. The model is the robot's upright
closed loop with the controller (:mod:`posturob_mj.control.loop`, the loop the engines run), its FRFs
averaged over each bin's harmonics with the PRTS's own power, as the lab's analysis averages them
(:func:`posturob_mj.analysis.prediction.predict_frf`). For the DEC each amplitude has its own linear
equivalent: the PRTS's tilt velocity is piecewise constant, so the tilt estimate's dead zone passes
exactly :math:`\max(0, 1 - v_0/v)` of it (:meth:`posturob_mj.control.dec.DEC.for_ramp_velocity`); the
independent-channel controller is linear and has one FRF for both.

The error of a fit is the RMS over the fitted bins (both markers, the amplitudes fitted) of
:math:`|H_{model} - H|/\sigma`, with :math:`\sigma` the population's complex standard deviation in that
bin (:meth:`posturob_mj.analysis.population.Group.sd`): 1 means "one population SD off on average".

Constraints (inequalities of the SLSQP search, then checked on the result, :class:`SubjectFit`):
for every linear regime of the controller (the DEC: each fitted amplitude's equivalent, its tilt
estimate fully on, and fully off) the loop is stable with its oscillating modes decaying faster than
:data:`posturob_mj.analysis.fit.STABILITY_FLOOR`, its phase margin is at least :data:`MIN_PHASE_MARGIN_DEG`
and its gain margin on a common torque gain at least :data:`MIN_GAIN_MARGIN` both ways: stable with both
torques multiplied by 2 and by 1/2 (the loop is conditionally stable: with too little torque it falls).
The margins in the search are :func:`grid_margins`, the return ratio on a fixed frequency grid (agreeing
with :func:`posturob_mj.control.stability.analyze` to the tolerances of ``tests/test_human_fit.py``).
Where no controller of a kind meets them all (:data:`REACHABLE`), the search holds a share of each
bound (:func:`held_share`, the last paragraph).

The search is in rounds in the free parameters scaled to their bounds: SLSQP, then Nelder-Mead on the
cost with an exact penalty of the constraints' violation, each round from the best point inside the
constraints seen, until a round lowers the cost by less than :data:`CONVERGED_COST`
(:attr:`SubjectFit.converged`). The constraints are margins, minima and maxima over the loop's
crossings (a lower gain margin jumps where a crossing appears or vanishes), so they have kinks and
jumps, where SLSQP alone stalls; the cost has several local minima. A fit is local:
:func:`fit_from_starts` takes the best of several starts, and the population fit starts each subject
from the mean's fit.

Parameters fixed at cited values (:data:`FIXED`): the intrinsic (undelayed) ankle stiffness and
damping, 90 N m/rad and 60 N m s/rad, the start values of the lab's own fit
(COMTEST ``ANALYSIS/MATLAB/Model_SingelPendelCOMrot.m``), inside the values that system identification
of human standing finds (40.5 N m/rad and 68.8 N m s/rad: PMC5664365, Table 1; 94.4 and 10.9: Pasma et
al. 2018, J NeuroEng Rehabil 15:4, Table 3) and below the 64-91 % of mgh that direct measurements of the
ankle's short-range stiffness give (Casadio et al. 2005, Gait Posture 21:410; Loram & Lakie 2002, J
Physiol 545:1041). A tilt FRF does not separate intrinsic from neural stiffness, which act on the same
angle and differ by the delay alone (the reason Pasma et al. add EMG), so they are not free. The hip's are
the ankle's scaled by the gravity stiffness above each joint. The lumped delay is 0.1 s, the motor delay
the controllers' default 50 ms and the sensory 50 ms: the lumped delays system identification of human
standing finds, 0.097 s (PMC5664365, Table 1) and 0.104 s (Pasma et al. 2018, Table 3); fitted under the
margin constraints it went to its lower bound for every subject (the constraint, not the data, set it).
The gravity model's share :math:`\gamma` (``gravity_compensation``) of the independent channel is fixed
at 0, Peterka's model and the lab's (``Model_SingelPendelCOMrot.m``,
:func:`posturob_mj.analysis.fit.lab_controller`): the population's FRFs do not identify it, it trades
against the ankle's ``kp``, which carries the same static stiffness (profile likelihood in
``docs/human-data.md``). The DEC's ankle module's share is free over the range the experiment file
allows, 0 to 1 (1 is Mergner 2010's DEC, which compensates its whole gravity estimate). The model acts on
the vestibular angle, in space, so that with it whole the leg's gain at low frequency is at most 1
whatever the margins (:mod:`posturob_mj.analysis.margin_bounds`), where without it a loop reaches
:math:`W_p k/(k - 1)`; and it acts through the vestibular estimate's filter, so it costs margin
(:data:`REACHABLE`). The DEC's hip module keeps its gravity model whole (below 1 the torso leans, away
from the upright posture its linear form assumes); its tilt estimate is compensated whole (``tilt_gain =
1``, Mergner 2010), only its threshold is fitted. Neither controller has an integral term (``ki`` 0):
Peterka's independent-channel model has none, nor the parameter sets system identification fits
(PMC5664365, Table 1; Pasma et al. 2018, Table 3). Free, the population means' profiles did not identify
it: an integral adds a slow real mode, decaying at about ``ki`` / 300 per second, that the fits' floor on
the decay of real modes (0.02 1/s, :mod:`posturob_mj.analysis.fit`) excludes for small gains, so the
profile stopped at that floor, not at the data; and held at 0 the means' fits cost at most 1.15 more,
inside their 95 % regions (``docs/human-data.md``).

Where no controller meets the constraints (:data:`REACHABLE`, the worst ratio of a margin to its bound
a search of the whole box of :data:`FREE` reaches, < 1: on this robot with the 0.1 s delay, for both
kinds, also with the intrinsic ankle stiffness at the 64-91 % of mgh of the direct measurements,
``bench/intrinsic_feasibility.py``; ``bench/margin_feasibility.py`` against the delay), every fit holds
each margin at the share of its bound that the published human parameter sets meet, the lower of the two
(:func:`held_share`, :func:`posturob_mj.analysis.margin_bounds.published_share`: 0.736, Pasma et al.
2018's), reports itself not feasible (:attr:`SubjectFit.held`), and the population fit reports what
each subject's own FRF demands: the margins of its fit without the constraints, and the least lower
gain margin its low-frequency gain allows (:func:`posturob_mj.experiments.population_fit.bounds`).
"""

from __future__ import annotations

import dataclasses
import functools
import math
from collections.abc import Mapping, Sequence
from types import MappingProxyType

import numpy as np
from scipy import optimize

from posturob_mj.analysis import comtest, margin_bounds
from posturob_mj.analysis.loop_response import Evaluator, GridMargins
from posturob_mj.analysis.population import AMPLITUDES_DEG, freq_hz
from posturob_mj.control.controllers import CONTROLLERS, Controller
from posturob_mj.control.dec import DEC
from posturob_mj.control.independent_channel import IndependentChannel

__all__ = [
    "KINDS",
    "FREE",
    "FIXED",
    "MIN_PHASE_MARGIN_DEG",
    "MIN_GAIN_MARGIN",
    "prts_ramp_rad_s",
    "GridMargins",
    "Evaluator",
    "SubjectFit",
    "build",
    "fixed",
    "regimes",
    "fit_subject",
    "start_values",
    "robust_start",
    "reachable",
    "held_share",
    "ROBUST_START",
    "REACHABLE",
    "margin_slack",
    "N_CONSTRAINTS",
    "fit_from_starts",
    "starts_for",
    "meets_held",
    "search_cost",
    "STOPS",
]

#: Phase margin every fitted loop keeps [deg].
MIN_PHASE_MARGIN_DEG = 30.0
#: Gain margin on a common torque gain every fitted loop keeps, both ways [1]: it stays stable with both
#: torques multiplied by 2 and by 1/2 (a conditionally stable loop: too little torque lets it fall).
MIN_GAIN_MARGIN = 2.0

#: Controller types fitted to the population.
KINDS = (DEC.NAME, IndependentChannel.NAME)

#: Free parameters and bounds (``name`` as ``posturob-mj fit --free``: ``kp.0`` the ankle's).
FREE = MappingProxyType(
    {
        IndependentChannel.NAME: {
            "w_vest": (0.0, 1.0),
            "kp.0": (0.0, 1500.0),
            "kd.0": (0.0, 800.0),
            "kp.1": (0.0, 400.0),
            "kd.1": (0.0, 150.0),
        },
        DEC.NAME: {
            "gravity_compensation.0": (0.0, 1.0),
            "kp.0": (0.0, 1500.0),
            "kd.0": (0.0, 800.0),
            "kp.1": (0.0, 400.0),
            "kd.1": (0.0, 150.0),
            "tilt_threshold_rad_s": (0.0, math.radians(1.0)),
        },
    }
)

#: Start values of every constrained fit: the best point of the search of :data:`REACHABLE` (rounded).
ROBUST_START = MappingProxyType(
    {
        IndependentChannel.NAME: {
            "w_vest": 0.0,
            "kp.0": 942.9,
            "kd.0": 331.1,
            "kp.1": 189.8,
            "kd.1": 11.52,
        },
        DEC.NAME: {
            "gravity_compensation.0": 0.0,
            "kp.0": 924.9,
            "kd.0": 322.4,
            "kp.1": 73.87,
            "kd.1": 13.51,
            "tilt_threshold_rad_s": 0.004,
        },
    }
)

#: The worst ratio of a margin to its bound (:func:`_worst_ratio`, the default constraints) at
#: :data:`ROBUST_START`, the best a search over the whole box of :data:`FREE` found (adaptive Nelder-Mead
#: from each end of the gravity model's range, ``bench/intrinsic_feasibility.py`` reproduces it): below
#: 1, no controller it finds meets every margin with the fixed 0.1 s delay. It ends with the gravity model
#: off: the model acts on the vestibular estimate, whose filter lags. A lower bound of what is reachable.
REACHABLE = MappingProxyType({IndependentChannel.NAME: 0.8390, DEC.NAME: 0.8304})

_ANKLE_K, _ANKLE_B = 90.0, 60.0
_HIP_SHARE = 118.0 / 608.0  # gravity stiffness above the hip / above the ankle, default robot
#: Fixed parameters (module docstring).
FIXED = MappingProxyType(
    {
        "passive_stiffness": (_ANKLE_K, round(_ANKLE_K * _HIP_SHARE, 1)),
        "passive_damping": (_ANKLE_B, round(_ANKLE_B * _HIP_SHARE, 1)),
        "motor_delay_s": 0.05,
        "sensory_delay_s": 0.05,
    }
)
_FIXED_KIND = {
    IndependentChannel.NAME: {"gravity_compensation": 0.0, "ki": ((0.0, 0.0), (0.0, 0.0))},
    DEC.NAME: {"gravity_compensation": (1.0, 1.0), "tilt_gain": 1.0, "ki": (0.0, 0.0)},
}


def fixed(kind: str) -> dict:
    """The values :func:`build` fixes for controller ``kind`` (:data:`FIXED` and the kind's own)."""
    if kind not in KINDS:
        raise ValueError(f"kind: expected one of {', '.join(KINDS)}, got {kind!r}")
    return {**FIXED, **_FIXED_KIND[kind]}


def _thresholded(kind: str) -> bool:
    """Controller ``kind`` has a tilt-velocity threshold: one linear equivalent per PRTS amplitude
    (``for_ramp_velocity``), and its tilt estimate fully on and fully off as the limits."""
    return hasattr(CONTROLLERS[kind], "for_ramp_velocity")


def prts_ramp_rad_s(amplitude_deg: float) -> float:
    """The tilt velocity of the lab's PRTS of ``amplitude_deg`` peak to peak [rad/s]: its ramps are
    constant, the largest step of COMTEST's rebuilt stimulus (``PRTSinfo.m``) per sample."""
    x = comtest.prts_stimulus()
    per_deg = float(np.max(np.abs(np.diff(x)))) * comtest.COMTEST_SAMPLE_RATE_HZ / float(np.ptp(x))
    return math.radians(per_deg * amplitude_deg)


def _assign(kwargs: dict, name: str, value: float) -> None:
    """Set ``name`` (a field, or ``field.i``: element i of a pair, the diagonal of a 2x2) in ``kwargs``."""
    field, _, index = name.partition(".")
    if not index:
        kwargs[field] = value
        return
    i = int(index)
    seq = list(kwargs[field])
    if isinstance(seq[i], (tuple, list)):
        row = list(seq[i])
        row[i] = value
        seq[i] = tuple(row)
    else:
        seq[i] = value
    kwargs[field] = tuple(seq)


def build(kind: str, values: Mapping[str, float]) -> Controller:
    """The controller ``kind`` with the free ``values`` and :data:`FIXED` (class defaults elsewhere)."""
    if kind not in KINDS:
        raise ValueError(f"kind: expected one of {', '.join(KINDS)}, got {kind!r}")
    cls = CONTROLLERS[kind]
    default = cls()
    kw = {f.name: getattr(default, f.name) for f in dataclasses.fields(cls)}
    kw.update(fixed(kind))
    for n, v in values.items():
        _assign(kw, n, float(v))
    return cls(**kw)


def start_values(kind: str) -> dict:
    """The class defaults of the free parameters, the start of every fit."""
    ctrl = build(kind, {})
    out = {}
    for n in FREE[kind]:
        field, _, index = n.partition(".")
        v = getattr(ctrl, field)
        if index:
            v = v[int(index)]
            if isinstance(v, (tuple, list)):
                v = v[int(index)]
        out[n] = float(v)
    return out


def regimes(kind: str, values: Mapping[str, float], amplitudes_deg: Sequence[float]) -> list[Controller]:
    """The linear controllers of ``values``: one per amplitude (the DEC's ramp equivalents), then for a
    DEC its tilt estimate fully on and fully off (the limits of every amplitude)."""
    ctrl = build(kind, values)
    if not _thresholded(kind):
        return [ctrl] * len(amplitudes_deg)
    out = [ctrl.for_ramp_velocity(prts_ramp_rad_s(a)) for a in amplitudes_deg]
    on = dataclasses.replace(ctrl, tilt_threshold_rad_s=0.0)
    off = dataclasses.replace(ctrl, tilt_gain=0.0, tilt_threshold_rad_s=0.0)
    return out + [on, off]


@dataclasses.dataclass(frozen=True)
class SubjectFit:
    """One controller fitted to one target.

    Attributes
    ----------
    kind : str
    amplitudes_deg : tuple of float
        The amplitudes fitted.
    values : dict
        The free parameters' fitted values (:data:`FREE`).
    h : ndarray of complex, shape (2, 2, 11)
        The model's FRFs at both amplitudes (fitted or not), markers, bins [deg/deg].
    error : ndarray, shape (2,)
        RMS normalized error at each amplitude (module docstring), fitted or held out.
    within_sd : ndarray, shape (2,)
        Share of bins up to 1 Hz (both markers) within one population SD, per amplitude.
    margins : list of GridMargins
        One per regime (:func:`regimes`).
    feasible : bool
        Every regime meets the constraints.
    n_evaluations : int
    held : float
        The share of each constraint's bound the search held (1: the constraints as stated; less where
        no controller of the kind meets them, :func:`reachable`).
    stop : str
        Why the search ended (:data:`STOPS`): ``converged``, a round after one that moved lowered the
        cost by less than :data:`CONVERGED_COST`; ``did not move``, its first round did (the start is a
        fixed point of the search, a minimum or a stall: it cannot tell which); ``round cap``; ``no point
        inside`` the constraints seen. :attr:`converged` is ``stop == "converged"``.
    """

    kind: str
    amplitudes_deg: tuple
    values: dict
    h: np.ndarray
    error: np.ndarray
    within_sd: np.ndarray
    margins: list
    feasible: bool
    n_evaluations: int
    held: float = 1.0
    stop: str = "converged"

    @property
    def converged(self) -> bool:
        """The search converged (:attr:`stop`): not at its start, nor at a cap."""
        return self.stop == "converged"

    @property
    def cost(self) -> float:
        """The search's cost ``0.5 sum z^2`` over the fitted amplitudes (all bins, both markers), from the
        RMS errors: ``0.5 * 22 * error**2`` per amplitude."""
        return search_cost(self.error, self.amplitudes_deg)

    @property
    def least_margins(self) -> dict:
        """The worst phase, gain (both ways) and delay margin over the regimes."""
        m = self.margins
        return {
            "phase_margin_deg": min(x.phase_margin_deg for x in m),
            "gain_margin_upper": min(x.gain_margin_upper for x in m),
            "gain_margin_lower": max(x.gain_margin_lower for x in m),
            "delay_margin_s": min(x.delay_margin_s for x in m),
        }


def _amp_index(amplitudes_deg) -> list[int]:
    idx = []
    for a in amplitudes_deg:
        if a not in AMPLITUDES_DEG:
            raise ValueError(f"amplitudes_deg: expected values of {AMPLITUDES_DEG}, got {a!r}")
        idx.append(AMPLITUDES_DEG.index(a))
    return idx


#: The constraints aim this far inside each margin (relative), so that the result meets it.
_INSIDE = 0.002


#: Number of constraints per regime (:func:`_slack`).
N_CONSTRAINTS = 4


def _slack(m: GridMargins, min_pm: float, min_gm: float) -> np.ndarray:
    """The constraints as values that must be >= 0 (relative): decay floor, phase margin, upper gain
    margin (``gain_margin_upper >= min_gm``) and lower gain margin (``gain_margin_lower <= 1/min_gm``:
    the loop also stands a common *reduction* of the torques by ``min_gm``); -1 each for an unstable
    loop."""
    if not m.stable or not math.isfinite(m.decay_excess):
        return np.full(N_CONSTRAINTS, -1.0)
    pm = m.phase_margin_deg / (min_pm * (1.0 + _INSIDE)) - 1.0 if min_pm > 0 else 1.0
    gm = min(m.gain_margin_upper, 1e3) / (min_gm * (1.0 + _INSIDE)) - 1.0 if min_gm > 1 else 1.0
    inv_lower = 1.0 / m.gain_margin_lower if m.gain_margin_lower > 1e-3 else 1e3
    gl = inv_lower / (min_gm * (1.0 + _INSIDE)) - 1.0 if min_gm > 1 else 1.0
    return np.array([-m.decay_excess, min(pm, 10.0), gm, min(gl, 10.0)])


#: The margin constraints of a :class:`GridMargins` as values that must be >= 0 (:func:`_slack`).
margin_slack = _slack


#: Tolerance of the decay floor in the check of a result [1/s]: the search's constraint tolerance
#: (a mode decaying at 0.2499/s for 0.25/s is not a different loop).
_DECAY_TOLERANCE = 1e-3


def _meets(m: GridMargins, min_pm: float, min_gm: float) -> bool:
    """``m`` meets the constraints: stable, the decay floor (to :data:`_DECAY_TOLERANCE`), the margins."""
    return bool(
        m.stable
        and m.decay_excess <= _DECAY_TOLERANCE
        and m.phase_margin_deg >= min_pm
        and m.gain_margin_upper >= min_gm
        and m.gain_margin_lower * min_gm <= 1.0
    )


def _margin_regimes(kind: str, ctrls: list) -> list:
    """The regimes whose margins are constrained. The DEC's tilt estimate reads the foot's rate in
    space (the gyro less the joint rates), which the body's own motion does not change: it is outside
    the loop, and every amplitude's equivalent has the same loop, but for the estimate's own leak, a
    real mode at -1/``tilt_leak_tc_s`` (``tests/test_human_fit.py`` checks that the margins of the
    estimate fully on and fully off agree). The estimate fully on is checked."""
    return ctrls[-2:-1] if _thresholded(kind) else ctrls[:1]


def margin_controllers(kind: str, values: Mapping[str, float]) -> list[Controller]:
    """The linear controllers of ``values`` whose margins a fit constrains (:func:`regimes` at
    :data:`AMPLITUDES_DEG`, then :func:`_margin_regimes`): one."""
    return _margin_regimes(kind, regimes(kind, values, AMPLITUDES_DEG))


_ROBUST_STARTS: dict = {}


class _Found(Exception):
    """A point inside the constraints, ending the search for one."""

    def __init__(self, z):
        self.z = np.array(z, dtype=float)


def _worst_ratio(kind: str, values: Mapping, min_pm: float, min_gm: float, evaluator: Evaluator) -> float:
    """The worst of ``PM / min_pm``, ``GM_upper / min_gm`` and ``1 / (GM_lower min_gm)`` over the
    constrained regimes (>= 1: every constraint met); -10 less the decay excess where a regime is
    unstable or decays slower than the floor."""
    score = math.inf
    for c in margin_controllers(kind, values):
        m = evaluator.margins(evaluator.form(c))
        if not m.stable or m.decay_excess > 0.0:
            return -10.0 - (m.decay_excess if math.isfinite(m.decay_excess) else 10.0)
        score = min(
            score,
            m.phase_margin_deg / max(min_pm, 1e-9),
            m.gain_margin_upper / max(min_gm, 1.0),
            1.0 / max(m.gain_margin_lower * max(min_gm, 1.0), 1e-3),
        )
    return score


def _robust(kind: str, min_pm: float, min_gm: float, evaluator: Evaluator) -> tuple[dict, float]:
    """Free values as far inside the constraints as a search finds, and their worst ratio
    (:func:`_worst_ratio`): Nelder-Mead from :func:`start_values` (the DEC from the independent
    channel's result) and from :data:`ROBUST_START`, stopped once every regime is 2 % inside; the
    better. Cached per kind and constraints."""
    key = (kind, min_pm, min_gm, id(evaluator))
    if key in _ROBUST_STARTS:
        return _ROBUST_STARTS[key]
    bounds = FREE[kind]
    names = tuple(bounds)
    lo = np.array([bounds[n][0] for n in names])
    hi = np.array([bounds[n][1] for n in names])

    def worst(z):
        score = _worst_ratio(
            kind, dict(zip(names, lo + np.clip(z, 0.0, 1.0) * (hi - lo))), min_pm, min_gm, evaluator
        )
        if score >= 1.02:
            raise _Found(z)
        return -score

    start = start_values(kind)
    if kind == DEC.NAME:  # the loops share their structure: from the independent channel's robust values
        ic, _ = _robust(IndependentChannel.NAME, min_pm, min_gm, evaluator)
        start.update({n: v for n, v in ic.items() if n in start})
    best = (math.inf, None)
    for st in (start, ROBUST_START[kind]):  # the class's gravity model whole, and the default's best
        x0 = np.clip([(st[n] - lo[i]) / (hi[i] - lo[i]) for i, n in enumerate(names)], 0.01, 0.99)
        try:
            res = optimize.minimize(worst, x0, method="Nelder-Mead", options={"maxfev": 1500})
            found = (res.fun, res.x)
        except _Found as inside:
            found = (-math.inf, inside.z)
        best = min(best, found, key=lambda b: b[0])
        if best[0] == -math.inf:
            break
    z = best[1]
    out = dict(zip(names, (float(v) for v in lo + np.clip(z, 0.0, 1.0) * (hi - lo))))
    _ROBUST_STARTS[key] = (out, _worst_ratio(kind, out, min_pm, min_gm, evaluator))
    return _ROBUST_STARTS[key]


def robust_start(kind: str, min_pm: float, min_gm: float, evaluator: Evaluator) -> dict:
    """Free values inside the constraints for every regime, or as far inside as :func:`_robust` finds
    (where no controller of ``kind`` meets them: :data:`REACHABLE`): :data:`ROBUST_START` for the
    default constraints."""
    if (min_pm, min_gm) == (MIN_PHASE_MARGIN_DEG, MIN_GAIN_MARGIN):
        return dict(ROBUST_START[kind])
    return _robust(kind, min_pm, min_gm, evaluator)[0]


def reachable(kind: str, min_pm: float, min_gm: float, evaluator: Evaluator) -> float:
    """The share of the constraints a controller of ``kind`` reaches: :data:`REACHABLE` for the default
    constraints, else from :func:`_robust` (capped at 1)."""
    if (min_pm, min_gm) == (MIN_PHASE_MARGIN_DEG, MIN_GAIN_MARGIN):
        return REACHABLE[kind]
    return min(1.0, _robust(kind, min_pm, min_gm, evaluator)[1])


def held_share(kind: str, min_pm: float, min_gm: float, evaluator: Evaluator) -> float:
    """The share of each margin's bound a fit of ``kind`` holds: 1 where the constraints are dropped
    (``min_pm <= 0`` and ``min_gm <= 1``) or a controller of the kind meets them (:func:`reachable`);
    else the share the published human sets meet (:func:`~posturob_mj.analysis.margin_bounds.
    published_share`), at most 99 % of the reachable one (the search needs room inside it)."""
    if min_pm <= 0 and min_gm <= 1:
        return 1.0
    share = reachable(kind, min_pm, min_gm, evaluator)
    if share >= 1.0:
        return 1.0
    return min(margin_bounds.published_share(min_pm, max(min_gm, 1.0)), 0.99 * share)


#: A restart of the search that lowers the cost (:func:`fit_subject`'s ``0.5 sum z^2``) by less than this
#: ends it: 4 N times the cost is -2 log L of a group mean of N (:mod:`posturob_mj.analysis.profile`), so
#: for N = 49 this is 0.2 in -2 log L, 5 % of the 95 % profile threshold (3.84).
CONVERGED_COST = 1e-3
#: Why a search ended (:attr:`SubjectFit.stop`).
STOPS = ("converged", "did not move", "round cap", "no point inside")
#: Rounds at most per search (SLSQP, then Nelder-Mead, each from the best point inside the constraints
#: found so far).
MAX_RESTARTS = 12
#: Nelder-Mead evaluations per free parameter in a round's polish.
POLISH_EVALUATIONS = 100
#: A point is inside the constraints when every slack (:func:`_slack`) is at least this: the slacks aim
#: :data:`_INSIDE` inside each margin, so a point this far below 0 still meets the margin, and a fit's own
#: result (on the slacks' boundary, to rounding) is inside.
_FEASIBLE = -1e-9


def fit_subject(
    H: np.ndarray,
    sd: np.ndarray,
    kind: str,
    *,
    amplitudes_deg: Sequence[float] = AMPLITUDES_DEG,
    evaluator: Evaluator | None = None,
    min_phase_margin_deg: float = MIN_PHASE_MARGIN_DEG,
    min_gain_margin: float = MIN_GAIN_MARGIN,
    start: Mapping[str, float] | None = None,
    max_nfev: int = 60,
    restarts: int = MAX_RESTARTS,
    polish: int = POLISH_EVALUATIONS,
    hold: Mapping[str, float] | None = None,
    near_start: bool = False,
) -> SubjectFit:
    """Fit controller ``kind`` to the FRFs ``H`` at ``amplitudes_deg`` under the margin constraints.

    Where no controller of ``kind`` meets the constraints (:func:`reachable` < 1), the search holds
    every margin at the share of its bound of :func:`held_share` (:attr:`SubjectFit.held`); the fit is
    then not ``feasible``.

    Parameters
    ----------
    H, sd : ndarray, shape (2, 2, 11)
        Target FRFs (complex) and the population's complex SD, per amplitude
        (:data:`~posturob_mj.analysis.population.AMPLITUDES_DEG`), marker and bin.
    kind : str
        One of :data:`KINDS`.
    amplitudes_deg : sequence of float
        The amplitudes fitted; the others are predicted (held out).
    min_phase_margin_deg, min_gain_margin : float
        The constraints: phase margin, gain margins both ways (``GM_upper >= min_gain_margin``,
        ``GM_lower <= 1/min_gain_margin``); 0 and 1 drop them (stability and the decay floor hold).
    start : mapping, optional
        Start values (default :func:`start_values`).
    max_nfev : int
        Cap on the iterations of each SLSQP run (the search restarts until it converges,
        :data:`CONVERGED_COST`, at most ``restarts`` runs).
    restarts : int
        Rounds at most (default :data:`MAX_RESTARTS`).
    polish : int
        Nelder-Mead evaluations per free parameter in each round's polish (0: none, SLSQP alone).
    hold : mapping, optional
        Free parameters held at these values (left out of the search: a profile of the cost,
        :mod:`posturob_mj.analysis.profile`).
    near_start : bool
        Where ``start`` lies outside the constraints, search from the last point inside them on the
        segment from :func:`robust_start` to it (a profile's inner fit, whose start is its neighbour's
        result on the constraints' boundary, stays near it) rather than from :func:`robust_start`; where
        that lies outside them too (with a ``hold`` it need not meet them), from ``start`` itself.
    """
    H = np.asarray(H, dtype=complex)
    sd = np.asarray(sd, dtype=float)
    if H.shape != (2, 2, 11) or sd.shape != (2, 2, 11):
        raise ValueError(f"H, sd: expected shape (2, 2, 11), got {H.shape}, {sd.shape}")
    if not (np.all(np.isfinite(H)) and np.all(sd > 0)):
        raise ValueError("H, sd: expected finite FRFs and positive SDs")
    fit_idx = _amp_index(amplitudes_deg)
    ev = evaluator if evaluator is not None else Evaluator()
    ev.forget_forms()  # a form cache left by earlier fits moves the search's path where the cost is flat
    problem = _Problem.held(kind, H, sd, fit_idx, ev, min_phase_margin_deg, min_gain_margin, hold)
    z = problem.start_point(start or start_values(kind), near_start)
    z, stop = problem.search(z, max_nfev, restarts, polish)
    values, h, margins = problem.evaluate(z)
    feasible = all(_meets(m, min_phase_margin_deg, min_gain_margin) for m in margins)
    err = _errors(h, H, sd)
    return SubjectFit(
        kind, tuple(amplitudes_deg), values, h, *err, margins, feasible, problem.count, problem.share, stop
    )


class _Problem:
    """The constrained least-squares problem of :func:`fit_subject` in the free parameters scaled to
    their bounds (``z`` in [0, 1]): cost, constraints (:func:`_slack`, cached), the best point inside
    the constraints seen, the search."""

    def __init__(self, kind, H, sd, fit_idx, ev, min_pm, min_gm, hold=None):
        self.kind, self.H, self.sd, self.fit_idx, self.ev = kind, H, sd, fit_idx, ev
        self.min_pm, self.min_gm = min_pm, min_gm
        self.hold = {n: float(v) for n, v in (hold or {}).items()}
        unknown = set(self.hold) - set(FREE[kind])
        if unknown:
            raise ValueError(f"hold: expected free parameters of {kind}, got {sorted(unknown)}")
        bounds = {n: b for n, b in FREE[kind].items() if n not in self.hold}
        self.names = tuple(bounds)
        self.lo = np.array([bounds[n][0] for n in self.names])
        self.scale = np.array([bounds[n][1] for n in self.names]) - self.lo
        self.count, self.best, self._cache = 0, (math.inf, None), {}
        self.share, self.robust = 1.0, None

    @classmethod
    def held(cls, kind, H, sd, fit_idx, ev, min_pm=MIN_PHASE_MARGIN_DEG, min_gm=MIN_GAIN_MARGIN, hold=None):
        """The problem of a fit under the constraints ``min_pm`` [deg] and ``min_gm``, each held at the
        share :func:`held_share` of its bound (``share``), with :func:`robust_start` for those bounds
        (``robust``, :meth:`start_point`'s)."""
        share = held_share(kind, min_pm, min_gm, ev)
        gm = max(1.0, min_gm * share) if min_gm > 1 else min_gm
        problem = cls(kind, H, sd, fit_idx, ev, min_pm * share, gm, hold)
        problem.share = share
        problem.robust = functools.partial(robust_start, kind, min_pm, min_gm, ev)
        return problem

    def scaled(self, values: Mapping[str, float]) -> np.ndarray:
        x = np.array([values[n] for n in self.names], dtype=float)
        return np.clip((x - self.lo) / self.scale, 0.0, 1.0)

    def start_point(self, values: Mapping[str, float], near_start: bool) -> np.ndarray:
        """Where the search starts (:func:`fit_subject`'s ``near_start``): ``values``, or where they lie
        outside the constraints :attr:`robust`'s values (:meth:`held`) or the last point inside on the
        segment from them; where those lie outside too (a held value they do not meet), ``values``: the
        first SLSQP run and its penalty polish find the way inside."""
        z = self.scaled(values)
        if self.inside(z):
            return z
        r = self.scaled(self.robust())
        if not near_start:
            return r
        return self.last_inside(r, z) if self.inside(r) else z

    def inside(self, z) -> bool:
        """``z`` meets every constraint (to :data:`_FEASIBLE`)."""
        return bool(np.min(self.cached(z)[1]) >= _FEASIBLE)

    def evaluate(self, z):
        values = {**self.hold, **dict(zip(self.names, self.lo + z * self.scale))}
        values = {n: values[n] for n in FREE[self.kind]}
        ctrls = regimes(self.kind, values, AMPLITUDES_DEG)
        h = np.stack([self.ev.frf(self.ev.form(c)) for c in ctrls[:2]])
        margins = [self.ev.margins(self.ev.form(c)) for c in _margin_regimes(self.kind, ctrls)]
        return values, h, margins

    def cached(self, z):
        key = z.tobytes()
        if key not in self._cache:
            self.count += 1
            try:
                _, h, margins = self.evaluate(z)
                r = ((h - self.H) / self.sd)[self.fit_idx].ravel()
                cost = 0.5 * float(np.sum(np.abs(r) ** 2))
                cons = np.concatenate([_slack(m, self.min_pm, self.min_gm) for m in margins])
            except (ValueError, np.linalg.LinAlgError):
                cost, cons = 1e6, np.full(N_CONSTRAINTS, -1.0)
            if len(self._cache) > 64:
                self._cache.clear()
            self._cache[key] = (cost, cons)
            if np.min(cons) >= _FEASIBLE and cost < self.best[0]:
                self.best = (cost, z.copy())
        return self._cache[key]

    def search(self, z, max_nfev: int, restarts: int = 12, polish: int = 100) -> tuple[np.ndarray, str]:
        """Rounds of SLSQP from ``z`` (:meth:`_slsqp`) and then Nelder-Mead from the best point inside
        the constraints found (:meth:`_polish`: SLSQP stalls where a constraint has a kink), each round
        from the best point so far, until a round lowers the cost by less than :data:`CONVERGED_COST`
        or after ``restarts`` rounds; the best point inside the constraints seen (the end of the first
        SLSQP run where none was seen) and why it stopped (:attr:`SubjectFit.stop`)."""
        z = np.clip(z, 0.0, 1.0)
        last = self.cached(z)[0] if self.inside(z) else math.inf
        for i in range(restarts):
            end = self._slsqp(z, max_nfev)
            if self.best[1] is None and polish > 0:
                self._polish(z, polish)  # the exact penalty leads inside from a start just outside
            if self.best[1] is None:
                return end, "no point inside"
            if polish > 0:
                self._polish(self.best[1], polish)
            cost, best = self.best
            if last - cost < CONVERGED_COST:
                return best, "converged" if i else "did not move"
            last, z = cost, best
        return self.best[1], "round cap"

    def _polish(self, z, evaluations: int) -> None:
        """Adaptive Nelder-Mead from ``z`` on the cost plus 1000 times the constraints' violation (an
        exact penalty: outside the constraints it never pays), at most ``evaluations`` per free
        parameter; the points inside the constraints it visits update the best."""

        def penalized(z_):
            if np.any(z_ < 0.0) or np.any(z_ > 1.0):
                return 1e6
            cost, cons = self.cached(z_)
            return cost + 1e3 * float(np.sum(np.maximum(0.0, -cons)))

        optimize.minimize(
            penalized,
            z,
            method="Nelder-Mead",
            options={
                "maxfev": evaluations * len(self.names),
                "adaptive": True,
                "xatol": 1e-7,
                "fatol": 0.1 * CONVERGED_COST,
            },
        )

    def _slsqp(self, z, max_nfev: int) -> np.ndarray:
        """One SLSQP run from ``z`` (at most ``max_nfev`` iterations); where it ends outside the
        constraints (its iterates cross them), the point where the segment from the best point inside
        them seen to its end leaves them is also tried (bisection, 12 steps). Its end."""
        res = optimize.minimize(
            lambda z_: self.cached(z_)[0],
            z,
            method="SLSQP",
            bounds=[(0.0, 1.0)] * len(self.names),
            constraints=[{"type": "ineq", "fun": lambda z_: self.cached(z_)[1]}],
            options={"maxiter": max_nfev, "ftol": 0.1 * CONVERGED_COST, "eps": 1e-4},
        )
        end = np.clip(res.x, 0.0, 1.0)
        best = self.best[1]
        if not (self.inside(end) or best is None):
            self.last_inside(best.copy(), end, 12)
        return end

    def last_inside(self, inside, outside, steps: int = 20) -> np.ndarray:
        """The last point inside the constraints on the segment from ``inside`` (a point inside them) to
        ``outside``, to ``2**-steps`` of its length (bisection; each point inside updates the best)."""
        for _ in range(steps):
            mid = 0.5 * (inside + outside)
            if self.inside(mid):
                inside = mid
            else:
                outside = mid
        return inside


def search_cost(error: Sequence[float], amplitudes_deg: Sequence[float] = AMPLITUDES_DEG) -> float:
    """The search's cost ``0.5 sum z^2`` over ``amplitudes_deg`` from the RMS errors ``error`` (shape
    (2,), per amplitude of :data:`~posturob_mj.analysis.population.AMPLITUDES_DEG`): ``0.5 * 22 *
    error**2`` per amplitude fitted (11 bins, 2 markers)."""
    idx = [AMPLITUDES_DEG.index(a) for a in amplitudes_deg]
    return 0.5 * 2 * freq_hz().size * float(np.sum(np.asarray(error, dtype=float)[idx] ** 2))


def meets_held(fit: SubjectFit) -> bool:
    """Every constrained regime of ``fit`` meets the default constraints at the share :attr:`SubjectFit.held`
    of their bounds that its search held (the search's own constraints)."""
    pm, gm = MIN_PHASE_MARGIN_DEG * fit.held, max(1.0, MIN_GAIN_MARGIN * fit.held)
    return all(_meets(m, pm, gm) for m in fit.margins)


def fit_from_starts(H, sd, kind: str, starts: Sequence[Mapping[str, float]], **kwargs) -> SubjectFit:
    """:func:`fit_subject` from each of ``starts``; the feasible fit with the least error over the fitted
    amplitudes (any fit if none is feasible)."""
    fits = [fit_subject(H, sd, kind, start=st, **kwargs) for st in starts]
    idx = _amp_index(kwargs.get("amplitudes_deg", AMPLITUDES_DEG))

    def key(f):
        return (not (f.feasible or meets_held(f)), float(np.sum(f.error[idx] ** 2)))

    best = min(fits, key=key)
    return dataclasses.replace(best, n_evaluations=sum(f.n_evaluations for f in fits))


def starts_for(kind: str, start: Mapping[str, float]) -> list[dict]:
    """The starts of a fit from ``start``: for a DEC also with its tilt threshold 0 (the estimate always
    on: a search from one side of the threshold seldom crosses to the other)."""
    if not _thresholded(kind):
        return [dict(start)]
    return [dict(start), dict(start, tilt_threshold_rad_s=0.0)]


def _errors(h: np.ndarray, H: np.ndarray, sd: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """RMS normalized error per amplitude (all bins, both markers) and the share of bins up to 1 Hz
    within one SD, shape (2,) each."""
    z = np.abs(h - H) / sd  # (2, 2, 11)
    err = np.sqrt(np.mean(z**2, axis=(1, 2)))
    upto = freq_hz() <= 1.0
    within = np.mean(z[:, :, upto] <= 1.0, axis=(1, 2))
    return err, within
