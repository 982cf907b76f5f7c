"""``docs/human-data.md`` (*The mean's fit on a held-out half of the subjects*): its table is
``bench/population_halves.py``'s rendering of ``docs/fits/population_halves_closed.json``, and that file's
scores are those of its fitted parameters against the lab's data."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
from comtest_octave import population_csv
from helpers import SEARCH_REL, bench_script

from posturob_mj.analysis import human_fit, population
from posturob_mj.analysis.loop_response import Evaluator

ROOT = Path(__file__).resolve().parents[1]
RECORD = ROOT / "docs" / "fits" / "population_halves_closed.json"
PAGE = ROOT / "docs" / "human-data.md"


def test_the_pages_table_is_the_records():
    halves = bench_script("population_halves")
    assert halves.markdown(json.loads(RECORD.read_text())) in PAGE.read_text()


def test_the_records_halves_and_scores_are_the_lab_data_and_its_parameters():
    """The splits are ``split``'s for the record's seed, two disjoint halves of the 49 subjects each;
    every fit's FRF, computed again from its recorded parameters on the linear loop, scores on the other
    half (and, fitted, on its own) what the record says, and so does the floor (the halves' means apart):
    to ``SEARCH_REL`` (the search's form cache; the table shows 3 digits)."""
    halves, means = bench_script("population_halves"), bench_script("population_means")
    data = json.loads(RECORD.read_text())
    group = population.read(population_csv()).group(data["eyes"])
    splits = halves.split(group, len(data["splits"]), data["seed"])
    assert [{"A": list(a), "B": list(b)} for a, b in splits] == data["splits"]
    for a, b in splits:
        assert not set(a) & set(b) and sorted(a + b) == sorted(group.subjects) and len(a) - len(b) == 1
    ev = Evaluator()
    assert len(data["fits"]) == 2 * len(splits) * len(human_fit.KINDS)
    for r in data["fits"]:
        names = (r["fitted"], {"A": "B", "B": "A"}[r["fitted"]])
        fitted, other = (group.subset(data["splits"][r["split"]][n]) for n in names)
        h = means.frf(r["kind"], r["values"], ev)
        for record, computed in (
            (r["other"], halves.score(h, other)),
            (r["own"], halves.score(h, fitted)),
            (r["floor"], halves.score(fitted.mean(), other)),
        ):
            for key in ("error", "within_sd"):
                np.testing.assert_allclose(
                    computed[key], record[key], rtol=SEARCH_REL, err_msg=str(r["split"])
                )
