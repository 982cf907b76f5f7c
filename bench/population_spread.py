"""How much of a subject the population fit's parameters carry: each chosen subject's fit without the margin
constraints (``population_fit``'s ``unconstrained`` task: stable, no margins; the same start, the mean's
joint fit, and the same budgets as the constrained fit), written beside the constrained fits of
``bench/population_refit.py``'s log, so that the spread of each parameter across subjects under the
constraints can be set against its spread without them (``bench/population_tables.py`` compares them).

Run: ``nice -n 19 .venv/bin/python bench/population_spread.py closed --refit-log LOG.pkl --every 5
--out docs/fits/population_spread_eyes_closed.csv`` (the refit's log gives the mean's fits the subjects
start from; ``--every 5`` takes every fifth subject in the file's order, from ``--start``). These are the
refit's own ``unconstrained`` tasks: where its log holds them (a refit without ``--no-relaxed``),
``--from-log`` writes them from there instead of fitting them again.
"""

from __future__ import annotations

import argparse
import csv
import sys
import time
from pathlib import Path

from population_refit import read_group, read_log

from posturob_mj.analysis import human_fit
from posturob_mj.experiments import population_fit

ROOT = Path(__file__).resolve().parents[1]
#: Columns of the output: the subject, the controller, then every free parameter and the fit's errors.
PARAMS = tuple(dict.fromkeys(n for k in human_fit.KINDS for n in human_fit.FREE[k]))
COLUMNS = ("subject", "eyes", "controller") + PARAMS + ("fit_error_0.5deg", "fit_error_1deg", "converged")


def _row(subject: str, eyes: str, fit: human_fit.SubjectFit) -> dict:
    row = {"subject": subject, "eyes": eyes, "controller": fit.kind, "converged": fit.converged}
    row.update({n: f"{fit.values[n]:.6g}" if n in fit.values else "nan" for n in PARAMS})
    row.update({f"fit_error_{a}": f"{fit.error[i]:.6g}" for i, a in enumerate(("0.5deg", "1deg"))})
    return row


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("eyes", choices=("closed", "open"))
    ap.add_argument("--refit-log", required=True, type=Path, help="bench/population_refit.py's --log")
    ap.add_argument("--every", type=int, default=5, help="every n-th subject in the file's order")
    ap.add_argument("--start", type=int, default=0, help="the first subject taken (0: the file's first)")
    ap.add_argument("--workers", type=int, default=1)
    ap.add_argument(
        "--from-log", action="store_true", help="take the fits from --refit-log (its unconstrained fits)"
    )
    ap.add_argument("--out", required=True, type=Path, help="the CSV to write (refused if it exists)")
    args = ap.parse_args(argv)
    if args.every < 1:
        sys.exit(print("--every: expected a positive integer", file=sys.stderr) or 2)
    if args.start < 0:
        sys.exit(print("--start: expected an integer >= 0", file=sys.stderr) or 2)
    if args.out.exists():
        sys.exit(print(f"--out {args.out}: exists", file=sys.stderr) or 2)
    group = read_group(args.eyes)
    log = read_log(args.refit_log)
    means = {k: log.get(("mean", k, "joint")) for k in human_fit.KINDS}
    if any(m is None for m in means.values()):
        sys.exit(
            print(f"--refit-log {args.refit_log}: the mean's joint fits are not in it", file=sys.stderr) or 2
        )
    sd = group.sd()
    chosen = group.subjects[args.start :: args.every]
    tasks = [
        (
            (s, k),
            (
                k,
                group.h[group.subjects.index(s)],
                sd,
                "unconstrained",
                dict(means[k].values),
                population_fit.SUBJECT_ITERATIONS,
                population_fit.SUBJECT_RESTARTS,
                population_fit.SUBJECT_POLISH,
            ),
        )
        for s in chosen
        for k in human_fit.KINDS
    ]
    args.out.parent.mkdir(parents=True, exist_ok=True)
    t0 = time.time()
    if args.from_log:
        missing = [key for key, _ in tasks if (*key, "unconstrained") not in log]
        if missing:
            msg = f"--refit-log {args.refit_log}: no unconstrained fit of {missing[0][0]!r} ({missing[0][1]})"
            sys.exit(print(msg, file=sys.stderr) or 2)
        fits = (((s, k), log[(s, k, "unconstrained")]) for (s, k), _ in tasks)
    else:
        fits = population_fit._run_tasks(tasks, args.workers, None, None)
    with args.out.open("x", newline="") as fh:  # each fit written as it finishes: a stopped run keeps them
        w = csv.DictWriter(fh, fieldnames=COLUMNS)
        w.writeheader()
        for (s, k), fit in fits:
            w.writerow(_row(s, group.eyes, fit))
            fh.flush()
            load = open("/proc/loadavg").read().split()[0]
            print(f"{time.time() - t0:7.0f} s  load {load}  {s} {k} error {fit.error.round(2)}", flush=True)
    print(f"wrote {args.out}: {len(tasks)} fits of {len(chosen)} subjects")


if __name__ == "__main__":
    main()
