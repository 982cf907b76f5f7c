"""A refit's log (``bench/population_refit.py``, one controller or both) against a shipped per-subject file
(``docs/fits/population_eyes_<eyes>.csv``): what the same tasks on other code change.

Per controller in the log it prints the mean's joint fit (cost ``0.5 sum z^2``, errors, how its search
stopped) and the held-out mean's error at 1 deg, then over the subjects both hold: the change of each
joint fit's cost (``human_fit.search_cost`` of the file's errors against the log's fit), how many moved
down and up by more than ``human_fit.CONVERGED_COST`` and how the searches that moved up stopped; each
parameter's change as a share of its bound (``human_fit.FREE``); the change of the held-out error at
1 deg; and the held-out comparison (the DEC predicting 1 deg better than the independent channel),
taking the file's fit of a controller the log does not hold.

Run: ``.venv/bin/python bench/refit_against_file.py EYES LOG.pkl [--file CSV]``.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from population_refit import read_log  # noqa: E402
from population_tables import joint_cost  # noqa: E402
from population_tables import read as read_population_csv  # noqa: E402

from posturob_mj.analysis import human_fit  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]


def compare(log: dict, rows: dict, kind: str) -> list[str]:
    """The lines of one controller's comparison (module docstring)."""
    m, mh = log[("mean", kind, "joint")], log[("mean", kind, "heldout")]
    lines = [
        f"{kind}: mean cost {m.cost:.4f}, errors {m.error[0]:.3f} / {m.error[1]:.3f} SD, {m.stop}; "
        f"held-out mean at 1 deg {mh.error[1]:.3f} SD"
    ]
    subjects = [s for s in rows[kind] if (s, kind, "joint") in log and (s, kind, "heldout") in log]
    d_cost = np.array([log[(s, kind, "joint")].cost - joint_cost(rows[kind][s]) for s in subjects])
    up = [s for s, d in zip(subjects, d_cost) if d > human_fit.CONVERGED_COST]
    down = int(np.sum(d_cost < -human_fit.CONVERGED_COST))
    up_stops = sorted({log[(s, kind, "joint")].stop for s in up})
    lines.append(
        f"  {len(subjects)} subjects: joint cost change median {np.median(d_cost):+.3f}, "
        f"{d_cost.min():+.3f} to {d_cost.max():+.3f}; lower for {down}, higher for {len(up)} "
        f"(their searches: {', '.join(up_stops) or '-'})"
    )
    steps = []
    for name, (lo, hi) in human_fit.FREE[kind].items():
        x = [
            abs(log[(s, kind, "joint")].values[name] - float(rows[kind][s][name])) / (hi - lo)
            for s in subjects
        ]
        steps.append(f"`{name}` {np.median(x):.2g} / {np.max(x):.2g}")
    lines.append("  each parameter's change, share of its bound, median / max: " + ", ".join(steps))
    d_ho = [log[(s, kind, "heldout")].error[1] - float(rows[kind][s]["heldout_error_1deg"]) for s in subjects]
    lines.append(f"  held-out error at 1 deg, change: {min(d_ho):+.4f} to {max(d_ho):+.4f} SD")
    return lines


def heldout_counts(log: dict, rows: dict) -> tuple[int, int, int]:
    """How many subjects the DEC predicts 1 deg better for, in the file and with the log's fits (each
    controller's from the log where it holds it, else the file's), and of how many."""

    def err(kind, s, refit):
        if refit and (s, kind, "heldout") in log:
            return log[(s, kind, "heldout")].error[1]
        return float(rows[kind][s]["heldout_error_1deg"])

    subjects = [s for s in rows["dec"] if s in rows["independent_channel"]]
    n_file, n_refit = (
        sum(err("dec", s, r) < err("independent_channel", s, r) for s in subjects) for r in (False, True)
    )
    return n_file, n_refit, len(subjects)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("eyes", choices=("closed", "open"))
    ap.add_argument("log", type=Path)
    ap.add_argument("--file", type=Path, help="the per-subject file (default the shipped one of EYES)")
    args = ap.parse_args()
    path = args.file or ROOT / "docs" / "fits" / f"population_eyes_{args.eyes}.csv"
    try:
        log, rows = read_log(args.log), read_population_csv(path)
    except (OSError, ValueError, EOFError) as err:
        print(f"{type(err).__name__}: {err}", file=sys.stderr)
        return 2
    kinds = [k for k in human_fit.KINDS if ("mean", k, "joint") in log and k in rows]
    if not kinds:
        print(f"{args.log}: no controller's mean fit that {path.name} also holds", file=sys.stderr)
        return 2
    for kind in kinds:
        print("\n".join(compare(log, rows, kind)))
    n_file, n_refit, n = heldout_counts(log, rows)
    print(f"DEC better at 1 deg held out: file {n_file} of {n}, refit {n_refit} of {n}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
