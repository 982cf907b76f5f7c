"""The population mean's fits with the ankle's integral gain held at a cited value: what fixing it cost.

The fits fix the integral gain at 0 (``human_fit.FIXED``'s source). Before, it was free, and the eyes-closed
profile of the independent channel's ``ki.0`` spanned 6.2-74 N m/(rad s) (``docs/human-data.md``, *The
integral gain held at its cited values*): not identified by the page's rule, which asks for such a
parameter to be fixed at a cited value. The cited values are no integral, 0 (Peterka's model as PMC5664365
fits it; the two published tables read, PMC5664365 Table 1 and Pasma et al. 2018 Table 3,
``published_sets.SETS``), and the lab's own start value, 77 (``Ki`` of COMTEST
``ANALYSIS/MATLAB/Model_SingelPendelCOMrot.m``, ``fit.LAB_START``). For each controller and each value,
the 49 subjects' mean is fitted at both amplitudes as the population fit fits it (``population_fit``'s mean
budgets, the held margin constraints) with ``ki.0`` free as it was (:data:`FREE_WITH_INTEGRAL`) and held
there (``human_fit.fit_subject(hold=...)``), from the starts the mean's fit takes (``ROBUST_START`` and,
for the DEC, its tilt threshold 0) and from the mean's fit with the integral free (:data:`FREE_MEANS`); the
best inside the held constraints is kept. Each is also fitted to 0.5 deg alone the same way, and predicts
1 deg (the held-out error).

``--write FILE`` records the fits (``docs/fits/population_integral_held_closed.json``); ``--markdown
FILE`` prints the page's table from it, with the free fit beside (``tests/test_integral_held.py`` checks
the table against the file and the file's errors against its parameters on the lab's data).

The subjects: ``--means-log LOG`` writes the means' fits with no integral (both kinds, joint and held out,
as above) as a log of ``bench/population_refit.py``, from which ``bench/population_refit.py EYES --resume
--log LOG --kinds KIND --hold ki.0=0 --no-relaxed`` fitted the 49 subjects with no integral while it was
free (on e221079); ``--subjects LOG [LOG ...] --write FILE`` records such fits
(``docs/fits/population_eyes_closed_no_integral.json``) and ``--markdown-subjects FILE`` prints the page's
comparison with the subjects' fits with the integral free (``docs/fits/population_eyes_<eyes>_integral_free
.csv``): the median errors and the held-out comparison, the DEC's error at 1 deg less the independent
channel's.

Run: ``.venv/bin/python bench/integral_held.py --write docs/fits/population_integral_held_closed.json``
(measured run time in ``docs/human-data.md``).
"""

from __future__ import annotations

import argparse
import contextlib
import csv
import json
import pickle
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from population_means import LABELS, lab_file  # noqa: E402
from population_refit import read_log  # noqa: E402

from posturob_mj.analysis import human_fit, population  # noqa: E402
from posturob_mj.experiments import population_fit  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]

#: The cited values of the integral gain [N m/(rad s)] and where each is from.
CITED = {
    0.0: "no integral: Peterka's model, PMC5664365 Table 1, Pasma et al. 2018 Table 3",
    77.0: "the lab's start value, `Model_SingelPendelCOMrot.m`",
}


#: The means' fits and the subjects' files of the population fit with the integral gain free, before it
#: was fixed at 0 (``bench/population_means.py``'s and ``bench/population_refit.py``'s form).
FREE_MEANS = ROOT / "docs" / "fits" / "population_means_integral_free.json"


def _with_integral(bounds: dict) -> dict:
    """``bounds`` with the ankle's integral gain free, 0-400 N m/(rad s), after its ankle damping."""
    out = {}
    for name, bound in bounds.items():
        out[name] = bound
        if name == "kd.0":
            out["ki.0"] = (0.0, 400.0)
    return out


#: ``human_fit.FREE`` as those fits had it.
FREE_WITH_INTEGRAL = {kind: _with_integral(bounds) for kind, bounds in human_fit.FREE.items()}
#: ``human_fit.ROBUST_START`` as those fits had it (the search of ``bench/intrinsic_feasibility.py`` with
#: the integral free; its worst ratios 0.8378 and 0.8296).
ROBUST_START_WITH_INTEGRAL = {
    "independent_channel": {
        "w_vest": 0.0,
        "kp.0": 944.95,
        "kd.0": 330.28,
        "ki.0": 8.73,
        "kp.1": 189.99,
        "kd.1": 11.45,
    },
    "dec": {
        "gravity_compensation.0": 0.0,
        "kp.0": 927.74,
        "kd.0": 323.58,
        "ki.0": 8.39,
        "kp.1": 73.87,
        "kd.1": 13.56,
        "tilt_threshold_rad_s": 0.004,
    },
}


@contextlib.contextmanager
def integral_free():
    """``human_fit``'s ``FREE`` and ``ROBUST_START`` as the fits with the integral free had them, within
    the block (a held parameter must be a free one; those fits started from that ``ROBUST_START``)."""
    saved = human_fit.FREE, human_fit.ROBUST_START
    human_fit.FREE, human_fit.ROBUST_START = FREE_WITH_INTEGRAL, ROBUST_START_WITH_INTEGRAL
    try:
        yield
    finally:
        human_fit.FREE, human_fit.ROBUST_START = saved


def free_mean(eyes: str, kind: str) -> dict:
    """The mean fit's entry of ``kind`` with the integral free (values, errors, shares within one SD)."""
    return json.loads(FREE_MEANS.read_text())[f"eyes_{eyes}"][kind]


def fit_held(eyes: str, kind: str, ki: float, amplitudes_deg: tuple = population.AMPLITUDES_DEG):
    """The mean's fit of ``kind`` at ``amplitudes_deg`` with ``ki.0`` held at ``ki`` (module docstring):
    its :class:`~posturob_mj.analysis.human_fit.SubjectFit` and the CPU time it took [s]."""
    group = population.read(lab_file()).group(eyes)
    t0 = time.process_time()
    with integral_free():
        starts = human_fit.starts_for(kind, human_fit.ROBUST_START[kind]) + [free_mean(eyes, kind)["values"]]
        fit = human_fit.fit_from_starts(
            group.mean(),
            group.sd(),
            kind,
            starts,
            hold={"ki.0": ki},
            amplitudes_deg=amplitudes_deg,
            max_nfev=population_fit.MEAN_ITERATIONS,
            restarts=population_fit.MEAN_RESTARTS,
            polish=population_fit.MEAN_POLISH,
            near_start=True,
        )
    return fit, time.process_time() - t0


def record(joint: human_fit.SubjectFit, heldout: human_fit.SubjectFit, cpu_s: float) -> dict:
    """A held value's ``joint`` fit (both amplitudes) and ``heldout`` one (0.5 deg) as the file keeps them."""
    return {
        "kind": joint.kind,
        "ki.0": joint.values["ki.0"],
        "values": joint.values,
        "stop": joint.stop,
        "meets_held": bool(human_fit.meets_held(joint)),
        "cost": joint.cost,
        "error": joint.error.tolist(),
        "within_sd": joint.within_sd.tolist(),
        "least_margins": joint.least_margins,
        "heldout_values": heldout.values,
        "heldout_stop": heldout.stop,
        "heldout_meets_held": bool(human_fit.meets_held(heldout)),
        "heldout_error_1deg": float(heldout.error[1]),
        "cpu_s": cpu_s,
    }


def markdown(data: dict) -> str:
    """The page's table: per controller, the free fit and each held value's fit."""
    lines = [
        "| controller | `ki.0` [N m/(rad s)] | cost | error 0.5 / 1 deg [SD] | bins within 1 SD | "
        "held out: error at 1 deg [SD] | `kp.0`, `kd.0` | stop |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for kind in human_fit.KINDS:
        free = data["free"][kind]
        e, w, v = free["error"], free["within_sd"], free["values"]
        cost = human_fit.search_cost(e)
        lines.append(
            f"| {LABELS[kind]} | free: {v['ki.0']:.3g} | {cost:.2f} | {e[0]:.2f} / {e[1]:.2f} | "
            f"{w[0]:.0%} / {w[1]:.0%} | {free['heldout_error_1deg']:.2f} | "
            f"{v['kp.0']:.0f}, {v['kd.0']:.0f} | the fit with it free |"
        )
        for r in (r for r in data["fits"] if r["kind"] == kind):
            e, w, v = r["error"], r["within_sd"], r["values"]
            lines.append(
                f"| {LABELS[kind]} | held at {r['ki.0']:g} ({CITED[r['ki.0']]}) | {r['cost']:.2f} | "
                f"{e[0]:.2f} / {e[1]:.2f} | {w[0]:.0%} / {w[1]:.0%} | {r['heldout_error_1deg']:.2f} | "
                f"{v['kp.0']:.0f}, {v['kd.0']:.0f} | {r['stop']}, held out {r['heldout_stop']}"
                f"{'' if r['meets_held'] and r['heldout_meets_held'] else ', outside the held constraints'} |"
            )
    return "\n".join(lines) + "\n"


def subject_records(logs: list[Path]) -> dict:
    """The subjects' fits of ``bench/population_refit.py`` logs, per controller and subject: the held
    ``ki.0``, the joint fit's values, errors and stop, and the held-out fit's error at 1 deg and stop."""
    fits: dict = {}
    for log in logs:
        fits.update(read_log(log))
    out: dict = {}
    for (who, kind, what), f in fits.items():
        if who == "mean" or what not in ("joint", "heldout"):
            continue
        entry = out.setdefault(kind, {}).setdefault(who, {})
        if what == "joint":
            entry.update(
                values=f.values, error=f.error.tolist(), stop=f.stop, meets_held=human_fit.meets_held(f)
            )
        else:
            entry.update(heldout_error_1deg=float(f.error[1]), heldout_stop=f.stop)
    return out


def free_subjects(eyes: str) -> dict:
    """The subjects' fits with the integral free (``docs/fits/population_eyes_<eyes>_integral_free.csv``) in
    the form of :func:`subject_records`, per controller and subject (errors and held-out error only)."""
    out: dict = {}
    with (FREE_MEANS.parent / f"population_eyes_{eyes}_integral_free.csv").open(newline="") as f:
        for row in csv.DictReader(f):
            out.setdefault(row["controller"], {})[row["subject"]] = {
                "error": [float(row["fit_error_0.5deg"]), float(row["fit_error_1deg"])],
                "heldout_error_1deg": float(row["heldout_error_1deg"]),
            }
    return out


def _comparison(dec: dict, ic: dict) -> str:
    """The held-out comparison of two sets of subjects' fits: how many subjects the DEC predicts 1 deg
    better for, and the median and range of its error less the independent channel's."""
    subjects = sorted(set(dec) & set(ic))
    d = np.array([dec[s]["heldout_error_1deg"] - ic[s]["heldout_error_1deg"] for s in subjects])
    return f"{int(np.sum(d < 0))} of {len(d)} (median {np.median(d):+.2f}, {d.min():+.2f} to {d.max():+.2f})"


def markdown_subjects(data: dict) -> str:
    """The page's comparison of the subjects' fits with no integral and with the integral free."""
    free = free_subjects(data["eyes"])
    sets = {"free": free, "held at 0": data["subjects"]}
    lines = [
        "| controller, `ki.0` | subjects | joint fit: median error 0.5 / 1 deg [SD] | "
        "held out: median error at 1 deg [SD] |",
        "|---|---|---|---|",
    ]
    for kind in human_fit.KINDS:
        for label, fits in sets.items():
            if kind not in fits:
                continue
            rows = list(fits[kind].values())
            e = np.median([r["error"] for r in rows], axis=0)
            held = np.median([r["heldout_error_1deg"] for r in rows])
            lines.append(f"| {LABELS[kind]}, {label} | {len(rows)} | {e[0]:.2f} / {e[1]:.2f} | {held:.2f} |")
    lines.append("")
    lines.append(
        "Held out, the DEC predicts 1 deg better than the independent channel for (its error less the"
    )
    lines.append("independent channel's [SD]):")
    lines.append("")
    for dec_label, ic_label in (
        ("free", "free"),
        ("free", "held at 0"),
        ("held at 0", "held at 0"),
    ):
        dec, ic = sets[dec_label].get("dec"), sets[ic_label].get("independent_channel")
        if dec and ic:
            lines.append(f"* the DEC {dec_label}, the independent channel {ic_label}: {_comparison(dec, ic)}")
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--eyes", choices=("closed", "open"), default="closed")
    parser.add_argument("--workers", type=int, default=2, help="processes (default 2)")
    parser.add_argument("--write", type=Path, metavar="FILE", help="record the fits (JSON)")
    parser.add_argument("--force", action="store_true", help="replace FILE")
    parser.add_argument("--markdown", type=Path, metavar="FILE", help="print the table of a record")
    parser.add_argument("--subjects", type=Path, nargs="+", metavar="LOG", help="record the subjects' fits")
    parser.add_argument(
        "--means-log", type=Path, metavar="LOG", help="write the means' fits with no integral as a refit log"
    )
    parser.add_argument("--markdown-subjects", type=Path, metavar="FILE", help="print the subjects' table")
    args = parser.parse_args(argv)
    if args.markdown is not None:
        print(markdown(json.loads(args.markdown.read_text())), end="")
        return 0
    if args.markdown_subjects is not None:
        print(markdown_subjects(json.loads(args.markdown_subjects.read_text())), end="")
        return 0
    if args.write is not None and args.write.exists() and not args.force:
        print(f"--write: {args.write} exists; pass --force to replace it", file=sys.stderr)
        return 2
    if args.means_log is not None:
        if args.means_log.exists() and not args.force:
            print(f"--means-log: {args.means_log} exists; pass --force to replace it", file=sys.stderr)
            return 2
        jobs = [(kind, what) for kind in human_fit.KINDS for what in ("joint", "heldout")]
        amplitudes = {"joint": population.AMPLITUDES_DEG, "heldout": (0.5,)}
        with ProcessPoolExecutor(args.workers) as pool:
            done = list(
                pool.map(fit_held, *zip(*[(args.eyes, kind, 0.0, amplitudes[what]) for kind, what in jobs]))
            )
        with args.means_log.open("wb") as log:
            for (kind, what), (f, _) in zip(jobs, done):
                pickle.dump((("mean", kind, what), f), log)
                print(f"mean {kind} {what}: cost {f.cost:.2f}, {f.stop}")
        return 0
    if args.subjects:
        data = {"eyes": args.eyes, "ki.0": 0.0, "subjects": subject_records(args.subjects)}
        if args.write is not None:
            args.write.write_text(json.dumps(data, indent=1) + "\n")
        print(markdown_subjects(data), end="")
        return 0
    jobs = [(kind, ki, amps) for kind in human_fit.KINDS for ki in CITED for amps in ((0.5, 1.0), (0.5,))]
    t0 = time.monotonic()
    with ProcessPoolExecutor(args.workers) as pool:
        done = list(pool.map(fit_held, *zip(*[(args.eyes, *job) for job in jobs])))
    fits = [
        record(joint, heldout, cpu_joint + cpu_heldout)
        for (joint, cpu_joint), (heldout, cpu_heldout) in zip(done[::2], done[1::2])
    ]
    data = {
        "eyes": args.eyes,
        "wall_s": time.monotonic() - t0,
        "free": {kind: free_mean(args.eyes, kind) for kind in human_fit.KINDS},
        "fits": fits,
    }
    if args.write is not None:
        args.write.write_text(json.dumps(data, indent=1) + "\n")
    print(markdown(data), end="")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
