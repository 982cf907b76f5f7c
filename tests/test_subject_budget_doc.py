"""``docs/human-data.md`` (*A larger budget for the subjects' searches*): its table's costs and held-out
comparison are those of the two per-subject files of the fits with the integral gain free, the refit's
(``docs/fits/population_eyes_closed_integral_free.csv``, 2 rounds a search) and the same 49 subjects
fitted with 10 rounds from the same means (``population_eyes_closed_subject_rounds10.csv``). The table is
``bench/subject_budget.py``'s, made from the runs' logs; this checks its figures against the files the
logs wrote, and the page's spread of the parameters under 10 rounds (``bench/population_tables.py``'s
rendering)."""

from __future__ import annotations

import csv
import re
from pathlib import Path

import numpy as np
from helpers import bench_script

ROOT = Path(__file__).resolve().parents[1]
FITS = ROOT / "docs" / "fits"
PAGE = (ROOT / "docs" / "human-data.md").read_text()
#: Bins times markers at one amplitude: a fit's cost is ``0.5 * 22 * error**2`` summed over its amplitudes.
BINS_MARKERS = 22


def _rows(path: Path) -> dict:
    with path.open(newline="") as f:
        return {(r["subject"], r["controller"]): r for r in csv.DictReader(f)}


def _cost(row: dict, what: str) -> float:
    if what == "joint":
        e = [float(row["fit_error_0.5deg"]), float(row["fit_error_1deg"])]
    else:
        e = [float(row["heldout_fit_error_0.5deg"])]
    return 0.5 * BINS_MARKERS * float(np.sum(np.square(e)))


def _cell(label: str) -> list[str]:
    """The table row's two value cells."""
    line = next(x for x in PAGE.splitlines() if x.startswith(f"| {label} |"))
    return [c.strip() for c in line.strip("|").split("|")[1:]]


def test_the_tables_costs_and_held_out_comparison_are_the_files():
    """Per controller and fit, the median cost and its quartiles under each budget, to the table's 3
    significant digits (half a unit of the last, relative 5e-3); the held-out comparison's count exactly
    and its median to 3 digits; the 49 subjects are the refit's."""
    base, more = (
        _rows(FITS / "population_eyes_closed_integral_free.csv"),
        _rows(FITS / "population_eyes_closed_subject_rounds10.csv"),
    )
    subjects = sorted({s for s, _ in more})
    assert len(subjects) == 49 and all((s, k) in base for s, k in more)
    for kind in ("dec", "independent_channel"):
        for what in ("joint", "heldout"):
            cells = _cell(f"{kind}, {what}: cost 0.5 sum z^2, median [IQR]")
            for rows, cell in zip((base, more), cells, strict=True):
                quoted = [float(v) for v in re.findall(r"[\d.]+(?:e-?\d+)?", cell)]
                computed = np.percentile([_cost(rows[(s, kind)], what) for s in subjects], [50, 25, 75])
                np.testing.assert_allclose(quoted, computed, rtol=5e-3)
    cells = _cell("held out: DEC error at 1 deg less the independent channel's [SD], median [IQR]")
    for rows, cell in zip((base, more), cells, strict=True):
        d = np.array(
            [
                float(rows[(s, "dec")]["heldout_error_1deg"])
                - float(rows[(s, "independent_channel")]["heldout_error_1deg"])
                for s in subjects
            ]
        )
        median = float(cell.split(" ")[0])
        better = int(re.search(r"DEC better for (\d+) of 49", cell).group(1))
        assert better == int(np.sum(d < 0))
        assert median == np.float64(float(f"{np.median(d):.3g}"))


def test_the_page_holds_the_spread_under_the_larger_budget():
    """The page's spread of each parameter over the 49 subjects under 10 rounds is
    ``bench/population_tables.py``'s rendering of the file, character for character (its free parameters
    those of the fits of the time, the integral gain among them)."""
    tables = bench_script("population_tables")
    with bench_script("integral_held").integral_free():
        assert tables.spreads(tables.read(FITS / "population_eyes_closed_subject_rounds10.csv")) in PAGE
