"""The population fit of ``posturob-mj fit CSV --subjects all`` (its tasks, ``population_fit``'s), one eyes
condition at a time, each fit appended to a file as it finishes: a run stopped early keeps the subjects
done. ``--no-relaxed`` leaves out each subject's fit without the margin constraints (the ``relaxed_*``
columns), a third of the work; ``--means-only`` stops after the means' fits, which the subjects' start
from (``--resume`` continues). ``--write DIR`` then writes ``population.csv`` and ``population.json`` of
the subjects whose joint and held-out fits are done (the mean and the SD that weights every error are the
whole group's).

Run: ``nice -n 19 .venv/bin/python bench/population_refit.py closed --workers 2 --log LOG.pkl``, then
``... closed --log LOG.pkl --write DIR``. ``--subjects 0:25`` and ``--subjects 25:`` (each with its own
copy of the log of the means) share a condition between two processes; concatenate their logs
(``cat A B > LOG``) for ``--write``. ``--subjects 0::5`` fits every fifth subject.

``--subject-rounds N`` gives each subject's search N rounds (``population_fit.SUBJECT_RESTARTS``, the
fit's default 2; a search stops earlier where a round gains less than ``human_fit.CONVERGED_COST``): with a
``--log`` that holds the means' fits of a run with the default, the subjects start from the same means,
and the two runs' files say what the budget changes. ``--kinds independent_channel`` fits one controller
only (no ``--write``); ``--hold w_vest=1`` holds a free parameter at a value in every fit.
"""

from __future__ import annotations

import argparse
import os
import pickle
import time
from pathlib import Path

from posturob_mj.analysis import human_fit, population
from posturob_mj.experiments import population_fit

ROOT = Path(__file__).resolve().parents[1]


def read_group(eyes: str) -> population.Group:
    """The subjects of one eyes condition in the lab's population file ($POSTUROB_SHARED or ../shared)."""
    shared = Path(os.environ.get("POSTUROB_SHARED", ROOT.parent / "shared"))
    return population.read(shared / "comtest" / "np_gain_phase" / "np_gain_phase.csv").group(eyes)


def _held(tasks: list, hold: dict) -> list:
    """``tasks`` of ``population_fit._task`` with ``hold`` (free parameters held at values) added to
    each, the budgets the tasks leave out written out (the mean's)."""
    defaults = (population_fit.MEAN_ITERATIONS, population_fit.MEAN_RESTARTS, population_fit.MEAN_POLISH)
    return [(key, args + defaults[len(args) - 5 :] + (hold,)) for key, args in tasks] if hold else tasks


def _fit(group, args) -> None:
    kinds = args.kinds
    population_fit.SUBJECT_RESTARTS = args.subject_rounds
    done = read_log(args.log) if args.resume and os.path.exists(args.log) else {}
    if done:
        print(f"resuming {args.log}: {len(done)} fits done", flush=True)
    log = open(args.log, "ab")
    t0 = time.time()

    def record(key, fit):
        pickle.dump((key, fit), log)
        log.flush()
        print(f"{time.time() - t0:7.0f} s  load {open('/proc/loadavg').read().split()[0]}  {key}", flush=True)

    results = dict(done)
    mean_tasks = [t for t in population_fit._mean_tasks(group, kinds, 0, 0) if t[0] not in done]
    mean_tasks = _held(mean_tasks, args.hold)
    for key, fit in population_fit._run_tasks(mean_tasks, args.workers, None, None):
        results[key] = fit
        record(key, fit)
    joints = {k: results[("mean", k, "joint")] for k in kinds}
    held_tasks = [t for t in population_fit._heldout_mean_tasks(group, kinds, joints) if t[0] not in done]
    for key, fit in population_fit._run_tasks(_held(held_tasks, args.hold), args.workers, None, None):
        results[key] = fit
        record(key, fit)
    if args.means_only:
        return
    means = {(k, w): results[("mean", k, w)] for k in kinds for w in ("joint", "heldout")}
    tasks = [
        t
        for t in population_fit._subject_tasks(group, kinds, True, not args.no_relaxed, means)
        if t[0] not in done
    ]
    tasks = _held(tasks, args.hold)
    chosen = group.subjects[slice(*args.subjects)]
    # the mean's fit without the constraints goes with the process that fits the file's last subjects
    mean_relaxed = [t for t in tasks if t[0][0] == "mean"] if chosen[-1:] == group.subjects[-1:] else []
    by_subject = sorted((t for t in tasks if t[0][0] in chosen), key=lambda t: group.subjects.index(t[0][0]))
    for key, fit in population_fit._run_tasks(by_subject + mean_relaxed, args.workers, None, None):
        record(key, fit)


def read_log(path) -> dict:
    """``{key: SubjectFit}`` of a log of this script (pickled pairs, appended as the fits finish)."""
    results = {}
    with open(path, "rb") as f:
        while True:
            try:
                key, fit = pickle.load(f)
            except EOFError:
                return results
            results[key] = fit


def _write(group, args) -> None:
    results = read_log(args.log)
    kinds = human_fit.KINDS
    done = [
        s for s in group.subjects if all((s, k, w) in results for k in kinds for w in ("joint", "heldout"))
    ]
    # The mean's fit without the constraints runs last; where it did not run, its place holds the joint
    # fit, and population.json says so (``mean_relaxed_fitted``).
    relaxed = {k: ("mean", k, "relaxed") in results for k in kinds}
    for k in kinds:
        results.setdefault(("mean", k, "relaxed"), results[("mean", k, "joint")])
    mean = {k: population_fit._mean_entry(group, k, results, 0, False) for k in kinds}
    sd = group.sd()
    rows = []
    for s in done:
        b = population_fit.bounds(group.h[group.subjects.index(s)], sd)
        for k in kinds:
            j, h, r = (results.get((s, k, w)) for w in ("joint", "heldout", "unconstrained"))
            rows.append(population_fit.Row(s, group.eyes, j, h, r, b))
    result = population_fit.PopulationFit(group, rows, mean)
    out = Path(args.write)
    out.mkdir(parents=True, exist_ok=True)
    extra = {"subjects_done": len(done), "mean_relaxed_fitted": relaxed}
    population_fit.write(result, out, force=True, extra=extra)
    print(f"wrote {out}: {len(done)} of {len(group.subjects)} subjects")


def _span(text: str) -> tuple[int | None, ...]:
    """``I:J`` or ``I:J:K`` as a slice's start, stop and step (any may be empty)."""
    parts = text.split(":")
    try:
        if not 2 <= len(parts) <= 3:
            raise ValueError
        span = tuple(int(p) if p else None for p in parts)
        if len(span) == 3 and span[2] is not None and span[2] < 1:
            raise ValueError
        return span
    except ValueError:
        msg = f"expected I:J or I:J:K with K > 0 (a slice of the file's subjects), got {text!r}"
        raise argparse.ArgumentTypeError(msg) from None


def _rounds(text: str) -> int:
    try:
        n = int(text)
        if n < 1:
            raise ValueError
        return n
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a positive integer, got {text!r}") from None


def _kinds(text: str) -> tuple[str, ...]:
    kinds = tuple(k for k in text.split(",") if k)
    unknown = [k for k in kinds if k not in human_fit.KINDS]
    if not kinds or unknown:
        raise argparse.ArgumentTypeError(f"expected some of {', '.join(human_fit.KINDS)}, got {text!r}")
    return kinds


def _hold(text: str) -> tuple[str, float]:
    name, sep, value = text.partition("=")
    try:
        if not sep:
            raise ValueError
        return name, float(value)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected NAME=VALUE, got {text!r}") from None


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("eyes", choices=("closed", "open"))
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--log", required=True, help="the fits, appended as they finish (pickle)")
    ap.add_argument("--no-relaxed", action="store_true")
    ap.add_argument("--resume", action="store_true", help="skip the fits --log already holds")
    ap.add_argument(
        "--means-only", action="store_true", help="stop after the means' fits (continue with --resume)"
    )
    ap.add_argument(
        "--subjects",
        type=_span,
        default=(0, None),
        metavar="I:J[:K]",
        help="fit the file's subjects I to J-1 only (a Python slice, every K-th), so that processes with "
        "their own logs can share a condition: concatenated, their logs are one log",
    )
    ap.add_argument(
        "--subject-rounds",
        type=_rounds,
        default=population_fit.SUBJECT_RESTARTS,
        metavar="N",
        help=f"rounds of each subject's search (default {population_fit.SUBJECT_RESTARTS}, the fit's)",
    )
    ap.add_argument(
        "--kinds",
        type=_kinds,
        default=human_fit.KINDS,
        metavar="LIST",
        help="controllers, commas (default both; --write needs both)",
    )
    ap.add_argument(
        "--hold",
        type=_hold,
        action="append",
        default=[],
        metavar="NAME=VALUE",
        help="a free parameter held at VALUE in every fit (repeatable)",
    )
    ap.add_argument("--write", metavar="DIR", help="write the outputs of the fits in --log instead")
    args = ap.parse_args()
    args.hold = dict(args.hold)
    if args.write and args.kinds != human_fit.KINDS:
        ap.error("--write: the outputs need both controllers' fits (leave out --kinds)")
    group = read_group(args.eyes)
    (_write if args.write else _fit)(group, args)


if __name__ == "__main__":
    main()
