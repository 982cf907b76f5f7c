"""``docs/human-data.md`` (*What each subject demands*) and the README quote
``docs/fits/population_demands.csv``, the fits without the margin constraints that
``bench/population_demands.py`` wrote: the medians and interquartile ranges of their least margins and
errors, and how many subjects they match within one SD or meet the constraints with, per eyes condition
and controller."""

from __future__ import annotations

import csv
import re
from pathlib import Path

import numpy as np
import pytest
from helpers import numbers_in, quoted_section, table_row

from posturob_mj.analysis import human_fit

ROOT = Path(__file__).resolve().parents[1]
CSV = ROOT / "docs" / "fits" / "population_demands.csv"
SECTION = quoted_section((ROOT / "docs" / "human-data.md").read_text(), "docs/fits/population_demands.csv")
#: The table's columns: eyes condition and controller.
COLUMNS = [(e, k) for e in ("eyes_closed", "eyes_open") for k in ("dec", "independent_channel")]


def _rows(eyes: str, kind: str) -> list[dict]:
    with CSV.open() as fh:
        rows = [r for r in csv.DictReader(fh) if r["eyes"] == eyes and r["controller"] == kind]
    assert len(rows) == 49, (eyes, kind)
    return rows


def _values(rows, column) -> np.ndarray:
    return np.array([float(r[column]) for r in rows])


def _n_within(eyes: str, kind: str) -> int:
    rows = _rows(eyes, kind)
    e05, e1 = _values(rows, "relaxed_fit_error_0.5deg"), _values(rows, "relaxed_fit_error_1deg")
    return int(np.sum((e05 <= 1.0) & (e1 <= 1.0)))


def _quartiles(x) -> list[float]:
    q1, q2, q3 = np.percentile(x, [25, 50, 75])
    return [q2, q1, q3]


def test_the_columns_are_the_controllers():
    assert {k for _, k in COLUMNS} == set(human_fit.KINDS)


@pytest.mark.parametrize(
    "label, column, digits",
    [
        ("phase margin [deg]", "relaxed_phase_margin_deg", 1),
        ("lower gain margin", "relaxed_gain_margin_lower", 2),
    ],
)
def test_the_margins_are_the_file_s(label, column, digits):
    """Median [IQR] over the 49 subjects, to the digits written (half a unit of the last one)."""
    cells = table_row(SECTION, label)[1:]
    for cell, (eyes, kind) in zip(cells, COLUMNS, strict=True):
        want = _quartiles(_values(_rows(eyes, kind), column))
        assert numbers_in(cell) == pytest.approx(want, abs=0.5 * 10**-digits + 1e-12), (eyes, kind, cell)


def test_the_errors_and_the_counts_are_the_file_s():
    """The median errors at 0.5 and 1 deg (2 decimals, as written), the subjects matched within one SD at
    both amplitudes (RMS error at most 1) and those whose fit meets PM 30 deg and GM 2 both ways."""
    errors = table_row(SECTION, "error 0.5 / 1 deg [SD]")[1:]
    within = table_row(SECTION, "within 1 SD at both amplitudes (RMS error <= 1)")[1:]
    meets = table_row(SECTION, "meeting PM 30 deg, GM 2 both ways")[1:]
    for i, (eyes, kind) in enumerate(COLUMNS):
        rows = _rows(eyes, kind)
        e05, e1 = _values(rows, "relaxed_fit_error_0.5deg"), _values(rows, "relaxed_fit_error_1deg")
        assert numbers_in(errors[i]) == pytest.approx([np.median(e05), np.median(e1)], abs=0.005 + 1e-12)
        n_within = _n_within(eyes, kind)
        pm, up, lo = (
            _values(rows, f"relaxed_{c}")
            for c in ("phase_margin_deg", "gain_margin_upper", "gain_margin_lower")
        )
        n_meets = int(
            np.sum(
                (pm >= human_fit.MIN_PHASE_MARGIN_DEG)
                & (up >= human_fit.MIN_GAIN_MARGIN)
                & (lo <= 1 / human_fit.MIN_GAIN_MARGIN)
            )
        )
        assert numbers_in(within[i]) == [n_within, 49] and numbers_in(meets[i]) == [n_meets, 49], (eyes, kind)


def test_the_readme_s_counts_are_the_file_s():
    """``searched from ROBUST_START instead (...), the DEC matches A and B of 49``: eyes closed and open."""
    text = " ".join((ROOT / "README.md").read_text().split())
    m = re.search(
        r"searched from `ROBUST_START` instead \(.*?\), the DEC matches (\d+) and (\d+) of 49", text
    )
    assert m, "the README's sentence on population_demands.csv moved: update this test's pattern"
    assert [int(m.group(1)), int(m.group(2))] == [
        _n_within("eyes_closed", "dec"),
        _n_within("eyes_open", "dec"),
    ]
