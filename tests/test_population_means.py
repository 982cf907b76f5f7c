"""``docs/human-data.md``'s table and figures of the population means' fits are what
``bench/population_means.py`` makes from ``docs/fits/population_means_published_share.json``, and the FRFs
it draws are the ones whose errors that file records."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from comtest_octave import population_csv
from helpers import SEARCH_REL, bench_script

from posturob_mj.analysis import human_fit, population
from posturob_mj.analysis.loop_response import Evaluator

ROOT = Path(__file__).resolve().parents[1]
PAGE = (ROOT / "docs" / "human-data.md").read_text()


@pytest.mark.parametrize("eyes", ["closed", "open"])
def test_the_page_holds_the_scripts_table(eyes):
    """The page's table of the mean fits of ``eyes`` is ``bench/population_means.py --markdown``'s,
    character for character, and the figure the page shows for it is the one the script's docstring and
    the page name."""
    bench = bench_script("population_means")
    assert bench.table(eyes) in PAGE
    assert f"img/bode_population_eyes_{eyes}_published_share.png" in PAGE
    assert (ROOT / "docs" / "img" / f"bode_population_eyes_{eyes}_published_share.png").is_file()


@pytest.mark.slow  # the robot's linear loop for 2 kinds x 2 amplitudes x 2 eyes conditions (a few s of CPU)
@pytest.mark.parametrize("eyes", ["closed", "open"])
def test_the_figures_frfs_give_back_the_files_errors(eyes):
    """The FRFs the figure draws (:func:`frf` of the file's parameters) give the errors and the shares of
    bins within one SD that the file records against the 49 subjects' mean: the errors to ``SEARCH_REL``
    (the search's own forms, after its path, differ from a fresh evaluator's by that much), the shares
    exactly (counts of 14 bins). So the lines of the figure are the fits the table describes."""
    bench = bench_script("population_means")
    group = population.read(population_csv()).group(eyes)
    ev = Evaluator()
    for kind, rec in bench.means(eyes).items():
        h = bench.frf(kind, rec["values"], ev)
        err, within = human_fit._errors(h, group.mean(), group.sd())
        assert err == pytest.approx(rec["error"], rel=SEARCH_REL), kind
        assert np.array_equal(within, rec["within_sd"]), kind


def test_the_means_file_is_the_refits_summary_mean(tmp_path):
    """``--write-means`` keeps, per eyes condition and kind, exactly :data:`KEPT` of ``summary.mean`` and
    refuses a file of the other eyes condition: a file made from the shipped means' own entries (with a
    key it drops) gives them back."""
    bench = bench_script("population_means")
    paths = []
    for eyes in ("closed", "open"):
        mean = {k: {**r, "heldout_values": {"dropped": 1.0}} for k, r in bench.means(eyes).items()}
        path = tmp_path / f"{eyes}.json"
        path.write_text(json.dumps({"summary": {"eyes": f"eyes_{eyes}", "mean": mean}}))
        paths.append(path)
    out = bench.write_means(*paths, "a test")
    for eyes in ("closed", "open"):
        assert out[f"eyes_{eyes}"] == bench.means(eyes)
    with pytest.raises(ValueError, match="eyes_open"):
        bench.write_means(paths[1], paths[1], "a test")
