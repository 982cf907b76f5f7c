"""The README's figures of ``posturob-mj fit`` come from the commands it shows: the default fit's row of the
controllers' table (a run of ``posturob-mj fit``, slow) and the population paragraph's medians and held-out
differences (the per-subject files ``docs/human-data.md`` says the README's command wrote)."""

from __future__ import annotations

import csv
import json
import re
from pathlib import Path

import numpy as np
import pytest
from helpers import bench_script

from posturob_mj.cli import main

ROOT = Path(__file__).resolve().parents[1]
README = (ROOT / "README.md").read_text()
FITS = ROOT / "docs" / "fits"


def _rows(eyes: str) -> dict[str, dict[str, dict]]:
    """controller -> subject -> row of ``docs/fits/population_eyes_<eyes>.csv``."""
    out: dict[str, dict[str, dict]] = {}
    for r in csv.DictReader((FITS / f"population_eyes_{eyes}.csv").open()):
        out.setdefault(r["controller"], {})[r["subject"]] = r
    return out


def _median(rows: dict, column: str) -> float:
    return float(np.median([float(r[column]) for r in rows.values()]))


def _paragraph() -> str:
    """The README's population paragraph (``posturob-mj fit np_gain_phase.csv --subjects all``)."""
    start = README.index("Fitted instead to the lab's normal population")
    return " ".join(README[start : README.index("\n\n", start)].split())


def test_the_population_medians_are_the_per_subject_files():
    """``median RMS error, eyes closed, of the independent channel A / B SD at 0.5 / 1 deg, of the DEC C / D;
    eyes open E / F and G / H``: each the median over the subjects of the files' ``fit_error_*`` columns,
    to the README's 2 decimals (0.005), and the subjects counted as the README counts them."""
    text = _paragraph()
    m = re.search(
        r"of the independent channel ([\d.]+) / ([\d.]+) SD at 0\.5 / 1 deg, of the DEC ([\d.]+) / ([\d.]+); "
        r"eyes open ([\d.]+) / ([\d.]+) and ([\d.]+) / ([\d.]+)",
        text,
    )
    assert m, "the README's population medians moved: update this test's pattern"
    counts = re.search(r"(\d+) of 49 subjects eyes closed and (\d+) of 49 eyes open", text)
    assert counts, "the README's subject counts moved: update this test's pattern"
    quoted = [float(v) for v in m.groups()]
    computed = []
    for eyes, n in zip(("closed", "open"), counts.groups(), strict=True):
        rows = _rows(eyes)
        for kind in ("independent_channel", "dec"):
            assert len(rows[kind]) == int(n), (eyes, kind)
            computed += [_median(rows[kind], "fit_error_0.5deg"), _median(rows[kind], "fit_error_1deg")]
    assert quoted == pytest.approx(computed, abs=0.005 + 1e-9)


def test_the_held_out_comparison_is_the_per_subject_files():
    """``the DEC predicts 1 deg better than the linear controller for A of N subjects eyes closed and B of M
    eyes open (by C to D SD eyes closed, E to F eyes open)``: the counts of subjects whose held-out 1 deg
    error is the DEC's smaller, and the range over the subjects of the DEC's error less the independent
    channel's, to 2 decimals."""
    text = _paragraph()
    m = re.search(
        r"the DEC predicts 1 deg better than the independent channel for (\d+) of (\d+) subjects eyes closed "
        r"and (\d+) of (\d+) eyes open \(by (-?[\d.]+) to (-?[\d.]+) SD eyes closed, (-?[\d.]+) to "
        r"(-?[\d.]+) eyes open\)",
        text,
    )
    assert m, "the README's held-out comparison moved: update this test's pattern"
    g = m.groups()
    quoted_counts, quoted_ranges = [int(v) for v in g[:4]], [float(v) for v in g[4:]]
    counts, ranges = [], []
    for eyes in ("closed", "open"):
        rows = _rows(eyes)
        d = np.array(
            [
                float(rows["dec"][s]["heldout_error_1deg"])
                - float(rows["independent_channel"][s]["heldout_error_1deg"])
                for s in rows["dec"]
            ]
        )
        counts += [int(np.sum(d < 0)), d.size]
        ranges += [float(d.min()), float(d.max())]
    assert quoted_counts == counts
    assert quoted_ranges == pytest.approx(ranges, abs=0.005 + 1e-9)


@pytest.mark.parametrize("eyes", ["closed", "open"])
def test_the_population_pages_tables_are_rendered_from_the_per_subject_files(eyes):
    """``docs/human-data.md`` holds ``bench/population_tables.py``'s rendering of the shipped per-subject
    file of each eyes condition (median [IQR] of every fitted parameter and result, both controllers; the
    held-out comparison; each parameter's spread over the subjects), and for eyes closed the spread of
    each parameter with and without the margin constraints (``docs/fits/population_spread_eyes_closed.csv``):
    every figure from the files, exactly."""
    tables = bench_script("population_tables")
    page = (ROOT / "docs" / "human-data.md").read_text()
    rows = tables.read(FITS / f"population_eyes_{eyes}.csv")
    assert tables.parameter_table(rows) in page
    assert tables.held_out(rows) in page
    assert tables.spreads(rows) in page
    spread = FITS / f"population_spread_eyes_{eyes}.csv"
    if eyes == "closed":
        assert spread.exists(), spread
    if spread.exists():
        free = tables.read(spread)
        assert tables.spread_table(rows, free) in page
        assert tables.spread_errors(rows, free) in page


@pytest.mark.slow
def test_the_default_fits_row_is_what_posturob_mj_fit_gives(tmp_path):
    """The controllers' table's row of ``posturob-mj fit`` (the reference, the DEC, confirmed in MuJoCo):
    the share at which it held the margins, the simulated and predicted scores, the phase, gain and delay
    margins, each to the README's printed digits (half a unit of the last)."""
    row = next(
        line
        for line in README.splitlines()
        if line.startswith("| DEC fitted to the reference (`posturob-mj fit`:")
    )
    m = re.search(
        r"margins held at (\d+) % of 30 deg and 2.*?\| ([\d.]+) \(predicted ([\d.]+); "
        r"phase margin (\d+) deg, gain margins ([\d.]+)-([\d.]+), delay margin (\d+) ms",
        row,
    )
    assert m, row
    held, simulated, predicted, pm, gm_lo, gm_up, dm = (float(v) for v in m.groups())
    out = tmp_path / "fit"
    assert main(["fit", "--out", str(out)]) == 0
    report = json.loads((out / "fit.json").read_text())
    margins = report["margins"]
    assert 100 * report["constraints"]["held"] == pytest.approx(held, abs=0.5)
    assert report["simulated_score"] == pytest.approx(simulated, abs=0.005)
    assert report["predicted_score"] == pytest.approx(predicted, abs=0.005)
    assert margins["phase_margin_deg"] == pytest.approx(pm, abs=0.5)
    assert margins["gain_margin_lower"] == pytest.approx(gm_lo, abs=0.005)
    assert margins["gain_margin_upper"] == pytest.approx(gm_up, abs=0.005)
    assert 1e3 * margins["delay_margin_s"] == pytest.approx(dm, abs=0.5)


def test_the_fits_without_the_constraints_are_the_per_subject_files():
    """``from the mean's held fit, the per-subject files' relaxed_* columns, the DEC matches A of 49 eyes
    closed (B of 49 eyes open) within one SD, at a median phase margin of C deg and an upper gain margin of
    D``: the counts of DEC rows whose ``relaxed_fit_error_*`` are both at most 1, exactly, and the eyes-closed
    medians of ``relaxed_phase_margin_deg`` and ``relaxed_gain_margin_upper`` to the README's digits (half a
    unit of the last)."""
    text = " ".join(README.split())
    m = re.search(
        r"the DEC matches (\d+) of 49 eyes closed \((\d+) of 49 eyes open\) within one SD, at a median phase "
        r"margin of (\d+\.\d+) deg and an upper gain margin of (\d+\.\d+)",
        text,
    )
    assert m, "the README's sentence on the fits without the constraints moved: update this test's pattern"
    counts = []
    for eyes in ("closed", "open"):
        dec = _rows(eyes)["dec"].values()
        counts.append(
            sum(
                float(r["relaxed_fit_error_0.5deg"]) <= 1.0 and float(r["relaxed_fit_error_1deg"]) <= 1.0
                for r in dec
            )
        )
    assert [int(m.group(1)), int(m.group(2))] == counts
    closed = _rows("closed")["dec"]
    assert float(m.group(3)) == pytest.approx(_median(closed, "relaxed_phase_margin_deg"), abs=0.05 + 1e-9)
    assert float(m.group(4)) == pytest.approx(_median(closed, "relaxed_gain_margin_upper"), abs=0.005 + 1e-9)
