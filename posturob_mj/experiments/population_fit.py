"""The lab's normal population fitted subject by subject, on every core or a Dask cluster, and its mean.

:func:`fit_population` fits, for each subject of a group (:mod:`posturob_mj.analysis.population`) and
each controller of :data:`posturob_mj.analysis.human_fit.KINDS`, two parameter sets
(:func:`posturob_mj.analysis.human_fit.fit_subject`): one to the 0.5 and 1 deg FRFs together, and one to
0.5 deg alone, which then predicts that subject's 1 deg FRF (held out). It also fits the group's mean the
same way, once more without the margin constraints (the least margins the data demand), and, with
``bootstrap``, the mean of subjects drawn with replacement, for confidence intervals of the mean's
parameters. :func:`write` puts

=========================  ===========================================================================
file                       content
=========================  ===========================================================================
population.csv             one row per subject and controller: parameters, margins, fit and held-out
                           errors, whether each search converged (:data:`COLUMNS`)
population.json            the same rows, the summary (medians and IQRs, the held-out comparison), the
                           mean's fits with their intervals
mean/fitted.toml           an experiment file: the DEC fitted to the mean, COMTEST's 1 deg PRTS
bode_population.png        the humans' mean +- SD with both controllers' mean fits, 0.5 and 1 deg
=========================  ===========================================================================

into the output folder, refusing to replace files without ``force``. :func:`confirm` runs a fitted
controller in MuJoCo (standing foot) on the ideal robot and the robot as built.

Work is spread as :mod:`posturob_mj.experiments.sweep` spreads variants: processes started with
``forkserver`` (never ``fork``), or tasks on a Dask cluster (``scheduler``).
"""

from __future__ import annotations

import csv
import dataclasses
import io
import json
import math
from collections.abc import Callable, Iterable, Iterator, Sequence
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from pathlib import Path

import numpy as np

from posturob_mj.analysis import human_fit, human_fixed, margin_bounds, population, population_plot
from posturob_mj.analysis import profile as profile_intervals
from posturob_mj.analysis import report as analysis
from posturob_mj.control import stability
from posturob_mj.control.dec import DEC
from posturob_mj.control.independent_channel import IndependentChannel
from posturob_mj.experiments import sweep
from posturob_mj.experiments.scenario import Scenario
from posturob_mj.io import atomic
from posturob_mj.io.toml_files import toml_text

__all__ = [
    "COLUMNS",
    "Row",
    "PopulationFit",
    "fit_population",
    "summary",
    "experiment_data",
    "confirm",
    "write",
    "fixed_parameters",
    "bounds",
    "OUTPUTS",
    "MEAN_KIND",
    "COMPARED",
]

OUTPUTS = ("population.csv", "population.json", "mean/fitted.toml", "bode_population.png")
#: The controller type whose fit to the mean is written as ``mean/fitted.toml`` and confirmed in MuJoCo.
MEAN_KIND = DEC.NAME
#: The held-out comparison: the share of subjects whose 1 deg FRF the first predicts better than the second.
COMPARED = (DEC.NAME, IndependentChannel.NAME)
_PARAMS = tuple(dict.fromkeys(n for k in human_fit.KINDS for n in human_fit.FREE[k]))
#: The relaxed fit's columns (``relaxed_`` + name): the least margins the subject's own FRF demands.
_RELAXED = (
    "phase_margin_deg",
    "gain_margin_upper",
    "gain_margin_lower",
    "delay_margin_s",
    "fit_error_0.5deg",
    "fit_error_1deg",
    "within_sd_0.5deg",
    "within_sd_1deg",
)
#: The low-frequency bound's columns (+ ``_0.5deg``, ``_1deg``): the leg's gain at 0.05 Hz and the least
#: lower gain margin it allows, from it and from the least gain within one SD of it (:func:`bounds`).
_BOUNDS = ("lowfreq_gain", "least_gain_margin_lower", "least_gain_margin_lower_within_sd")
#: Columns of population.csv.
COLUMNS = (
    ("subject", "eyes", "controller", "feasible")
    + _PARAMS
    + ("phase_margin_deg", "gain_margin_upper", "gain_margin_lower", "delay_margin_s")
    + ("fit_error_0.5deg", "fit_error_1deg", "within_sd_0.5deg", "within_sd_1deg")
    + ("heldout_fit_error_0.5deg", "heldout_error_1deg", "heldout_within_sd_1deg", "heldout_feasible")
    + ("converged", "heldout_converged")
    + tuple(f"relaxed_{n}" for n in _RELAXED)
    + tuple(f"{n}_{a}" for n in _BOUNDS for a in ("0.5deg", "1deg"))
)


@dataclasses.dataclass(frozen=True)
class Row:
    """One subject and controller: the joint fit and the held-out one (0.5 deg alone)."""

    subject: str
    eyes: str
    joint: human_fit.SubjectFit
    heldout: human_fit.SubjectFit
    relaxed: human_fit.SubjectFit | None = None
    bounds: dict | None = None

    def as_dict(self) -> dict:
        j, h = self.joint, self.heldout
        d = {"subject": self.subject, "eyes": self.eyes, "controller": j.kind, "feasible": j.feasible}
        d.update({n: j.values.get(n, math.nan) for n in _PARAMS})
        d.update(j.least_margins)
        d.update(
            {
                "fit_error_0.5deg": j.error[0],
                "fit_error_1deg": j.error[1],
                "within_sd_0.5deg": j.within_sd[0],
                "within_sd_1deg": j.within_sd[1],
                "heldout_fit_error_0.5deg": h.error[0],
                "heldout_error_1deg": h.error[1],
                "heldout_within_sd_1deg": h.within_sd[1],
                "heldout_feasible": h.feasible,
                "converged": j.converged,
                "heldout_converged": h.converged,
            }
        )
        r = self.relaxed
        rel = dict(r.least_margins) if r is not None else {}
        if r is not None:
            for i, a in enumerate(("0.5deg", "1deg")):
                rel[f"fit_error_{a}"], rel[f"within_sd_{a}"] = r.error[i], r.within_sd[i]
        d.update({f"relaxed_{n}": rel.get(n, math.nan) for n in _RELAXED})
        for n in _BOUNDS:
            for i, a in enumerate(("0.5deg", "1deg")):
                d[f"{n}_{a}"] = self.bounds[n][i] if self.bounds else math.nan
        return {k: (float(v) if isinstance(v, (float, np.floating)) else v) for k, v in d.items()}


@dataclasses.dataclass(frozen=True)
class PopulationFit:
    """:func:`fit_population`'s outcome.

    Attributes
    ----------
    group : posturob_mj.analysis.population.Group
    rows : list of Row
        Per subject and controller (empty if the subjects were not fitted one by one).
    mean : dict
        Per controller: ``joint``, ``heldout`` and ``relaxed`` :class:`~posturob_mj.analysis.human_fit.
        SubjectFit` of the group mean, ``margins`` (exact, :func:`posturob_mj.control.stability.analyze`,
        per constrained regime), ``bootstrap`` (values of the resampled means' joint fits) and, if asked,
        ``profile`` (:class:`posturob_mj.analysis.profile.Profile` of the joint fit).
    """

    group: population.Group
    rows: list
    mean: dict


_EVALUATOR: list = []


def _evaluator() -> human_fit.Evaluator:
    """One evaluator per process (the plant's responses are computed once), its form cache started
    again for each task (and by :func:`~posturob_mj.analysis.human_fit.fit_subject` for each fit: the
    DEC's two starts), so that a fit's result does not depend on which fits the process ran before (nor,
    with several workers, on how the fits were shared out)."""
    if not _EVALUATOR:
        _EVALUATOR.append(human_fit.Evaluator())
    _EVALUATOR[0].forget_forms()
    return _EVALUATOR[0]


#: SLSQP iterations per round of a subject's fit and of the mean's, the rounds at most of each search
#: (SLSQP then Nelder-Mead, each from the best point so far, :func:`posturob_mj.analysis.human_fit.
#: fit_subject`) and the Nelder-Mead polish of each round (evaluations per free parameter). The mean's
#: are those its fits converge within (``docs/human-data.md``: the independent channel's eyes-closed fit
#: took 12 rounds), with room; its intervals are read around it. A subject starts from the mean's fit,
#: which lies on the held constraints' boundary: from there SLSQP alone does not move (the margins have
#: kinks), and a subject's search without the polish ended at its start, so every subject's round has a
#: polish (``bench/held_search_check.py``; ``docs/human-data.md``, *What the refit shows*). Every fit
#: says whether it converged. The bootstrap's resampled means are fitted as the mean is: with fewer
#: iterations their search stops nearer its start than the mean's, and their interval need not hold the
#: mean's own fit.
SUBJECT_ITERATIONS, MEAN_ITERATIONS = 15, 60
SUBJECT_RESTARTS, MEAN_RESTARTS = 2, 30
SUBJECT_POLISH, MEAN_POLISH = 40, 100


def _task(
    kind: str,
    H: np.ndarray,
    sd: np.ndarray,
    what: str,
    start: dict | list[dict],
    iterations: int = MEAN_ITERATIONS,
    restarts: int = MEAN_RESTARTS,
    polish: int = MEAN_POLISH,
    hold: dict | None = None,
) -> human_fit.SubjectFit:
    """One fit from ``start`` (or the best from each of a list of starts): ``what`` is ``joint`` (both
    amplitudes), ``heldout`` (0.5 deg) or ``unconstrained`` (both, no margin constraints); ``hold``, free
    parameters held at given values (:func:`~posturob_mj.analysis.human_fit.fit_subject`). A start outside
    the constraints is searched from the last point inside them on the segment to it from
    :func:`~posturob_mj.analysis.human_fit.robust_start` (``near_start``): a mean's fit lies on their
    boundary, and evaluated again in a fresh form cache its slack can read a rounding below the search's
    tolerance (the eyes-open mean's held-out DEC: -2e-8), which without it sent every subject's search to
    ``ROBUST_START``."""
    kw = {
        "evaluator": _evaluator(),
        "max_nfev": iterations,
        "restarts": restarts,
        "polish": polish,
        "near_start": True,
        "hold": hold,
    }
    starts = [
        s for one in (start if isinstance(start, list) else [start]) for s in human_fit.starts_for(kind, one)
    ]
    if what == "heldout":
        kw["amplitudes_deg"] = (0.5,)
    elif what == "unconstrained":
        kw.update(min_phase_margin_deg=0.0, min_gain_margin=1.0)
    return human_fit.fit_from_starts(H, sd, kind, starts, **kw)


def _run_tasks(tasks: list, workers: int, scheduler: str | None, progress) -> Iterator[tuple]:
    """``(key, SubjectFit)`` for each ``(key, args)`` of ``tasks``, in the order they finish."""
    done = 0
    if scheduler is not None:
        try:
            import distributed
        except ImportError:
            raise ValueError(
                "--scheduler: Dask distributed is not installed; install posturob-mj[sweep]"
            ) from None
        try:
            client = distributed.Client(scheduler, timeout=10, set_as_default=False)
        except (OSError, TimeoutError, ValueError) as err:
            raise ValueError(f"--scheduler {scheduler}: cannot connect ({type(err).__name__})") from None
        try:
            futures = {client.submit(_task, *args, pure=False): key for key, args in tasks}
            for f in distributed.as_completed(list(futures), loop=client.loop):
                done += 1
                if progress:
                    progress(done, len(tasks))
                yield futures[f], f.result()
        finally:
            client.close()
        return
    if workers <= 1:
        for key, args in tasks:
            result = _task(*args)
            done += 1
            if progress:
                progress(done, len(tasks))
            yield key, result
        return
    with ProcessPoolExecutor(workers, mp_context=sweep._context()) as pool:
        running = {pool.submit(_task, *args): key for key, args in tasks}
        pending = set(running)
        while pending:
            finished, pending = wait(pending, return_when=FIRST_COMPLETED)
            for f in finished:
                done += 1
                if progress:
                    progress(done, len(tasks))
                yield running[f], f.result()


def _mean_tasks(group, kinds, bootstrap: int, seed: int) -> list:
    """The first fits of :func:`fit_population` as ``(key, args of _task)``: per kind the mean's joint
    fit and the bootstrap's resampled means, each from
    :data:`~posturob_mj.analysis.human_fit.ROBUST_START` (inside the held constraints)."""
    sd = group.sd()
    H_mean = group.mean()
    tasks = []
    for kind in kinds:
        start = dict(human_fit.ROBUST_START[kind])
        tasks.append((("mean", kind, "joint"), (kind, H_mean, sd, "joint", start)))
        rng = np.random.default_rng(seed)
        for b in range(bootstrap):
            idx = rng.integers(0, len(group.subjects), len(group.subjects))
            H_b = group.h[idx].mean(axis=0)
            tasks.append((("boot", kind, b), (kind, H_b, sd, "joint", start, MEAN_ITERATIONS)))
    return tasks


def _heldout_mean_tasks(group, kinds, joints: dict) -> list:
    """The mean's fits to 0.5 deg alone as ``(key, args of _task)``, each from
    :data:`~posturob_mj.analysis.human_fit.ROBUST_START` and from the mean's joint fit of its kind
    (``joints[kind]``), which meets the held-out fit's constraints (those of its 0.5 deg regime and the
    limits, a subset of the joint fit's). From ``ROBUST_START`` alone a DEC's search can end with its tilt
    threshold above both ramp velocities, which a 0.5 deg response cannot tell apart, at a 0.5 deg error
    above the joint fit's own (``docs/human-data.md``)."""
    return [
        (
            ("mean", kind, "heldout"),
            (
                kind,
                group.mean(),
                group.sd(),
                "heldout",
                [dict(human_fit.ROBUST_START[kind]), dict(joints[kind].values)],
            ),
        )
        for kind in kinds
    ]


def _subject_tasks(group, kinds, subjects, relaxed: bool, means: dict) -> list:
    """The fits from the mean's (``means[(kind, what)]``, each inside the held constraints near the
    population's optimum) as ``(key, args of _task)``: the mean's without the constraints (``relaxed``)
    from its joint fit; each chosen subject's joint and held-out fit from the mean's of the same
    amplitudes, and its fit without the constraints from the mean's joint fit."""
    sd = group.sd()
    tasks = []
    for kind in kinds:
        start = dict(means[(kind, "joint")].values)
        tasks.append((("mean", kind, "relaxed"), (kind, group.mean(), sd, "unconstrained", start)))
        for i, s in enumerate(group.subjects):
            if subjects is not True and s not in subjects:
                continue
            for what in ("joint", "heldout") + (("unconstrained",) if relaxed else ()):
                start = dict(means[(kind, "joint" if what == "unconstrained" else what)].values)
                args = (
                    kind,
                    group.h[i],
                    sd,
                    what,
                    start,
                    SUBJECT_ITERATIONS,
                    SUBJECT_RESTARTS,
                    SUBJECT_POLISH,
                )
                tasks.append(((s, kind, what), args))
    return tasks


def fit_population(
    group: population.Group,
    *,
    kinds: Iterable[str] = human_fit.KINDS,
    subjects: bool | Sequence[str] = True,
    bootstrap: int = 0,
    relaxed: bool = True,
    profile: Sequence[str] | bool = False,
    seed: int = 0,
    workers: int | None = None,
    scheduler: str | None = None,
    progress: Callable[[int, int], None] | None = None,
) -> PopulationFit:
    """Fit ``kinds`` to ``group``'s subjects (if ``subjects``) and to its mean (module docstring).

    Parameters
    ----------
    group : Group
        At least 2 subjects (the SD that weights the error is the group's, the mean is its mean).
    subjects : bool or sequence of str
        Fit every subject one by one (True), none (False), or those named (of ``group``).
    bootstrap : int
        Resampled means for the mean's confidence intervals (0: none).
    relaxed : bool
        Also fit each subject without the margin constraints (the least margins its FRF demands).
    profile : bool or sequence of str
        Profile-likelihood intervals of the mean's joint fit (:mod:`posturob_mj.analysis.profile`, the
        mean's error the SD over sqrt(N)): of every free parameter (True) or those named; run in this
        process after the fits.
    seed : int
        Of the resampling.
    workers : int, optional
        Processes (default every core this process may use); not with ``scheduler``.
    scheduler : str, optional
        A Dask scheduler's address.
    progress : callable, optional
        ``progress(done, total)`` after each fit.
    """
    kinds = tuple(kinds)
    if len(group.subjects) < 2:
        raise ValueError("subjects: expected at least 2 (the population SD weights the error)")
    sd = group.sd()
    n = workers if workers is not None else sweep.default_workers()
    first = _mean_tasks(group, kinds, bootstrap, seed)
    chosen = [s for s in group.subjects if subjects is True or (subjects and s in subjects)]
    total = len(first) + len(kinds) * (2 + len(chosen) * (3 if relaxed else 2))

    def shown(offset):
        return (lambda done, _n: progress(offset + done, total)) if progress else None

    results = dict(_run_tasks(first, n, scheduler, shown(0)))
    heldout = _heldout_mean_tasks(group, kinds, {k: results[("mean", k, "joint")] for k in kinds})
    results.update(_run_tasks(heldout, n, scheduler, shown(len(first))))
    means = {(k, w): results[("mean", k, w)] for k in kinds for w in ("joint", "heldout")}
    second = _subject_tasks(group, kinds, chosen, relaxed, means)  # from the mean's fits
    results.update(_run_tasks(second, n, scheduler, shown(len(first) + len(heldout))))
    mean = {kind: _mean_entry(group, kind, results, bootstrap, profile) for kind in kinds}
    rows = []
    for s in chosen:
        b = bounds(group.h[group.subjects.index(s)], sd)
        for kind in kinds:
            j, h, r = (results.get((s, kind, w)) for w in ("joint", "heldout", "unconstrained"))
            rows.append(Row(s, group.eyes, j, h, r, b))
    return PopulationFit(group, rows, mean)


def _mean_entry(group, kind: str, results: dict, bootstrap: int, profile) -> dict:
    """:attr:`PopulationFit.mean`'s entry of ``kind`` from the fits' ``results``; the profile (if asked)
    is computed here, in this process."""
    joint = results[("mean", kind, "joint")]
    ctrls = human_fit.regimes(kind, joint.values, population.AMPLITUDES_DEG)
    entry = {
        "joint": joint,
        "heldout": results[("mean", kind, "heldout")],
        "relaxed": results[("mean", kind, "relaxed")],
        "margins": [stability.analyze(c) for c in human_fit._margin_regimes(kind, ctrls)],
        "bootstrap": [results[("boot", kind, b)].values for b in range(bootstrap)],
    }
    if profile:
        names = None if profile is True else [n for n in profile if n in human_fit.FREE[kind]]
        entry["profile"] = profile_intervals.profile(
            group.mean(), group.sd(), len(group.subjects), joint, names=names, evaluator=_evaluator()
        )
    return entry


def bounds(H: np.ndarray, sd: np.ndarray) -> dict:
    """What a subject's low-frequency gain allows (:func:`posturob_mj.analysis.margin_bounds.
    demanded_static_stiffness`, a proprioceptive share of at most 1): per amplitude, the leg's gain at
    0.05 Hz (``lowfreq_gain``) and the least lower gain margin (the inverse of the largest static
    stiffness) that reaches it (``least_gain_margin_lower``) or a gain within one SD of it
    (``..._within_sd``). The constraint asks for a lower margin of at most 1/2.

    ``H``, ``sd``: shape (2, 2, 11), amplitudes, markers (leg first), bins."""
    d = margin_bounds.demanded_static_stiffness(np.asarray(H)[:, 0], np.asarray(sd)[:, 0])
    return {
        "lowfreq_gain": d["g0"],
        "least_gain_margin_lower": 1.0 / d["k_max"],
        "least_gain_margin_lower_within_sd": 1.0 / d["k_max_within_sd"],
    }


def _quartiles(v) -> list:
    v = np.asarray([x for x in v if np.isfinite(x)], dtype=float)
    return [float(q) for q in np.percentile(v, [25, 50, 75])] if v.size else [math.nan] * 3


def summary(result: PopulationFit) -> dict:
    """Medians and IQRs of every fitted parameter and error per controller; the held-out comparison:
    the share of subjects whose 1 deg FRF the DEC predicts better than the independent channel."""
    out: dict = {"eyes": result.group.eyes, "n_subjects": len(result.group.subjects), "controllers": {}}
    by_kind: dict = {}
    for r in result.rows:
        by_kind.setdefault(r.joint.kind, {})[r.subject] = r
    for kind, rows in by_kind.items():
        d = [r.as_dict() for r in rows.values()]
        keys = [*human_fit.FREE[kind], *COLUMNS[COLUMNS.index("phase_margin_deg") :]]
        keys = [k for k in keys if k not in ("heldout_feasible", "converged", "heldout_converged")]
        out["controllers"][kind] = {
            "quartiles": {k: _quartiles([x[k] for x in d]) for k in keys},
            "feasible_share": float(np.mean([x["feasible"] for x in d])),
        }
        relaxed = [r.relaxed for r in rows.values() if r.relaxed is not None]
        if relaxed:
            out["controllers"][kind]["relaxed"] = {
                "n": len(relaxed),
                "n_within_1sd": sum(bool(np.all(f.error <= 1.0)) for f in relaxed),
                "n_meeting_the_constraints": sum(
                    all(
                        human_fit._meets(m, human_fit.MIN_PHASE_MARGIN_DEG, human_fit.MIN_GAIN_MARGIN)
                        for m in f.margins
                    )
                    for f in relaxed
                ),
            }
    bound_rows = {r.subject: r.bounds for r in result.rows if r.bounds}
    if bound_rows:
        limit = 1.0 / human_fit.MIN_GAIN_MARGIN
        out["lowfreq_bound"] = {
            "n": len(bound_rows),
            "n_compatible": sum(
                bool(np.all(b["least_gain_margin_lower"] <= limit)) for b in bound_rows.values()
            ),
            "n_compatible_within_sd": sum(
                bool(np.all(b["least_gain_margin_lower_within_sd"] <= limit)) for b in bound_rows.values()
            ),
        }
    if set(COMPARED) <= set(by_kind):
        dec, ic = (by_kind[k] for k in COMPARED)
        better = [dec[s].heldout.error[1] < ic[s].heldout.error[1] for s in dec if s in ic]
        out["dec_predicts_1deg_better_share"] = float(np.mean(better)) if better else math.nan
        out["n_compared"] = len(better)
    for kind, m in result.mean.items():
        j = m["joint"]
        entry = {
            "values": j.values,
            "feasible": j.feasible,
            "error": j.error.tolist(),
            "within_sd": j.within_sd.tolist(),
            "heldout_error_1deg": float(m["heldout"].error[1]),
            "heldout_values": m["heldout"].values,
            "relaxed": {
                "error": m["relaxed"].error.tolist(),
                "least_margins": m["relaxed"].least_margins,
                "values": m["relaxed"].values,
            },
            "margins": [dataclasses.asdict(x) for x in m["margins"]],
        }
        if m.get("profile") is not None:
            entry["profile"] = profile_intervals.as_dict(m["profile"])
        if m["bootstrap"]:
            entry["ci95"] = {
                n: [float(np.percentile([b[n] for b in m["bootstrap"]], q)) for q in (2.5, 97.5)]
                for n in j.values
            }
            entry["n_bootstrap"] = len(m["bootstrap"])
        out.setdefault("mean", {})[kind] = entry
    return out


def _plain(v):
    if isinstance(v, np.ndarray) and np.iscomplexobj(v):
        return {"re": v.real.tolist(), "im": v.imag.tolist()}
    if isinstance(v, np.ndarray):
        return v.tolist()
    if isinstance(v, (tuple, list)):
        return [_plain(x) for x in v]
    if isinstance(v, (np.floating, float)):
        return float(v)
    return v


def experiment_data(
    controller, name: str, *, amplitude_deg: float = 1.0, robot: str | None = None, kind: str | None = None
) -> dict:
    """The experiment of a confirming run: ``controller`` under COMTEST's PRTS of ``amplitude_deg``,
    MuJoCo, standing foot, 3 cycles (``robot``: a ``[robot]`` preset, default the ideal robot; ``kind``:
    the controller's type in the file, default its class's ``NAME``)."""
    if kind is None:
        kind = type(controller).NAME
    fields = {f.name: getattr(controller, f.name) for f in dataclasses.fields(controller)}
    for k in ("sensory_delay_s", "motor_delay_s"):
        fields[k] = round(round(float(fields[k]) * 1e3) * 1e-3, 9)
    data = {
        "name": name,
        "description": f"{kind} fitted to the lab's normal population, COMTEST's PRTS (posturob-mj fit)",
        "duration_s": 64.0,
        "dt_s": 0.001,
        "engine": "mujoco",
        "foot": "contact",
    }
    if robot is not None:
        data["robot"] = {"preset": robot}
    data["stimulus"] = {
        "tilt": {
            "type": "prts",
            "preset": "comtest",
            "amplitude_deg": amplitude_deg,
            "cycles": 3,
            "t0_s": 1.985,
        }
    }
    data["controller"] = {"type": kind, **{k: _plain(v) for k, v in fields.items()}}
    data["outputs"] = {"com_csv": True, "trajectory": True}
    return data


def confirm(
    controller,
    group: population.Group,
    *,
    amplitudes_deg=(0.5, 1.0, 2.0),
    robots=(None, "posturob2"),
) -> list[dict]:
    """Run ``controller`` in MuJoCo (standing foot) under COMTEST's PRTS at each amplitude on each robot
    (None: the ideal one) and compare the simulated leg and trunk FRFs with ``group``.

    Returns, per run: ``robot``, ``amplitude_deg``, ``events``, ``fell_s``, ``h`` (2, 11) [deg/deg] (leg,
    trunk), and at the population's amplitudes ``within_sd`` (share of bins up to 1 Hz, both markers,
    within one SD of the mean) and ``trunk_in_range`` (share of bins up to 1 Hz where the trunk's gain
    lies within the subjects' range).
    """
    mean, sd = group.mean(), group.sd()
    upto = population.freq_hz() <= 1.0
    trunk_gain = np.abs(group.h[:, :, 1])
    out = []
    for robot in robots:
        for amp in amplitudes_deg:
            data = experiment_data(controller, "confirm", amplitude_deg=amp, robot=robot)
            traj = Scenario.from_dict(data, where="confirm").run().trajectory
            fell = next((e.time for e in traj.events if e.kind == "fall"), None)
            rec = {
                "robot": robot or "ideal",
                "amplitude_deg": amp,
                "events": sorted({e.kind for e in traj.events}),
            }
            rec["fell_s"] = fell
            if fell is None:
                info = analysis.trajectory_stimuli(traj)["tilt"]
                h = np.stack(
                    [
                        analysis.trajectory_frf(traj, r, info=info).h
                        for r in ("leg_in_space", "trunk_in_space")
                    ]
                )
                rec["h"] = h
                if amp in population.AMPLITUDES_DEG:
                    a = population.AMPLITUDES_DEG.index(amp)
                    z = np.abs(h - mean[a]) / sd[a]
                    rec["within_sd"] = float(np.mean(z[:, upto] <= 1.0))
                    g = np.abs(h[1])
                    lo, hi = trunk_gain[:, a].min(axis=0), trunk_gain[:, a].max(axis=0)
                    rec["trunk_in_range"] = float(np.mean(((g >= lo) & (g <= hi))[upto]))
            out.append(rec)
    return out


def _csv_text(result: PopulationFit) -> str:
    """population.csv: the fitted parameters to the digits that give the same float back (the eyes-closed
    DEC's lower gain margin moves by 0.005 when they are rounded to 6: the return ratio's locus runs along
    the negative real axis there), every other figure to 6 significant digits."""
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=COLUMNS, lineterminator="\n")
    w.writeheader()
    for r in result.rows:
        d = r.as_dict()
        w.writerow({k: _cell(k, d[k]) for k in COLUMNS})
    return buf.getvalue()


def _cell(column: str, value):
    if not isinstance(value, float):
        return value
    return repr(float(value)) if column in _PARAMS else f"{value:.6g}"


def check_target(out: Path, force: bool) -> None:
    """Refuse (ValueError naming the file) to replace earlier outputs without ``force``."""
    existing = [n for n in OUTPUTS if (out / n).exists()]
    if existing and not force:
        raise ValueError(f"{out}: {', '.join(existing)} exist; use --force to replace them")


def fixed_parameters(kinds) -> dict:
    """Per controller type of ``kinds``: the parameters every fit keeps fixed, their values and sources
    (:func:`posturob_mj.analysis.human_fixed.fixed_report`: a pair freed in part by its fixed elements, the
    DEC's hip value of the gravity model as ``gravity_compensation.1``)."""
    return {kind: human_fixed.fixed_report(kind) for kind in kinds}


def write(result: PopulationFit, out: Path, *, force: bool = False, extra: dict | None = None) -> list[Path]:
    """Write :data:`OUTPUTS` into ``out`` (module docstring); ``extra`` is added to population.json."""
    check_target(out, force)
    (out / "mean").mkdir(parents=True, exist_ok=True)
    written = [atomic.write_file(out / "population.csv", _csv_text(result), overwrite=force)]
    data = {
        "summary": summary(result),
        "fixed": fixed_parameters(result.mean or {r.joint.kind: None for r in result.rows}),
        "rows": [r.as_dict() for r in result.rows],
        **(extra or {}),
    }
    written.append(
        atomic.write_file(
            out / "population.json", json.dumps(data, indent=1, default=_plain) + "\n", overwrite=force
        )
    )
    if MEAN_KIND in result.mean:
        ctrl = human_fit.build(MEAN_KIND, result.mean[MEAN_KIND]["joint"].values)
        text = toml_text(
            experiment_data(ctrl, f"fit_population_mean_{MEAN_KIND}"), header=["Written by posturob-mj fit."]
        )
        written.append(atomic.write_file(out / "mean" / "fitted.toml", text, overwrite=force))
    fits = {k: m["joint"].h for k, m in result.mean.items()}
    written.append(
        population_plot.bode_band(result.group, fits, out / "bode_population.png", overwrite=force)
    )
    return written
