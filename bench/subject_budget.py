"""What a larger search budget changes in the subjects' fits: two logs of ``bench/population_refit.py``
whose subjects started from the same means' fits, one with the fit's default rounds and one with more
(``--subject-rounds``), compared subject by subject on the subjects both hold.

For each controller and fit (joint: both amplitudes; held out: 0.5 deg alone) it prints how the searches
stopped, the cost ``0.5 sum z^2`` of each (``SubjectFit.cost``, from the RMS errors in SD,
``human_fit.fit_subject``), how far the larger budget's fit lies from the default's (the largest change of
a parameter as a share of its bound, ``human_fit.FREE``) and from the mean's fit both started from, and
the held-out comparison (the DEC's error at 1 deg less the independent channel's) under each budget.

Run: ``.venv/bin/python bench/subject_budget.py --base LOG.pkl --more MORE.pkl [--markdown]``.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from population_refit import read_log  # noqa: E402

from posturob_mj.analysis import human_fit  # noqa: E402


def step(a: human_fit.SubjectFit, b: human_fit.SubjectFit) -> float:
    """The largest change of a free parameter from ``a`` to ``b``, as a share of its bound."""
    bounds = human_fit.FREE[a.kind]
    return max(abs(b.values[n] - a.values[n]) / (bounds[n][1] - bounds[n][0]) for n in a.values)


def _stops(fits: list) -> str:
    """How many of ``fits`` stopped each way (:data:`human_fit.STOPS`)."""
    stops = [f.stop for f in fits]
    return ", ".join(f"{s} {stops.count(s)}" for s in human_fit.STOPS if s in stops)


def _quartiles(x) -> str:
    q = np.percentile(x, [50, 25, 75])
    return f"{q[0]:.3g} [{q[1]:.3g}, {q[2]:.3g}]"


def compare(base: dict, more: dict) -> list[tuple[str, str, str]]:
    """Rows ``(what, default budget, larger budget)`` for the subjects both logs hold."""
    subjects = sorted({k[0] for k in more if k[0] != "mean"} & {k[0] for k in base if k[0] != "mean"})
    rows = [("subjects compared", str(len(subjects)), "")]
    for kind in human_fit.KINDS:
        for what in ("joint", "heldout"):
            pairs = [(base[(s, kind, what)], more[(s, kind, what)]) for s in subjects]
            start = base[("mean", kind, what)]
            label = f"{kind}, {what}"
            rows.append(
                (f"{label}: how the searches stopped", *(_stops([p[i] for p in pairs]) for i in (0, 1)))
            )
            gain = [a.cost - b.cost for a, b in pairs]
            rows.append(
                (
                    f"{label}: cost 0.5 sum z^2, median [IQR]",
                    _quartiles([a.cost for a, _ in pairs]),
                    _quartiles([b.cost for _, b in pairs]),
                )
            )
            rows.append(
                (
                    f"{label}: cost gained by the larger budget, median [IQR], max; lower for",
                    "",
                    f"{_quartiles(gain)}, {max(gain):.3g}; {sum(g > 1e-6 for g in gain)} of {len(gain)}",
                )
            )
            moved = [[step(start, p[i]) for p in pairs] for i in (0, 1)]
            rows.append(
                (
                    f"{label}: step from the mean's fit (share of a bound), median, max",
                    *(f"{np.median(m):.3g}, {max(m):.3g}" for m in moved),
                )
            )
    cells = []
    for log in (base, more):
        d = np.array(
            [
                log[(s, "dec", "heldout")].error[1] - log[(s, "independent_channel", "heldout")].error[1]
                for s in subjects
            ]
        )
        cells.append(f"{_quartiles(d)}; DEC better for {int(np.sum(d < 0))} of {len(d)}")
    rows.append(("held out: DEC error at 1 deg less the independent channel's [SD], median [IQR]", *cells))
    return rows


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--base", required=True, help="the log with the default budget")
    ap.add_argument("--more", required=True, help="the log with more rounds, from the same means")
    ap.add_argument("--markdown", action="store_true")
    args = ap.parse_args()
    rows = compare(read_log(args.base), read_log(args.more))
    if args.markdown:
        print("| | default budget | larger budget |\n|---|---|---|")
        for r in rows:
            print("| " + " | ".join(r) + " |")
    else:
        for r in rows:
            print(f"{r[0]:<78} {r[1]:<32} {r[2]}")


if __name__ == "__main__":
    main()
