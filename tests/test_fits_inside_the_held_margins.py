"""The shipped population fits (``docs/fits/population_eyes_<eyes>.csv`` and the means'
``population_means_published_share.json``) lie inside the held margin constraints: every fit by the fit's
own refined grid margins, and the means and some fits of each file by the exact ones
(:func:`posturob_mj.control.stability.analyze`), where the grid before its refinement passed eyes-closed
DEC fits that lie outside (``docs/human-data-history.md``, *The eyes-closed fits of the grid before its
refinement*)."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import pytest

from posturob_mj.analysis import human_fit, margin_bounds
from posturob_mj.analysis.loop_response import Evaluator
from posturob_mj.control import stability

ROOT = Path(__file__).resolve().parents[1]
FITS = ROOT / "docs" / "fits"
MEANS = FITS / "population_means_published_share.json"
#: The held share of every bound (``human_fit.held_share``; ``tests/test_margin_bounds.py`` pins it).
SHARE = margin_bounds.published_share()


def _constrained(kind: str, values: dict):
    (ctrl,) = human_fit.margin_controllers(kind, values)
    return ctrl


def _share(m) -> float:
    return margin_bounds.worst_ratio(m.phase_margin_deg, m.gain_margin_lower, m.gain_margin_upper)


def _values(row: dict) -> dict:
    return {n: float(row[n]) for n in human_fit.FREE[row["controller"]]}


@pytest.mark.slow  # 98 grid margins and 11 exact ones per eyes condition (a few s of CPU)
@pytest.mark.parametrize("eyes", ["closed", "open"])
def test_the_shipped_fits_lie_inside_the_held_constraints_by_the_exact_margins(eyes):
    """Every joint fit of the file meets the held share of every bound by the fit's refined grid margins,
    and the means and nine fits (every eleventh row, both controllers) by the exact ones: the file's
    parameters are the fits' to every digit (rounded to 6, 2 of the 49 eyes-closed DEC fits fall 0.005
    outside, docs/human-data.md). The held share is met with no tolerance: the fits aim at 73.8 % of each
    bound where 73.6 % is held, and the grid margins agree with the exact ones to 1e-5."""
    ev = Evaluator()
    with (FITS / f"population_eyes_{eyes}.csv").open(newline="") as f:
        rows = list(csv.DictReader(f))
    assert len(rows) == 98
    for row in rows:
        margins = ev.margins(ev.form(_constrained(row["controller"], _values(row))))
        assert _share(margins) >= SHARE, row["subject"]
    for kind, rec in json.loads(MEANS.read_text())[f"eyes_{eyes}"].items():
        assert _share(stability.analyze(_constrained(kind, rec["values"]))) >= SHARE, kind
    for row in rows[::11]:
        exact = stability.analyze(_constrained(row["controller"], _values(row)))
        assert _share(exact) >= SHARE, row["subject"]
