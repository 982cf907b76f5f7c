"""The population mean's fit run to convergence, its profile-likelihood intervals and the bootstrap over
subjects, for one eyes condition and controller, written to a JSON file as each piece finishes.

The fit is the population fit's own (``population_fit``'s budgets ``MEAN_*``, from
``human_fit.ROBUST_START`` and, for the DEC, the same with its tilt threshold 0: ``human_fit.starts_for``),
each start recorded: its cost (``0.5 sum z^2``), ``-2 log L = 4 N cost`` (``analysis/profile.py``), whether
its search converged (a round gained less than ``human_fit.CONVERGED_COST``), evaluations, CPU and wall time
and the 1-minute load. The better start is kept, as ``human_fit.fit_from_starts`` keeps it.

``--profile`` then profiles every free parameter of that fit (``profile.profile``, its default inner fits),
one parameter at a time; the points are stored as absolute ``-2 log L`` and the intervals are read against
the least found over every parameter's profile (as one call of ``profile.profile`` for all of them reads
them), at ``chi2_1(0.95)`` and at that times the misfit (the scaled interval). ``--bootstrap N`` fits ``N``
means of subjects drawn with replacement (``population_fit``'s resampling, seed 0), each as the mean is
fitted, and gives the 2.5-97.5 percentiles of each parameter.

An interval runs from the least to the farthest point within its threshold on each side, every start's
fit among the points (inside the constraints, so the profile there is at most its -2 log L; the DEC's
starts end in different minima, and the inner fits, each from its neighbour, explore around one).
``--first-step``, ``--bisections``, ``--scaled-only`` and ``--inner-rounds`` set the profile's steps and
its inner fits' rounds (``profile.profile``'s ``first_step``, ``bisections``, ``plain``, ``restarts``); a
file profiled ``--scaled-only`` prints one table, with each parameter's ``profile.verdict``.

``--subject NAME`` fits and profiles one subject's FRF instead (against the population's SD, as
``posturob-mj fit`` fits a subject), from its joint fit in a population file (``--subject-fits``, default
the shipped ``docs/fits/population_eyes_closed.csv`` or ``population_eyes_open.csv``) with the mean's
budgets. Its N is 1, and the interval to read is the scaled one: its threshold, ``chi2_1(0.95)`` times
the least -2 log L over its degrees of freedom, is the same whatever N, so the residuals stand in for the
subject's unknown measurement noise (taken as independent across bins, which the models' systematic
misfit is not).
``--table FILE ...`` prints those files' scaled intervals and verdicts side by side.

``--held-out`` fits and profiles the mean's 0.5 deg FRF alone, as the population fit's held-out mean is
fitted (``population_fit._heldout_mean_tasks``: from ``ROBUST_START`` and from the mean's joint fit, here
the one in the shipped ``docs/fits/population_profile_<eyes>_<kind>.json``); its -2 log L and degrees of
freedom count the 0.5 deg bins alone.

Run: ``nice -n 19 .venv/bin/python bench/population_mean_intervals.py closed dec --out FILE.json
[--profile] [--bootstrap N]``; ``--resume`` keeps what FILE.json already holds and runs the rest.
Profiles in several processes: copy FILE.json (with its fit) once per group of parameters, run each copy
``--resume --profile --names ...``, then ``... --out FILE.json --merge COPY [COPY ...] --profile``.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

from posturob_mj.analysis import human_fit, population, profile
from posturob_mj.experiments import population_fit

sys.path.insert(0, str(Path(__file__).resolve().parent))
from population_tables import joint_cost  # noqa: E402
from population_tables import read as read_population_csv  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]


def _load() -> float:
    return float(open("/proc/loadavg").read().split()[0])


def _utc() -> str:
    return time.strftime("%Y-%m-%d %H:%M:%S UTC", time.gmtime())


def _fit_record(fit, H, sd, n, cpu_s, wall_s, load) -> dict:
    c = fit.cost
    return {
        "values": fit.values,
        "cost": c,
        "m2ll": 4.0 * n * c,
        "converged": bool(fit.converged),
        "meets_held": bool(human_fit.meets_held(fit)),
        "held": fit.held,
        "error": fit.error.tolist(),
        "least_margins": fit.least_margins,
        "n_evaluations": fit.n_evaluations,
        "cpu_s": cpu_s,
        "wall_s": wall_s,
        "load_1min": load,
    }


def _timed(fn, *args, **kwargs):
    """``fn(*args, **kwargs)``, its CPU and wall time [s] and the larger 1-minute load before and after."""
    t, w, load = time.process_time(), time.time(), _load()
    out = fn(*args, **kwargs)
    return out, time.process_time() - t, time.time() - w, max(load, _load())


def _fits(rec, target, kind, save, starts, amplitudes) -> human_fit.SubjectFit:
    """Each start's fit (recorded) to ``target`` (``H, sd, n``) at ``amplitudes`` [deg], from
    ``human_fit.starts_for(kind, start)`` of each of ``starts``; the better, as fit_from_starts picks it.
    A start outside the held constraints is searched from the last point inside them next to it
    (``near_start``: a subject's fit lies on their boundary)."""
    H, sd, n = target
    kw = {
        "max_nfev": population_fit.MEAN_ITERATIONS,
        "restarts": population_fit.MEAN_RESTARTS,
        "polish": population_fit.MEAN_POLISH,
    }
    rec["budgets"] = kw
    fits = []
    for st in [s for one in starts for s in human_fit.starts_for(kind, one)]:
        ev = population_fit._evaluator()
        fit, cpu, wall, load = _timed(
            human_fit.fit_subject,
            H,
            sd,
            kind,
            amplitudes_deg=amplitudes,
            start=st,
            evaluator=ev,
            near_start=True,
            **kw,
        )
        fits.append(fit)
        rec.setdefault("starts", []).append({"start": st, **_fit_record(fit, H, sd, n, cpu, wall, load)})
        save()
    best = min(fits, key=lambda f: (not (f.feasible or human_fit.meets_held(f)), f.cost))
    rec["fit"] = rec["starts"][fits.index(best)]
    save()
    return best


def _profile(rec, target, fit, names, save, steps=None) -> None:
    """The profiles of ``names`` (free parameters) of ``fit`` to ``target`` (``H, sd, n``), one at a
    time, after those already done (``steps``: ``profile.profile``'s ``first_step``, ``bisections``,
    ``plain``, ``restarts``); then the intervals of every one done against the least found."""
    H, sd, n = target
    done = rec.setdefault("profile", {"points": {}, "runs": {}})
    steps = steps or {}
    done.setdefault("steps", steps)
    for name in names:
        if name in done["points"]:
            continue
        p, cpu, wall, load = _timed(
            profile.profile, H, sd, n, fit, names=[name], evaluator=population_fit._evaluator(), **steps
        )
        p_min = p.misfit * p.dof
        done["points"][name] = [(v, d + p_min) for v, d in p.points[name]]
        done["runs"][name] = {
            "n_fits": p.n_fits,
            "n_unconverged": p.n_unconverged,
            "capped": list(p.capped[name]),
            "n_no_point": p.runs[name][3],
            "n_unmoved": p.n_unmoved,
            "cpu_s": cpu,
            "wall_s": wall,
            "load_1min": load,
            "inner_rounds": steps.get("restarts"),
        }
        done["dof"] = p.dof
        save()
    m2ll_fit = rec["fit"]["m2ll"]
    p_min = min([m2ll_fit] + [d for pts in done["points"].values() for _, d in pts])
    misfit = p_min / done["dof"]
    thresholds = (profile.CHI2_1_95, profile.CHI2_1_95 * max(1.0, misfit))
    done.update(p_min=p_min, misfit=misfit, shortfall=m2ll_fit - p_min, thresholds=thresholds)
    done["intervals"], done["scaled"] = {}, {}
    for name, pts in done["points"].items():
        deltas = [(v, d - p_min) for v, d in pts]
        bound = human_fit.FREE[fit.kind][name]
        for key, th in zip(("intervals", "scaled"), thresholds):
            iv = _hull(deltas, rec["starts"], name, p_min, th, bound)
            done[key][name] = {"ci95": [iv.lo, iv.hi], "ends": [iv.lo_end, iv.hi_end]}
    save()


def _hull(deltas: list, starts: list, name: str, p_min: float, threshold: float, bound: tuple):
    """The interval from the least to the farthest point within ``threshold`` on each side, the starts'
    fits among the points (each inside the constraints, so the profile at its value is at most its
    -2 log L): the DEC's two starts end in different minima and the inner fits, each from its neighbour,
    explore around one, so that the points within the threshold need not be one run. Each end says what
    ended it, as ``profile``'s (the next point out beyond the threshold, outside the constraints, or the
    bound), or ``another start`` where it is a start's fit with no point of the profile beyond it."""
    pts = [(v, d, False) for v, d in deltas] + [
        (float(st["values"][name]), st["m2ll"] - p_min, True) for st in starts
    ]
    pts.sort()
    inside = [i for i, (_, d, _) in enumerate(pts) if d <= threshold]
    if not inside:
        return profile.Interval(math.nan, math.nan, "empty", "empty")
    ends = []
    for i, j, edge in ((inside[0], inside[0] - 1, bound[0]), (inside[-1], inside[-1] + 1, bound[1])):
        if pts[i][2] and not (0 <= j < len(pts)):  # a start's fit, no point of the profile beyond it
            ends.append((pts[i][0], "another start"))
        elif 0 <= j < len(pts):
            ends.append((pts[i][0], "constraint" if math.isinf(pts[j][1]) else "likelihood"))
        else:
            ends.append((pts[i][0], "bound" if math.isclose(pts[i][0], edge) else "likelihood"))
    return profile.Interval(ends[0][0], ends[1][0], ends[0][1], ends[1][1])


def subject_fit(path: Path, subject: str, kind: str) -> tuple[dict, float]:
    """The free parameters of ``subject``'s joint fit of ``kind`` in the population file ``path``
    (``posturob-mj fit --out``'s ``population.csv``) and its cost ``0.5 sum z^2``
    (``human_fit.search_cost`` of its fit errors)."""
    row = read_population_csv(path).get(kind, {}).get(subject)
    if row is None:
        raise ValueError(f"{path}: no {kind} fit of {subject!r}")
    return {n: float(row[n]) for n in human_fit.FREE[kind]}, joint_cost(row)


def _bootstrap(rec, group, kind, n_boot, save) -> None:
    """``n_boot`` resampled means fitted as the mean is (population_fit's tasks, seed 0)."""
    done = rec.setdefault("bootstrap", {"fits": []})
    tasks = [t for t in population_fit._mean_tasks(group, (kind,), n_boot, 0) if t[0][0] == "boot"]
    for _, args in tasks[len(done["fits"]) :]:
        fit, cpu, wall, load = _timed(population_fit._task, *args)
        done["fits"].append(
            {
                "values": fit.values,
                "converged": bool(fit.converged),
                "cpu_s": cpu,
                "wall_s": wall,
                "load_1min": load,
            }
        )
        save()
    values = [f["values"] for f in done["fits"]]
    done["ci95"] = {
        n: [float(np.percentile([v[n] for v in values], q)) for q in (2.5, 97.5)]
        for n in human_fit.FREE[kind]
    }
    done["n_converged"] = sum(f["converged"] for f in done["fits"])
    save()


def _g(v) -> str:
    return "empty" if v is None or not math.isfinite(v) else f"{v:.4g}"


def _verdict(iv: dict, bound: tuple, unconverged: int = 0) -> str:
    """``docs/human-data.md``'s identification rule (``tests/test_mean_intervals_doc.py`` restates it)."""
    if unconverged:
        return "not quotable"
    lo, hi = iv["ci95"]
    if lo is None or not (math.isfinite(lo) and math.isfinite(hi)):
        return "not identified"
    if "bound" in iv["ends"]:
        return "at its bound" if hi - lo < 0.1 * (bound[1] - bound[0]) else "not identified"
    return "identified" if lo > 0 and hi / lo < 10.0 else "not identified"


def _rough(prof: dict, name: str) -> bool:
    """``profile.rough`` of the file's profile of ``name`` (absolute -2 log L) at its scaled threshold."""
    deltas = [(v, d - prof["p_min"]) for v, d in prof["points"][name]]
    return profile.rough(deltas, prof["thresholds"][1])


def capped(run: dict) -> list | None:
    """The values of a run's inner fits that stopped at their round cap; None where the file does not say
    (runs before they were recorded, whose count held the fits that saw no point inside too)."""
    if "capped" in run:
        return run["capped"]
    return [] if run["n_unconverged"] == 0 else None


def n_capped_outside(run: dict, iv: profile.Interval) -> int:
    """``profile.capped_outside`` of a run; where its file does not say which were capped, all of them."""
    values = capped(run)
    return run["n_unconverged"] if values is None else profile.capped_outside(iv, values)


def markdown_scaled(rec: dict) -> str:
    """The page's table of a profile that bisected the scaled threshold only (``--scaled-only``): one row
    per parameter profiled, with what its inner fits did and ``profile.verdict`` of its interval."""
    prof, boot = rec["profile"], rec.get("bootstrap", {})
    lines = [
        "| parameter | fitted | 95 % profile, scaled by the misfit | its ends "
        "| inner fits: at their cap (outside the interval) / no point inside / did not move / all "
        "| bootstrap 95 % | verdict |",
        "|---|---|---|---|---|---|---|",
    ]
    for name, value in rec["fit"]["values"].items():
        if name not in prof["scaled"]:
            continue
        iv, verdict = scaled_verdict(rec, name)
        run = prof["runs"][name]
        ci = boot.get("ci95", {}).get(name)
        cells = [
            f"`{name}`",
            _g(value),
            _span(iv),
            "/".join(prof["scaled"][name]["ends"]),
            f"{run['n_unconverged']} ({n_capped_outside(run, iv)}) / {run.get('n_no_point', '-')} / "
            f"{run.get('n_unmoved', 0)} / {run['n_fits']}",
            f"{_g(ci[0])} to {_g(ci[1])}" if ci else "-",
            verdict,
        ]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def scaled_verdict(rec: dict, name: str) -> tuple[profile.Interval, str]:
    """The scaled interval of ``name`` in a profiled file and its ``profile.verdict``."""
    prof = rec["profile"]
    sc, run = prof["scaled"][name], prof["runs"][name]
    lo, hi = sc["ci95"]
    iv = profile.Interval(math.nan if lo is None else lo, math.nan if hi is None else hi, *sc["ends"])
    bound = human_fit.FREE[rec["kind"]][name]
    return iv, profile.verdict(iv, bound, n_capped_outside(run, iv), _rough(prof, name))


def _span(iv: profile.Interval) -> str:
    return "empty" if not math.isfinite(iv.lo) else f"{_g(iv.lo)} to {_g(iv.hi)}"


def markdown_subjects(recs: list[dict], names: list[str] | None = None) -> str:
    """The page's table of subjects' profiles (``--subject`` files, one kind): one row per parameter,
    one column per subject, each cell its fitted value, scaled interval and verdict; then each fit's
    cost, its misfit and how far it lies above the least -2 log L found (``shortfall``).

    Raises
    ------
    ValueError
        Where a file (named by ``names``) is not a profiled ``--subject`` file, or the files are of more
        than one controller.
    """
    names = names or [f"file {i}" for i in range(len(recs))]
    unread = [n for n, r in zip(names, recs) if "subject" not in r or "scaled" not in r.get("profile", {})]
    if unread:
        raise ValueError(f"--table: expected profiled --subject files, got {', '.join(unread)}")
    kinds = {r["kind"] for r in recs}
    if len(kinds) != 1:
        raise ValueError(f"--table: expected files of one controller, got {sorted(kinds)}")
    lines = [
        "| parameter | " + " | ".join(r["subject"] for r in recs) + " |",
        "|---" * (len(recs) + 1) + "|",
    ]
    for name in human_fit.FREE[kinds.pop()]:
        cells = []
        for r in recs:
            if name not in r["profile"]["scaled"]:
                cells.append("-")
                continue
            iv, verdict = scaled_verdict(r, name)
            ends = "" if iv.lo_end == iv.hi_end == "likelihood" else f" ({iv.lo_end}/{iv.hi_end})"
            cells.append(f"{_g(r['fit']['values'][name])}: {_span(iv)}{ends}, {verdict}")
        lines.append(f"| `{name}` | " + " | ".join(cells) + " |")
    for what, cell in (
        ("cost 0.5 sum z^2 (start's)", lambda r: f"{r['fit']['cost']:.4g} ({r['start_cost']:.4g})"),
        ("misfit (-2 log L / dof)", lambda r: f"{r['profile']['misfit']:.3g}"),
        ("shortfall [-2 log L]", lambda r: f"{r['profile']['shortfall']:.3g}"),
    ):
        lines.append(f"| {what} | " + " | ".join(cell(r) for r in recs) + " |")
    return "\n".join(lines)


def markdown(rec: dict) -> str:
    """The page's tables of ``rec``: one row per start, one per parameter profiled or bootstrapped."""
    if not rec.get("profile", {}).get("steps", {}).get("plain", True):
        return markdown_scaled(rec)
    lines = [
        "| start | cost | -2 log L | converged | evaluations | CPU [s] | wall [s] | load |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for i, st in enumerate(rec["starts"]):
        lines.append(
            f"| start {i + 1} | {st['cost']:.4f} | {st['m2ll']:.1f} | {'yes' if st['converged'] else 'no'} | "
            f"{st['n_evaluations']} | {st['cpu_s']:.0f} | {st['wall_s']:.0f} | {st['load_1min']:.1f} |"
        )
    prof, boot = rec.get("profile", {}), rec.get("bootstrap", {})
    lines += [
        "",
        "| parameter | fitted | profile 95 % | scaled by the misfit | its ends | inner fits converged "
        "| bootstrap 95 % | verdict |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for name, value in rec["fit"]["values"].items():
        if name not in prof.get("scaled", {}) and name not in boot.get("ci95", {}):
            continue
        cells = [f"`{name}`", _g(value)]
        if name in prof.get("scaled", {}):
            for key in ("intervals", "scaled"):
                lo, hi = prof[key][name]["ci95"]
                cells.append("empty" if lo is None or not math.isfinite(lo) else f"{_g(lo)} to {_g(hi)}")
            cells.append("/".join(prof["scaled"][name]["ends"]))
            run = prof["runs"][name]
            cells.append(f"{run['n_fits'] - run['n_unconverged']} of {run['n_fits']}")
        else:
            cells += ["-", "-", "-", "-"]
        ci = boot.get("ci95", {}).get(name)
        cells.append(f"{_g(ci[0])} to {_g(ci[1])}" if ci else "-")
        scaled = prof.get("scaled", {}).get(name)
        bound = human_fit.FREE[rec["kind"]][name]
        cells.append(_verdict(scaled, bound, prof["runs"][name]["n_unconverged"]) if scaled else "-")
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def merge(rec: dict, parts: list[dict]) -> None:
    """Into ``rec`` (a file with the fit), the profiles and bootstrap of ``parts``, each a copy of that
    file run with ``--profile --names ...`` or ``--bootstrap`` in its own process: a later part's
    parameter replaces an earlier's (the same parameter again with more inner rounds), each parameter's
    run keeps its inner fits' rounds, and the parts' runs are appended to ``rec``'s. The intervals are
    read afterwards against the least found over every parameter (``--resume --profile``)."""
    n0 = len(rec["runs"])
    prof = rec.setdefault("profile", {"points": {}, "runs": {}})
    for part in parts:
        if part["fit"]["values"] != rec["fit"]["values"]:
            raise ValueError("--merge: a part's fit is not --out's")
        p = part.get("profile", {})
        for name, points in p.get("points", {}).items():
            prof["points"][name] = points
            run = dict(p["runs"][name])
            run.setdefault("inner_rounds", p["steps"].get("restarts"))
            prof["runs"][name] = run
        if p:
            prof["steps"] = {k: v for k, v in p["steps"].items() if k != "restarts"}
            prof["dof"] = p["dof"]
        if "bootstrap" in part:
            rec["bootstrap"] = part["bootstrap"]
        rec["runs"] += part["runs"][n0:]


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("eyes", choices=("closed", "open"))
    ap.add_argument("kind", choices=human_fit.KINDS)
    ap.add_argument("--out", required=True, type=Path)
    ap.add_argument("--profile", action="store_true")
    ap.add_argument("--names", help="the parameters to profile, comma separated, in order (default all)")
    ap.add_argument("--first-step", type=float, default=1e-3, help="profile: first step, share of the range")
    ap.add_argument("--bisections", type=int, default=5, help="profile: bisections of a crossing")
    ap.add_argument("--inner-rounds", type=int, default=3, help="profile: rounds at most of an inner fit")
    ap.add_argument("--scaled-only", action="store_true", help="profile: bisect the scaled threshold only")
    ap.add_argument("--bootstrap", type=int, default=0, metavar="N")
    ap.add_argument("--resume", action="store_true", help="keep what --out holds, run the rest")
    ap.add_argument("--markdown", action="store_true", help="print --out's tables for docs/human-data.md")
    ap.add_argument(
        "--merge",
        nargs="+",
        type=Path,
        metavar="PART",
        help="merge the profiles and bootstrap of PART files (copies of --out, each run in its own process) "
        "into --out, then read the intervals (with --profile)",
    )
    ap.add_argument(
        "--subject",
        metavar="NAME",
        help="one subject's FRF instead of the mean (N = 1: read the scaled intervals), its fit from its "
        "row of --subject-fits",
    )
    ap.add_argument(
        "--subject-fits",
        type=Path,
        metavar="CSV",
        help="the population file whose subject's joint fit starts --subject's "
        "(default the shipped docs/fits/population_eyes_closed.csv or population_eyes_open.csv)",
    )
    ap.add_argument(
        "--held-out",
        action="store_true",
        help="fit the mean's 0.5 deg FRF alone (its held-out fit), from ROBUST_START and from the mean's "
        "joint fit in the shipped docs/fits/population_profile_<eyes>_<kind>.json",
    )
    ap.add_argument(
        "--table",
        nargs="+",
        type=Path,
        metavar="FILE",
        help="print the subjects' table of these --subject files (their scaled intervals and verdicts)",
    )
    args = ap.parse_args()
    if args.table:
        try:
            recs = [json.loads(f.read_text()) for f in args.table]
        except (OSError, ValueError) as err:
            print(f"--table: {err}", file=sys.stderr)
            return 2
        try:
            print(markdown_subjects(recs, [str(f) for f in args.table]))
        except ValueError as err:
            print(err, file=sys.stderr)
            return 2
        return 0
    if args.markdown:
        rec = json.loads(args.out.read_text())
        if "profile" in rec and "scaled" not in rec["profile"]:
            print(f"--markdown: {args.out}'s profile is still running (no intervals yet)", file=sys.stderr)
            return 2
        print(markdown(rec))
        return 0
    if args.bootstrap < 0:
        print(f"--bootstrap: expected >= 0, got {args.bootstrap}", file=sys.stderr)
        return 2
    names = args.names.split(",") if args.names else list(human_fit.FREE[args.kind])
    unknown = [n for n in names if n not in human_fit.FREE[args.kind]]
    if unknown:
        print(f"--names: expected free parameters of {args.kind}, got {unknown}", file=sys.stderr)
        return 2
    if args.out.exists() and not (args.resume or args.merge):
        print(f"--out {args.out}: exists; use --resume to continue it", file=sys.stderr)
        return 2
    if args.subject is not None and args.bootstrap:
        print("--bootstrap: a bootstrap over subjects needs the mean, not --subject", file=sys.stderr)
        return 2
    if args.held_out and (args.subject is not None or args.bootstrap):
        # A population file holds the subjects' held-out errors, not their parameters to start from.
        print("--held-out: the mean's fit alone, without --subject or --bootstrap", file=sys.stderr)
        return 2
    shared = Path(os.environ.get("POSTUROB_SHARED", ROOT.parent / "shared"))
    pop = population.read(shared / "comtest" / "np_gain_phase" / "np_gain_phase.csv")
    group = pop.group(args.eyes)
    target = (group.mean(), group.sd(), len(group.subjects))
    starts = [human_fit.ROBUST_START[args.kind]]
    amplitudes = population.AMPLITUDES_DEG
    if args.held_out:
        joint = ROOT / "docs" / "fits" / f"population_profile_{args.eyes}_{args.kind}.json"
        try:
            starts.append(json.loads(joint.read_text())["fit"]["values"])
        except (OSError, ValueError, KeyError) as err:
            print(f"--held-out: no joint fit to start from in {joint} ({err})", file=sys.stderr)
            return 2
        amplitudes = (0.5,)
    if args.subject is not None:
        try:
            (subject,) = pop.identify([args.subject])
            fits = args.subject_fits or ROOT / "docs" / "fits" / f"population_eyes_{args.eyes}.csv"
            start, start_cost = subject_fit(fits, subject, args.kind)
            starts = [start]
        except (OSError, ValueError) as err:
            print(f"--subject: {err}", file=sys.stderr)
            return 2
        target = (group.h[group.subjects.index(subject)], group.sd(), 1)
    rec = json.loads(args.out.read_text()) if args.resume or args.merge else {}
    if rec and rec.get("subject") != (None if args.subject is None else subject):
        print(
            f"--out {args.out}: holds {rec.get('subject', 'the mean')}, not {args.subject}", file=sys.stderr
        )
        return 2
    held = tuple(rec.get("amplitudes_deg", population.AMPLITUDES_DEG))
    if rec and held != tuple(amplitudes):
        print(f"--out {args.out}: holds a fit at {held} deg, not {tuple(amplitudes)}", file=sys.stderr)
        return 2
    if args.merge:
        try:
            merge(rec, [json.loads(f.read_text()) for f in args.merge])
        except (OSError, ValueError) as err:
            print(f"--merge: {err}", file=sys.stderr)
            return 2
    commit = subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True, cwd=ROOT)
    rec.setdefault("runs", []).append(
        {"started": _utc(), "commit": commit.stdout.strip(), "load_1min": _load()}
    )
    rec.update(eyes=args.eyes, kind=args.kind, n_subjects=target[2], amplitudes_deg=list(amplitudes))
    if args.held_out:
        rec["start_from"] = str(joint.relative_to(ROOT))
    if args.subject is not None:
        where = fits.resolve().relative_to(ROOT) if fits.resolve().is_relative_to(ROOT) else fits
        rec.update(subject=subject, start_cost=start_cost, start_from=str(where))

    def save():
        rec["runs"][-1]["ended"] = _utc()
        text = json.dumps(rec, indent=1, default=lambda v: v.tolist() if hasattr(v, "tolist") else float(v))
        tmp = args.out.with_suffix(".tmp")
        tmp.write_text(text.replace("NaN", "null") + "\n")
        tmp.replace(args.out)

    if "fit" in rec:
        # The fit lies on the held constraints' boundary, and in this process's fresh form cache a DEC's
        # can read a rounding outside them (its FRFs differ by up to 2e-6 relative): one round from the
        # last point inside them next to it (near_start) ends within 1e-4 of its cost (1.3e-5 measured).
        fit = human_fit.fit_subject(
            *target[:2],
            args.kind,
            amplitudes_deg=amplitudes,
            start=rec["fit"]["values"],
            restarts=0,
            polish=0,
            near_start=True,
        )
        if not math.isclose(fit.cost, rec["fit"]["cost"], rel_tol=1e-4):
            print(f"--resume: {args.out}'s fit is not reproduced by this code", file=sys.stderr)
            return 2
    else:
        fit = _fits(rec, target, args.kind, save, starts, amplitudes)
    print(f"{_utc()} fit: cost {rec['fit']['cost']:.4f} converged {rec['fit']['converged']}", flush=True)
    if args.profile:
        steps = {"first_step": args.first_step, "bisections": args.bisections, "plain": not args.scaled_only}
        steps["restarts"] = args.inner_rounds
        _profile(rec, target, fit, names, save, steps)
        print(f"{_utc()} profile: shortfall {rec['profile']['shortfall']:.3g}", flush=True)
    if args.bootstrap:
        _bootstrap(rec, group, args.kind, args.bootstrap, save)
        print(f"{_utc()} bootstrap: {len(rec['bootstrap']['fits'])} fits", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
