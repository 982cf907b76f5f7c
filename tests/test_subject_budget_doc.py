"""``docs/human-data.md`` (*A larger budget for the subjects' searches*): its tables' costs and held-out
comparisons are those of the per-subject files, the refit's (2 rounds a search) and the same subjects
fitted with 10 rounds from the same means, all 49 each: of the fits with the integral gain free
(``docs/fits/population_eyes_closed_integral_free.csv``, ``population_eyes_closed_subject_rounds10.csv``)
and of the fits with none (``population_eyes_closed.csv``,
``population_eyes_closed_no_integral_subject_rounds10.csv``). The table is ``bench/subject_budget.py``'s,
made from the runs' logs; this checks its figures against the files the logs wrote, and the page's
spread of the parameters under 10 rounds (``bench/population_tables.py``'s rendering)."""

from __future__ import annotations

import csv
import re
from pathlib import Path

import numpy as np
import pytest
from helpers import bench_script, numbers_in, quoted_section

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


def _cell(section: str, label: str) -> list[str]:
    """The two value cells of ``section``'s table row ``label``."""
    line = next(x for x in section.splitlines() if x.startswith(f"| {label} |"))
    return [c.strip() for c in line.strip("|").split("|")[1:]]


#: The page's two tables (the paragraph that opens each), the files of their two budgets, and how many
#: subjects each compares: the refit with the integral gain free and the refit with none, all 49 each.
TABLES = {
    "integral free": (
        "**A larger budget for the subjects' searches.**",
        "population_eyes_closed_integral_free.csv",
        "population_eyes_closed_subject_rounds10.csv",
        49,
    ),
    "no integral": (
        "**The larger budget on the fits with no integral",
        "population_eyes_closed.csv",
        "population_eyes_closed_no_integral_subject_rounds10.csv",
        49,
    ),
}


@pytest.mark.parametrize("table", sorted(TABLES))
def test_the_tables_costs_and_held_out_comparison_are_the_files(table):
    """Per controller and fit, the median cost and its quartiles under each budget, to the table's 3
    significant digits (half a unit of the last, relative 5e-3); the held-out comparison's count exactly
    and its median to 3 digits; the subjects compared are the larger budget's file's, all in the refit's."""
    opening, base_file, more_file, n = TABLES[table]
    section = quoted_section(PAGE, opening)
    base, more = _rows(FITS / base_file), _rows(FITS / more_file)
    subjects = sorted({s for s, _ in more})
    assert len(subjects) == n and all((s, k) in base for s, k in more)
    assert numbers_in(_cell(section, "subjects compared")[0]) == [n]
    for kind in ("dec", "independent_channel"):
        for what in ("joint", "heldout"):
            cells = _cell(section, f"{kind}, {what}: cost 0.5 sum z^2, median [IQR]")
            for rows, cell in zip((base, more), cells, strict=True):
                quoted = [float(v) for v in re.findall(r"[\d.]+(?:e-?\d+)?", cell)]
                computed = np.percentile([_cost(rows[(s, kind)], what) for s in subjects], [50, 25, 75])
                np.testing.assert_allclose(quoted, computed, rtol=5e-3)
    cells = _cell(section, "held out: DEC error at 1 deg less the independent channel's [SD], median [IQR]")
    for rows, cell in zip((base, more), cells, strict=True):
        d = np.array(
            [
                float(rows[(s, "dec")]["heldout_error_1deg"])
                - float(rows[(s, "independent_channel")]["heldout_error_1deg"])
                for s in subjects
            ]
        )
        median = float(cell.split(" ")[0])
        better = int(re.search(rf"DEC better for (\d+) of {n}", cell).group(1))
        assert better == int(np.sum(d < 0))
        assert median == np.float64(float(f"{np.median(d):.3g}"))


def test_the_page_holds_the_spread_under_the_larger_budget():
    """The page's spread of each parameter over the 49 subjects under 10 rounds is
    ``bench/population_tables.py``'s rendering of each file, character for character (the fits with the
    integral gain free with their free parameters of the time, the integral gain among them)."""
    tables = bench_script("population_tables")
    with bench_script("integral_held").integral_free():
        assert tables.spreads(tables.read(FITS / "population_eyes_closed_subject_rounds10.csv")) in PAGE
    no_integral = FITS / "population_eyes_closed_no_integral_subject_rounds10.csv"
    assert tables.spreads(tables.read(no_integral)) in PAGE
