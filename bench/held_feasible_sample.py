"""How large the set of controllers inside the held constraints is, and whether a subject's held fit is the
best of it a search can reach: a random walk inside the set (hit and run), every subject's cost at each
point it visits, then a search from each chosen subject's best point.

Every point is checked with the fit's own constraints (:class:`posturob_mj.analysis.human_fit._Problem`: the
grid margins and their slacks, every margin at the share of its bound of :func:`~posturob_mj.analysis.
human_fit.held_share`, 0.736: PM >= 22.08 deg, GM_upper >= 1.472, GM_lower <= 0.679, aimed 0.2 % inside).
The model's FRFs at a point do not depend on the subject, so the walk serves every subject of both eyes
conditions at once: a subject's cost at a point is ``0.5 sum |h - H|^2 / sd^2`` over both amplitudes,
markers and bins (``sd`` its group's), the cost of ``fit_subject``. The walk: from the mean's held fit
(``bench/population_refit.py``'s log; where it reads a rounding outside the constraints, from the last point
inside on the segment to it from ``ROBUST_START``, as ``fit_subject``'s ``near_start``), ``--steps`` times a
random direction in the free parameters scaled to their bounds, the chord of the set along it found by
bisection (``--bisect`` steps each way), a point drawn uniformly on it. It prints the walk's extent per
parameter (the range of the points inside, as a share of the parameter's bound) and, per subject, the least
cost the walk found against its cost in the shipped population file
(``docs/fits/population_eyes_<eyes>.csv``: ``11 (e_0.5^2 + e_1^2)``, the RMS errors over the 22 values of
each amplitude). With ``--polish N`` it then runs the fit's own search (``_Problem.search``: SLSQP rounds
and the penalty Nelder-Mead polish, the mean's budgets) from the best walk point of the N subjects the walk
improves most, eyes closed, checks its end with :func:`~posturob_mj.analysis.human_fit.meets_held`'s test
and sets its cost against the population fit's own search of the subject from the log's mean
(``population_fit._task``, the subjects' budgets).

Run: ``.venv/bin/python bench/held_feasible_sample.py KIND --refit-log LOG.pkl --steps 600 --polish 6
--out POINTS.npz`` (``LOG.pkl``: an eyes-closed log of ``bench/population_refit.py`` with the mean's fits).
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np
from population_refit import read_group, read_log
from population_tables import joint_cost
from population_tables import read as read_population_csv

from posturob_mj.analysis import human_fit, population
from posturob_mj.control import stability
from posturob_mj.experiments import population_fit

ROOT = Path(__file__).resolve().parents[1]


def _shipped_costs(eyes: str, kind: str) -> dict:
    """subject -> the cost of its joint fit in ``docs/fits/population_eyes_<eyes>.csv``."""
    rows = read_population_csv(ROOT / "docs" / "fits" / f"population_eyes_{eyes}.csv")
    return {s: joint_cost(r) for s, r in rows.get(kind, {}).items()}


class Walk:
    """Points of the held constraints' set of ``kind`` (the fit's own test), with the model's FRFs."""

    def __init__(self, kind: str, H: np.ndarray, sd: np.ndarray):
        self.problem = human_fit._Problem.held(kind, H, sd, [0, 1], population_fit._evaluator())
        self.held = self.problem.share
        self.z, self.h = [], []
        self.count = 0

    def inside(self, z: np.ndarray) -> bool:
        """``z`` meets the held constraints; each point inside is kept with its FRFs."""
        if np.any(z < 0.0) or np.any(z > 1.0):
            return False
        self.count += 1
        p = self.problem
        try:
            _, h, margins = p.evaluate(z)
        except (ValueError, np.linalg.LinAlgError):
            return False
        cons = np.concatenate([human_fit._slack(m, p.min_pm, p.min_gm) for m in margins])
        if np.min(cons) < human_fit._FEASIBLE:
            return False
        self.z.append(z.copy())
        self.h.append(h)
        return True

    def edge(self, z: np.ndarray, d: np.ndarray, t_max: float, steps: int) -> float:
        """The chord's end from ``z`` (inside) along ``d`` within ``t_max`` (the box), by bisection."""
        if self.inside(z + t_max * d):
            return t_max
        lo, hi = 0.0, t_max
        for _ in range(steps):
            mid = 0.5 * (lo + hi)
            if self.inside(z + mid * d):
                lo = mid
            else:
                hi = mid
        return lo

    def run(self, z: np.ndarray, steps: int, bisect: int, rng) -> None:
        if not self.inside(z):
            raise ValueError("the walk's start is outside the held constraints")
        for _ in range(steps):
            d = rng.standard_normal(z.size)
            d /= np.linalg.norm(d)
            with np.errstate(divide="ignore"):
                up = np.where(d > 0, (1.0 - z) / d, np.where(d < 0, -z / d, np.inf))
                down = np.where(d < 0, (1.0 - z) / -d, np.where(d > 0, z / d, np.inf))
            hi = self.edge(z, d, float(np.min(up)), bisect)
            lo = -self.edge(z, -d, float(np.min(down)), bisect)
            for _ in range(8):  # the set need not be convex: draw again nearer z until inside
                t = rng.uniform(lo, hi)
                if self.inside(z + t * d):
                    z = z + t * d
                    break
                lo, hi = 0.5 * lo, 0.5 * hi


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("kind", choices=human_fit.KINDS)
    ap.add_argument("--refit-log", required=True, type=Path)
    ap.add_argument("--steps", type=int, default=600)
    ap.add_argument("--bisect", type=int, default=10)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--polish", type=int, default=0, help="searches from the best walk points (eyes closed)")
    ap.add_argument("--rounds", type=int, default=3, help="rounds at most of each search")
    ap.add_argument("--out", type=Path, help="the walk's points and FRFs (npz)")
    args = ap.parse_args(argv)
    kind = args.kind
    groups = {eyes: read_group(eyes) for eyes in ("closed", "open")}
    closed = groups["closed"]
    mean = read_log(args.refit_log)[("mean", kind, "joint")]
    walk = Walk(kind, closed.mean(), closed.sd())
    t0, c0 = time.time(), time.process_time()
    # The mean's fit lies on the constraints' boundary; in this fresh form cache a DEC's can read a
    # rounding outside them: the walk then starts next to it, as fit_subject's near_start does.
    start = walk.problem.start_point(mean.values, near_start=True)
    walk.run(start, args.steps, args.bisect, np.random.default_rng(args.seed))
    Z, Hs = np.array(walk.z), np.array(walk.h)
    load = open("/proc/loadavg").read().split()[0]
    print(
        f"{kind}: {len(Z)} points inside of {walk.count} evaluated, {args.steps} steps, "
        f"{time.time() - t0:.0f} s wall, {time.process_time() - c0:.0f} s CPU, load {load}, held share "
        f"{walk.held:.4f}"
    )
    z_mean = walk.problem.scaled(mean.values)
    print("extent of the points inside (share of each parameter's bound): min, max, the mean's fit")
    for i, n in enumerate(walk.problem.names):
        print(f"  {n:24s} {Z[:, i].min():.4f} {Z[:, i].max():.4f}  mean's {z_mean[i]:.4f}")
    best_points = {}
    for eyes, g in groups.items():
        sd = g.sd()
        shipped = _shipped_costs(eyes, kind)
        costs = 0.5 * np.sum(np.abs((Hs[:, None] - g.h[None]) / sd) ** 2, axis=(2, 3, 4))  # (points, subj)
        best = np.argmin(costs, axis=0)
        gain = np.array([shipped[s] - costs[best[j], j] for j, s in enumerate(g.subjects)])
        print(
            f"eyes {eyes}: the walk's least cost below the shipped fit's for {int(np.sum(gain > 0))} of "
            f"{len(gain)} subjects; by median {np.median(gain):.2f} [IQR {np.percentile(gain, 25):.2f}, "
            f"{np.percentile(gain, 75):.2f}], range {gain.min():.2f} to {gain.max():.2f} (cost units)"
        )
        for j in np.argsort(-gain)[:5]:
            s = g.subjects[j]
            print(f"    {s}: shipped {shipped[s]:.3f}, walk {costs[best[j], j]:.3f}")
        best_points[eyes] = (best, gain)
    if args.out:
        np.savez(args.out, z=Z, h=Hs, names=np.array(walk.problem.names))
    best, gain = best_points["closed"]
    sd = closed.sd()
    for j in np.argsort(-gain)[: args.polish]:
        s = closed.subjects[j]
        ev = population_fit._evaluator()
        p = human_fit._Problem.held(kind, closed.h[j], sd, [0, 1], ev)
        c1 = time.process_time()
        z, converged = p.search(
            Z[best[j]], population_fit.MEAN_ITERATIONS, args.rounds, population_fit.MEAN_POLISH
        )
        values, h, margins = p.evaluate(z)
        err, within = human_fit._errors(h, closed.h[j], sd)
        fit = human_fit.SubjectFit(
            kind, (0.5, 1.0), values, h, err, within, margins, False, p.count, walk.held
        )
        cost = 0.5 * float(np.sum(np.abs((h - closed.h[j]) / sd) ** 2))
        least = fit.least_margins
        ctrls = human_fit.regimes(kind, values, population.AMPLITUDES_DEG)
        exact = [stability.analyze(c) for c in human_fit._margin_regimes(kind, ctrls)]
        step = np.max(np.abs(z - z_mean))
        old = population_fit._task(
            kind,
            closed.h[j],
            sd,
            "joint",
            dict(mean.values),
            population_fit.SUBJECT_ITERATIONS,
            population_fit.SUBJECT_RESTARTS,
            population_fit.SUBJECT_POLISH,
        )
        old_cost = 0.5 * float(np.sum(np.abs((old.h - closed.h[j]) / sd) ** 2))
        walk_cost = 0.5 * float(np.sum(np.abs((Hs[best[j]] - closed.h[j]) / sd) ** 2))
        shipped = _shipped_costs("closed", kind)[s]
        grid = f"PM {least['phase_margin_deg']:.2f} GM {least['gain_margin_lower']:.4f}-"
        grid += f"{least['gain_margin_upper']:.3f}"
        pm_x = min(m.phase_margin_deg for m in exact)
        gm_x = f"{max(m.gain_margin_lower for m in exact):.4f}-{min(m.gain_margin_upper for m in exact):.3f}"
        print(
            f"  {s} search from its best walk point: cost {cost:.3f} (the population search from this log's "
            f"mean {old_cost:.3f}, shipped {shipped:.3f}, walk {walk_cost:.3f}), error {err[0]:.3f} / "
            f"{err[1]:.3f} SD, meets the held constraints {human_fit.meets_held(fit)}, grid {grid}, exact PM "
            f"{pm_x:.2f} GM {gm_x}, largest step from the mean's fit {step:.3f} of a bound, converged "
            f"{converged}, {p.count} evaluations, {time.process_time() - c1:.0f} s CPU",
            flush=True,
        )
        print("    values: " + " ".join(f"{n}={v:.6g}" for n, v in values.items()))


if __name__ == "__main__":
    main()
