"""The tables of ``docs/human-data.md``'s population results, rendered from the per-subject files the
population fit wrote (``population.csv`` of ``bench/population_refit.py ... --write DIR``, copied to
``docs/fits/population_eyes_<eyes>.csv``): the median [interquartile range] of every fitted parameter and
result per controller, the held-out comparison, each parameter's spread over the subjects, and the
spread of each parameter across subjects with and without the margin constraints
(``bench/population_spread.py``'s file). ``tests/test_readme_figures.py`` checks that the page holds these
renderings of the shipped files.

Run: ``.venv/bin/python bench/population_tables.py`` (prints the Markdown); ``... population_tables.py
CSV ...`` renders the parameter table and the held-out comparison of other per-subject files.
"""

from __future__ import annotations

import csv
import math
import sys
from pathlib import Path

import numpy as np

from posturob_mj.analysis import human_fit, population
from posturob_mj.experiments import curve_fit

ROOT = Path(__file__).resolve().parents[1]
FITS = ROOT / "docs" / "fits"
KINDS = ("dec", "independent_channel")
HEADER = "| | DEC | independent channel |\n|---|---|---|\n"
#: The rows of the parameter table: (label, column, scale); the tilt threshold in deg/s.
ROWS = (
    ("gravity model share `gravity_compensation` (DEC: `.0`, the ankle's)", "gravity", 1.0),
    ("`kp.0` [N m/rad]", "kp.0", 1.0),
    ("`kd.0` [N m s/rad]", "kd.0", 1.0),
    ("`ki.0` [N m/(rad s)]", "ki.0", 1.0),
    ("`kp.1` [N m/rad]", "kp.1", 1.0),
    ("`kd.1` [N m s/rad]", "kd.1", 1.0),
    ("tilt threshold [deg/s]", "tilt_threshold_rad_s", 180.0 / math.pi),
    ("`w_vest`", "w_vest", 1.0),
    ("phase margin [deg]", "phase_margin_deg", 1.0),
    ("gain margin, lower", "gain_margin_lower", 1.0),
    ("gain margin, upper", "gain_margin_upper", 1.0),
    ("delay margin [ms]", "delay_margin_s", 1e3),
    ("fit error 0.5 deg [SD]", "fit_error_0.5deg", 1.0),
    ("fit error 1 deg [SD]", "fit_error_1deg", 1.0),
    ("bins up to 1 Hz within 1 SD, 0.5 deg [%]", "within_sd_0.5deg", 100.0),
    ("bins up to 1 Hz within 1 SD, 1 deg [%]", "within_sd_1deg", 100.0),
    ("held out: fit error 0.5 deg [SD]", "heldout_fit_error_0.5deg", 1.0),
    ("held out: error at 1 deg [SD]", "heldout_error_1deg", 1.0),
    ("held out: bins within 1 SD at 1 deg [%]", "heldout_within_sd_1deg", 100.0),
)


def read(path: Path) -> dict[str, dict[str, dict]]:
    """controller -> subject -> row of a population.csv."""
    out: dict[str, dict[str, dict]] = {}
    with Path(path).open() as fh:
        for r in csv.DictReader(fh):
            out.setdefault(r["controller"], {})[r["subject"]] = r
    return out


def joint_cost(row: dict) -> float:
    """The cost ``0.5 sum z^2`` of a population.csv row's joint fit (``human_fit.search_cost`` of its fit
    errors at both amplitudes)."""
    return human_fit.search_cost([float(row[f"fit_error_{a:g}deg"]) for a in population.AMPLITUDES_DEG])


def _column(column: str, kind: str) -> str:
    if column == "gravity":
        return "gravity_compensation.0" if kind == "dec" else "gravity_compensation"
    return column


def _values(rows: dict, column: str, kind: str) -> np.ndarray:
    column = _column(column, kind)
    return np.array([float(r[column]) for r in rows.values()])


def _cell(rows: dict, column: str, kind: str, scale: float) -> str:
    """A parameter's median [IQR] over ``rows``, or ``V (fixed)`` where the fit fixes it (the file then has
    no column of it: ``population_fit.COLUMNS`` holds the free parameters), V the fixed value."""
    name, fixed = _column(column, kind), human_fit.fixed(kind)
    if name not in next(iter(rows.values())) and name.partition(".")[0] in fixed:
        return f"{_g(scale * curve_fit._element(fixed, name))} (fixed)"
    return quartiles(scale * _values(rows, column, kind))


def _g(v: float) -> str:
    return f"{v:.3g}"


def quartiles(v: np.ndarray) -> str:
    """``median [q1, q3]`` to 3 significant digits, ``-`` where the column is empty."""
    v = v[np.isfinite(v)]
    if not v.size:
        return "-"
    q1, med, q3 = np.percentile(v, [25, 50, 75])
    return f"{_g(med)} [{_g(q1)}, {_g(q3)}]"


def parameter_table(rows: dict) -> str:
    """The median [IQR] over the subjects of every fitted parameter and result, both controllers."""
    lines = [HEADER]
    for label, column, scale in ROWS:
        cells = [_cell(rows[k], column, k, scale) for k in KINDS]
        lines.append(f"| {label} | {' | '.join(cells)} |\n")
    conv = []
    for k in KINDS:
        n = len(rows[k])
        j = sum(r["converged"] == "True" for r in rows[k].values())
        h = sum(r["heldout_converged"] == "True" for r in rows[k].values())
        conv.append(f"{j} / {h} of {n}")
    lines.append(f"| search converged, joint / held out | {' | '.join(conv)} |\n")
    feas = [f"{sum(r['feasible'] == 'True' for r in rows[k].values())} of {len(rows[k])}" for k in KINDS]
    lines.append(f"| meets the stated constraints (PM 30 deg, GM 2 both ways) | {' | '.join(feas)} |\n")
    return "".join(lines)


def held_out(rows: dict) -> str:
    """The held-out comparison: the share of subjects whose 1 deg FRF the DEC, fitted to 0.5 deg alone,
    predicts better than the independent channel, and the difference of their errors."""
    subjects = [s for s in rows["dec"] if s in rows["independent_channel"]]
    d = np.array(
        [
            float(rows["dec"][s]["heldout_error_1deg"])
            - float(rows["independent_channel"][s]["heldout_error_1deg"])
            for s in subjects
        ]
    )
    q1, med, q3 = np.percentile(d, [25, 50, 75])
    return (
        f"the DEC predicts the 1 deg FRF better than the independent channel for **{int(np.sum(d < 0))} of "
        f"{d.size} subjects**; the DEC's held-out error at 1 deg minus the independent channel's: median "
        f"{med:+.2f} SD [IQR {q1:+.2f}, {q3:+.2f}], range {d.min():+.2f} to {d.max():+.2f}"
    )


def _box_share(v: np.ndarray, name: str) -> float:
    """The IQR of ``v`` as a share of the parameter's range in the fit (:data:`human_fit.FREE`)."""
    lo, hi = next(b for k in KINDS for n, b in human_fit.FREE[k].items() if n == name)
    q1, q3 = np.percentile(v[np.isfinite(v)], [25, 75])
    return float((q3 - q1) / (hi - lo))


def spread_table(rows: dict, free_rows: dict) -> str:
    """Each free parameter's spread across the subjects of ``free_rows`` (fits without the margin
    constraints) with the constraints (``rows``, the same subjects) and without: the IQR as a share of
    the parameter's range in the fit, and the ratio of the two."""
    lines = [
        "| controller, parameter | IQR held (share of the range) | IQR without the constraints | ratio |\n"
    ]
    lines.append("|---|---|---|---|\n")
    for k in KINDS:
        subjects = [s for s in free_rows[k] if s in rows[k]]
        for name in human_fit.FREE[k]:
            held = _box_share(np.array([float(rows[k][s][name]) for s in subjects]), name)
            free = _box_share(np.array([float(free_rows[k][s][name]) for s in subjects]), name)
            ratio = f"{held / free:.3g}" if free > 0 else "-"
            lines.append(f"| {k}, `{name}` | {held:.3g} | {free:.3g} | {ratio} |\n")
    return "".join(lines)


def spreads(rows: dict) -> str:
    """Each free parameter's IQR over all the subjects of ``rows`` as a share of its range in the fit
    (:data:`human_fit.FREE`), per controller, in the order of ``FREE``."""
    parts = []
    for k in KINDS:
        shares = ", ".join(
            f"`{n}` {_box_share(np.array([float(r[n]) for r in rows[k].values()]), n):.2g}"
            for n in human_fit.FREE[k]
        )
        parts.append(f"{k}: {shares}")
    n = len(next(iter(rows.values())))
    return f"each parameter's IQR over the {n} subjects as a share of its range, " + "; ".join(parts)


def spread_errors(rows: dict, free_rows: dict) -> str:
    """The median fit errors of the subjects of ``free_rows`` with and without the constraints."""
    parts = []
    for k in KINDS:
        subjects = [s for s in free_rows[k] if s in rows[k]]
        med = {
            w: [np.median([float(src[k][s][f"fit_error_{a}"]) for s in subjects]) for a in ("0.5deg", "1deg")]
            for w, src in (("held", rows), ("free", free_rows))
        }
        parts.append(
            f"{k}: {med['held'][0]:.2f} / {med['held'][1]:.2f} SD held, "
            f"{med['free'][0]:.2f} / {med['free'][1]:.2f} without the constraints"
        )
    return f"median fit error at 0.5 / 1 deg over these {len(subjects)} subjects, " + "; ".join(parts)


def main(argv=None) -> None:
    files = sys.argv[1:] if argv is None else argv
    missing = [f for f in files if not Path(f).is_file()]
    if missing:
        print(f"CSV: no such file: {', '.join(missing)}", file=sys.stderr)
        sys.exit(2)
    for path in files:
        rows = read(Path(path))
        print(f"{path}\n\n{parameter_table(rows)}\n{held_out(rows)}\n\n{spreads(rows)}\n")
    if files:
        return
    for eyes in ("closed", "open"):
        rows = read(FITS / f"population_eyes_{eyes}.csv")
        print(f"Eyes {eyes}\n\n{parameter_table(rows)}\n{held_out(rows)}\n\n{spreads(rows)}\n")
        spread = FITS / f"population_spread_eyes_{eyes}.csv"
        if spread.exists():
            free = read(spread)
            print(f"{spread_table(rows, free)}\n{spread_errors(rows, free)}\n")


if __name__ == "__main__":
    main()
