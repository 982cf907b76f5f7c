"""The converged mean fits of the 99 % rule and their intervals (``docs/human-data-history.md``, where they
moved when the fits came to hold the published share) are the files the command it shows wrote
(``bench/population_mean_intervals.py``, ``docs/fits/population_mean_intervals_<eyes>_<kind>.json``): each
start's cost, convergence and times, each parameter's fitted value, profile and bootstrap intervals, and
the verdict of the page's identification rule (restated here as :func:`_verdict`)."""

from __future__ import annotations

import json
import math
from pathlib import Path

import pytest
from helpers import QUOTED_REL, bench_script, numbers_in, quoted_section, table_row

ROOT = Path(__file__).resolve().parents[1]
PAGE = (ROOT / "docs" / "human-data-history.md").read_text()
FILES = sorted((ROOT / "docs" / "fits").glob("population_mean_intervals_*.json"))
REL = QUOTED_REL  # the page quotes 4 significant digits


def _section(path: Path) -> str:
    """The page's text about ``path``: from the paragraph naming it to the next bold heading or section."""
    return quoted_section(PAGE, f"docs/fits/{path.name}")


def _verdict(lo: float, hi: float, ends, bound: tuple, unconverged: int) -> str:
    """The page's rule: ``not quotable`` where an inner fit of the profile did not converge (the profile
    then measures the search); ``identified`` where the interval ends clear of the parameter's bounds (by
    the likelihood or the constraints) and its ends lie within a factor of 10; ``at its bound`` where an
    end is the bound and the interval covers less than a tenth of the parameter's range; else ``not
    identified`` (an empty interval, one ending at a bound over more of the range, or one spanning an
    order of magnitude or more)."""
    if unconverged:
        return "not quotable"
    if not (math.isfinite(lo) and math.isfinite(hi)):
        return "not identified"
    if "bound" in ends:
        return "at its bound" if hi - lo < 0.1 * (bound[1] - bound[0]) else "not identified"
    return "identified" if lo > 0 and hi / lo < 10.0 else "not identified"


@pytest.mark.skipif(not FILES, reason="no docs/fits/population_mean_intervals_*.json")
@pytest.mark.parametrize("path", FILES, ids=[p.stem for p in FILES])
def test_the_page_quotes_the_files(path):
    """Every start's row (cost, converged, evaluations, CPU, wall, load) and every parameter's row
    (fitted value, profile interval, the one scaled by the misfit and its ends, the inner fits converged,
    the bootstrap interval, the verdict) is the file's, to the page's 4 significant digits (:data:`REL`)."""
    rec = json.loads(path.read_text())
    section = _section(path)
    for i, st in enumerate(rec["starts"]):
        cells = table_row(section, f"start {i + 1}")
        # the page's decimals: the cost to 4 (0.00005), -2 log L to 1, times in whole seconds, the load to 1
        assert numbers_in(cells[1]) == pytest.approx([st["cost"]], abs=5e-5 + 1e-9), cells
        assert numbers_in(cells[2]) == pytest.approx([st["m2ll"]], abs=0.05 + 1e-9), cells
        assert cells[3] == ("yes" if st["converged"] else "no"), cells
        assert numbers_in(cells[4]) == [st["n_evaluations"]], cells
        assert numbers_in(" ".join(cells[5:7])) == pytest.approx([st["cpu_s"], st["wall_s"]], abs=0.5 + 1e-9)
        assert numbers_in(cells[7]) == pytest.approx([st["load_1min"]], abs=0.05 + 1e-9), cells
    prof, boot = rec.get("profile", {}), rec.get("bootstrap", {})
    bounds = bench_script("integral_held").FREE_WITH_INTEGRAL[rec["kind"]]  # the fits of that time's
    for name, value in rec["fit"]["values"].items():
        if name not in prof.get("scaled", {}) and name not in boot.get("ci95", {}):
            continue
        cells = table_row(section, f"`{name}`")
        assert numbers_in(cells[1]) == pytest.approx([value], rel=REL, abs=1e-12), cells
        if name in prof.get("scaled", {}):
            plain, scaled = prof["intervals"][name], prof["scaled"][name]
            for cell, iv in ((cells[2], plain), (cells[3], scaled)):
                lo, hi = iv["ci95"]
                if lo is None or not math.isfinite(lo):
                    assert "empty" in cell, cells
                else:
                    assert numbers_in(cell) == pytest.approx([lo, hi], rel=REL, abs=1e-12), cells
            assert cells[4] == "/".join(scaled["ends"]), cells
            run = prof["runs"][name]
            assert numbers_in(cells[5]) == [run["n_fits"] - run["n_unconverged"], run["n_fits"]], cells
            lo, hi = scaled["ci95"]
            lo, hi = (math.nan, math.nan) if lo is None else (lo, hi)
            assert cells[7] == _verdict(lo, hi, scaled["ends"], bounds[name], run["n_unconverged"]), cells
        if name in boot.get("ci95", {}):
            assert numbers_in(cells[6]) == pytest.approx(boot["ci95"][name], rel=REL, abs=1e-12), cells
        else:
            assert cells[6] == "-", cells  # no bootstrap in the file: the page quotes none


@pytest.mark.skipif(not FILES, reason="no docs/fits/population_mean_intervals_*.json")
@pytest.mark.parametrize("path", FILES, ids=[p.stem for p in FILES])
def test_the_files_intervals_hold_their_fit(path):
    """Each interval the file holds contains the fitted value (the profile's by construction: its points
    start there; the bootstrap's need not, but a bootstrap interval beside the fit by more than its own
    width would say the resampled fits stop elsewhere), and the page's -2 log L is 4 N times the cost
    (``analysis/profile.py``: the mean's error is the SD over sqrt(N))."""
    rec = json.loads(path.read_text())
    n = rec["n_subjects"]
    for st in rec["starts"]:
        assert st["m2ll"] == pytest.approx(4.0 * n * st["cost"], rel=1e-12)
    for name, iv in rec.get("profile", {}).get("scaled", {}).items():
        lo, hi = iv["ci95"]
        if lo is not None and math.isfinite(lo):
            assert lo <= rec["fit"]["values"][name] <= hi, (name, lo, hi)
    for name, (lo, hi) in rec.get("bootstrap", {}).get("ci95", {}).items():
        value = rec["fit"]["values"][name]
        assert lo - (hi - lo) <= value <= hi + (hi - lo) + 1e-12, (name, value, lo, hi)
