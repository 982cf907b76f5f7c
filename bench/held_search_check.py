"""Whether a subject's fit under the held constraints stops at its start: for chosen subjects and both
controllers, the population fit's own search (``population_fit``'s ``joint`` task from the mean's held fit,
the subjects' budgets) against other searches of the same problem, each result's cost and margins.

The problem is :func:`posturob_mj.analysis.human_fit.fit_subject`'s: the cost ``0.5 sum z^2`` over both
amplitudes, markers and bins (``z`` the error in population SDs), every margin held at the share of its
bound of :func:`~posturob_mj.analysis.human_fit.held_share` (0.736: PM >= 22.08 deg, GM_upper >= 1.472,
GM_lower <= 0.679). A result counts as inside the held constraints by the check the fit itself makes
(:func:`~posturob_mj.analysis.human_fit.meets_held`: the fit's grid margins, :class:`~posturob_mj.
analysis.loop_response.GridMargins`); its exact margins (:func:`posturob_mj.control.stability.analyze`) are
printed beside. The searches:

``slsqp``
    the population fit's search before its subjects' rounds had a polish: SLSQP, ``SUBJECT_RESTARTS``
    rounds of ``SUBJECT_ITERATIONS``, no polish, from the mean's held fit (and, for the DEC, also from it
    with the tilt threshold 0: ``human_fit.starts_for``).
``population``
    the population fit's (``population_fit``'s subjects' budgets, ``SUBJECT_POLISH`` the polish).
``polish``
    the same start, with the penalty Nelder-Mead polish of the mean's fit (``MEAN_POLISH`` evaluations per
    free parameter) after each SLSQP round, at most ``--rounds`` rounds.
``homotopy``
    from the subject's own fit without the margin constraints (``unconstrained``, the subjects' budgets,
    from the mean's held fit), the share walked up from that fit's own worst share to the held one in
    ``--steps`` equal steps; each step's search (SLSQP rounds and the polish, as ``polish``) starts from
    the last point inside that step's constraints on the segment from the mean's held fit (inside them
    all) to the step before's result.

``--summary RESULTS.csv --population POPULATION.csv`` sets one method's results (``--method``, default
``slsqp``) against a population fit's per-subject file of the same mean (``population.csv`` of
``bench/population_refit.py``): per controller, for how many subjects the population file's joint fit has
the lower cost (``11 (e_0.5^2 + e_1^2)``) and by how much, and how many of either end within ``1e-3`` of a
bound of the mean's fit.

Run: ``.venv/bin/python bench/held_search_check.py closed --refit-log LOG.pkl --subjects 0 5 10 15 20 25
--out RESULTS.csv`` (``LOG.pkl``: ``bench/population_refit.py``'s log with the mean's fits; subjects by
their index in the file's order).
"""

from __future__ import annotations

import argparse
import csv
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np
from population_refit import read_group, read_log

from posturob_mj.analysis import human_fit, population
from posturob_mj.control import stability
from posturob_mj.experiments import population_fit, sweep

ROOT = Path(__file__).resolve().parents[1]
METHODS = ("slsqp", "population", "polish", "homotopy")
COLUMNS = (
    "subject",
    "controller",
    "method",
    "cost",
    "fit_error_0.5deg",
    "fit_error_1deg",
    "meets_held",
    "phase_margin_deg",
    "gain_margin_upper",
    "gain_margin_lower",
    "exact_phase_margin_deg",
    "exact_gain_margin_upper",
    "exact_gain_margin_lower",
    "max_step_from_mean",
    "n_evaluations",
    "cpu_s",
    "values",
)


def _homotopy(kind, H, sd, mean_values, steps: int, rounds: int) -> human_fit.SubjectFit:
    """The ``homotopy`` search (module docstring), as a :class:`SubjectFit` at the held share."""
    ev = population_fit._evaluator()
    free = population_fit._task(
        kind,
        H,
        sd,
        "unconstrained",
        dict(mean_values),
        population_fit.SUBJECT_ITERATIONS,
        population_fit.SUBJECT_RESTARTS,
        population_fit.SUBJECT_POLISH,
    )
    held = human_fit.held_share(kind, human_fit.MIN_PHASE_MARGIN_DEG, human_fit.MIN_GAIN_MARGIN, ev)
    s0 = human_fit._worst_ratio(
        kind, free.values, human_fit.MIN_PHASE_MARGIN_DEG, human_fit.MIN_GAIN_MARGIN, ev
    )
    s0 = min(max(s0, 0.05), held)
    values, count = dict(free.values), free.n_evaluations
    for share in np.linspace(s0, held, steps + 1)[1:]:
        pm = human_fit.MIN_PHASE_MARGIN_DEG * share
        gm = max(1.0, human_fit.MIN_GAIN_MARGIN * share)
        problem = human_fit._Problem(kind, H, sd, [0, 1], ev, pm, gm)
        z = problem.scaled(values)
        if not problem.inside(z):
            z = problem.last_inside(problem.scaled(mean_values), z)
        z, converged = problem.search(z, population_fit.MEAN_ITERATIONS, rounds, population_fit.MEAN_POLISH)
        values = problem.evaluate(z)[0]
        count += problem.count
    vals, h, margins = problem.evaluate(z)
    err = human_fit._errors(h, H, sd)
    feasible = all(
        human_fit._meets(m, human_fit.MIN_PHASE_MARGIN_DEG, human_fit.MIN_GAIN_MARGIN) for m in margins
    )
    return human_fit.SubjectFit(kind, (0.5, 1.0), vals, h, *err, margins, feasible, count, held, converged)


def _run(subject, kind, method, H, sd, mean_values, steps, rounds) -> dict:
    t0 = time.process_time()
    if method in ("slsqp", "population"):
        fit = population_fit._task(
            kind,
            H,
            sd,
            "joint",
            dict(mean_values),
            population_fit.SUBJECT_ITERATIONS,
            population_fit.SUBJECT_RESTARTS,
            0 if method == "slsqp" else population_fit.SUBJECT_POLISH,
        )
    elif method == "polish":
        fit = population_fit._task(
            kind,
            H,
            sd,
            "joint",
            dict(mean_values),
            population_fit.MEAN_ITERATIONS,
            rounds,
            population_fit.MEAN_POLISH,
        )
    else:
        fit = _homotopy(kind, H, sd, mean_values, steps, rounds)
    cpu = time.process_time() - t0
    least = fit.least_margins
    ctrls = human_fit.regimes(kind, fit.values, population.AMPLITUDES_DEG)
    exact = [stability.analyze(c) for c in human_fit._margin_regimes(kind, ctrls)]
    bounds = human_fit.FREE[kind]
    step = max(abs(fit.values[n] - mean_values[n]) / (hi - lo) for n, (lo, hi) in bounds.items())
    return {
        "subject": subject,
        "controller": kind,
        "method": method,
        "cost": fit.cost,
        "fit_error_0.5deg": float(fit.error[0]),
        "fit_error_1deg": float(fit.error[1]),
        "meets_held": human_fit.meets_held(fit),
        "phase_margin_deg": least["phase_margin_deg"],
        "gain_margin_upper": least["gain_margin_upper"],
        "gain_margin_lower": least["gain_margin_lower"],
        "exact_phase_margin_deg": min(m.phase_margin_deg for m in exact),
        "exact_gain_margin_upper": min(m.gain_margin_upper for m in exact),
        "exact_gain_margin_lower": max(m.gain_margin_lower for m in exact),
        "max_step_from_mean": step,
        "n_evaluations": fit.n_evaluations,
        "cpu_s": cpu,
        "values": " ".join(f"{n}={v:.6g}" for n, v in fit.values.items()),
    }


def summary(results: Path, population_csv: Path, log: dict, method: str = "slsqp") -> str:
    """The comparison of ``--summary`` (module docstring), as text."""
    with population_csv.open() as fh:
        pop = {(r["subject"], r["controller"]): r for r in csv.DictReader(fh)}
    with results.open() as fh:
        mine = [r for r in csv.DictReader(fh) if r["method"] == method]
    lines = []
    for kind in human_fit.KINDS:
        mean = log[("mean", kind, "joint")].values
        bounds = human_fit.FREE[kind]
        rows = [r for r in mine if r["controller"] == kind and (r["subject"], kind) in pop]
        gain, at_start, moved = [], 0, 0
        for r in rows:
            p = pop[(r["subject"], kind)]
            cost = 11.0 * (float(p["fit_error_0.5deg"]) ** 2 + float(p["fit_error_1deg"]) ** 2)
            gain.append(float(r["cost"]) - cost)
            at_start += float(r["max_step_from_mean"]) < 1e-3
            moved += max(abs(float(p[n]) - mean[n]) / (hi - lo) for n, (lo, hi) in bounds.items()) >= 1e-3
        g = np.array(gain)
        lines.append(
            f"{kind}: {len(g)} subjects; the population file's fit has the lower cost for "
            f"{int(np.sum(g > 0))}, by median {np.median(g):.3f} [IQR {np.percentile(g, 25):.3f}, "
            f"{np.percentile(g, 75):.3f}], range {g.min():.3f} to {g.max():.3f}; {method} ends within 1e-3 "
            f"of every bound of the mean's fit for {at_start}, the population file's fit leaves it for "
            f"{moved}"
        )
    return "\n".join(lines)


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("eyes", choices=("closed", "open"))
    ap.add_argument("--refit-log", required=True, type=Path, help="bench/population_refit.py's --log")
    ap.add_argument("--subjects", type=int, nargs="+", default=(), help="indices in the file's order")
    ap.add_argument(
        "--methods", nargs="+", default=("slsqp", "population", "polish", "homotopy"), choices=METHODS
    )
    ap.add_argument("--kinds", nargs="+", default=human_fit.KINDS)
    ap.add_argument("--steps", type=int, default=4, help="homotopy: steps of the share")
    ap.add_argument("--rounds", type=int, default=3, help="polish, homotopy: rounds at most per search")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--out", type=Path, help="the results (CSV, refused if it exists)")
    ap.add_argument("--summary", type=Path, help="set these results against --population instead")
    ap.add_argument("--population", type=Path, help="a population.csv fitted from --refit-log's mean")
    ap.add_argument("--method", default="slsqp", choices=METHODS, help="--summary: the method compared")
    args = ap.parse_args(argv)
    group = read_group(args.eyes)
    log = read_log(args.refit_log)
    if args.summary:
        print(summary(args.summary, args.population, log, args.method))
        return
    sd = group.sd()
    jobs = [
        (
            group.subjects[i],
            k,
            m,
            group.h[i],
            sd,
            dict(log[("mean", k, "joint")].values),
            args.steps,
            args.rounds,
        )
        for i in args.subjects
        for k in args.kinds
        for m in args.methods
    ]
    t0 = time.time()
    with (
        args.out.open("x", newline="") as fh,
        ProcessPoolExecutor(args.workers, mp_context=sweep._context()) as pool,
    ):
        w = csv.DictWriter(fh, fieldnames=COLUMNS)
        w.writeheader()
        futures = [pool.submit(_run, *j) for j in jobs]
        for f in futures:
            row = f.result()
            w.writerow({k: (f"{v:.6g}" if isinstance(v, float) else v) for k, v in row.items()})
            fh.flush()
            load = open("/proc/loadavg").read().split()[0]
            print(
                f"{time.time() - t0:6.0f} s load {load} {row['subject']} {row['controller']:>19} "
                f"{row['method']:>10}: cost {row['cost']:.4f} err {row['fit_error_0.5deg']:.3f}/"
                f"{row['fit_error_1deg']:.3f} held {row['meets_held']} PM {row['phase_margin_deg']:.2f} "
                f"GM {row['gain_margin_lower']:.3f}-{row['gain_margin_upper']:.3f} "
                f"step {row['max_step_from_mean']:.3g} n {row['n_evaluations']} cpu {row['cpu_s']:.0f}",
                flush=True,
            )


if __name__ == "__main__":
    main()
