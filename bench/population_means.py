"""The population means' fits of the refit under the published share: their table and their Bode figures.

Reads ``docs/fits/population_means_published_share.json`` (:data:`MEANS`: the ``summary.mean`` of the
``population.json`` files that ``bench/population_refit.py EYES --log LOG --write DIR`` wrote, the DEC's
and the independent channel's fits to the 49 subjects' mean, eyes closed and open) and, for each eyes
condition,

* ``--markdown``: the page's table of both mean fits (``docs/human-data.md``, *The population means'
  fits*): the fitted parameters, the fit error and the bins up to 1 Hz within one SD at 0.5 and 1 deg, the
  held-out error (fitted to 0.5 deg, at 1 deg) and the exact margins, each as the file records it;
* ``--toml EYES PATH``: the mean DEC's experiment file, as ``posturob-mj fit CSV --out DIR`` writes
  ``DIR/mean/fitted.toml`` (``population_fit.experiment_data``), for ``bench/population_dec_robots.py``;
* ``--figure EYES PATH``: the Bode figure of the humans' mean +- SD with both mean fits at 0.5 and 1 deg
  (``population_plot.bode_band``), their FRFs computed from the file's parameters on the robot's linear
  loop (``loop_response.Evaluator``, the fits' own; ``tests/test_population_means.py`` checks that these
  FRFs give back the file's errors).

``--markdown --means FILE`` prints the tables of another file of that form (its eyes conditions).
``--write-means CLOSED OPEN --what TEXT`` writes :data:`MEANS` from the two ``population.json`` files of
the refit (``summary.mean``: each kind's values, feasibility, errors, shares within one SD, held-out error
and exact margins) with ``TEXT`` saying which run made them.

Needs the lab's file (``../shared/comtest/np_gain_phase/np_gain_phase.csv`` or ``$POSTUROB_SHARED``).

Run: ``python bench/population_means.py --markdown``;
``python bench/population_means.py --figure closed docs/img/bode_population_eyes_closed_published_share.png
--force``; ``python bench/population_means.py --toml closed docs/fits/population_mean_dec_published_share.toml
--force``.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
from pathlib import Path

import numpy as np

from posturob_mj.analysis import human_fit, margin_bounds, population, population_plot
from posturob_mj.analysis.loop_response import Evaluator
from posturob_mj.experiments import population_fit
from posturob_mj.io.toml_files import toml_text

ROOT = Path(__file__).resolve().parents[1]
#: The population means' fits of the refit under the published share (both eyes conditions).
MEANS = ROOT / "docs" / "fits" / "population_means_published_share.json"
EYES = ("closed", "open")
LABELS = {"dec": "DEC", "independent_channel": "independent channel"}


def lab_file() -> Path:
    """The lab's population file (``$POSTUROB_SHARED`` or the worktree's sibling ``shared``)."""
    shared = Path(os.environ.get("POSTUROB_SHARED", ROOT.parent / "shared"))
    return shared / "comtest" / "np_gain_phase" / "np_gain_phase.csv"


def means(eyes: str, path: Path = MEANS) -> dict:
    """``{kind: record}`` of :data:`MEANS` (or another file of its form, ``path``) for ``eyes`` (``closed``
    or ``open``)."""
    return json.loads(Path(path).read_text())[f"eyes_{eyes}"]


def frf(kind: str, values: dict, ev: Evaluator) -> np.ndarray:
    """The linear loop's FRFs of a fit's ``values`` at both amplitudes, shape (2, 2, 11): amplitude,
    marker, bin (the DEC's ramp equivalent at each amplitude)."""
    ctrls = human_fit.regimes(kind, values, population.AMPLITUDES_DEG)
    return np.stack([ev.frf(ev.form(c)) for c in ctrls[: len(population.AMPLITUDES_DEG)]])


def _g(v: float, digits: int = 3) -> str:
    return f"{v:.{digits}g}"


def table(eyes: str, path: Path = MEANS) -> str:
    """The page's table of the two mean fits of ``eyes``, every figure from :data:`MEANS` (or ``path``)."""
    recs = means(eyes, path)
    kinds = human_fit.KINDS

    def row(label: str, cell) -> str:
        return f"| {label} | " + " | ".join(cell(recs[k]["values"], recs[k], k) for k in kinds) + " |\n"

    def gamma(v, _r, k):
        name = "gravity_compensation.0" if k == "dec" else "gravity_compensation"
        return _g(v[name]) if name in v else f"{_g(human_fit.fixed(k)[name])} (fixed)"

    def margins(_v, r, _k):
        m = r["margins"]
        pm = min(x["phase_margin_deg"] for x in m)
        lo = max(x["gain_margin_lower"] for x in m)
        up = min(x["gain_margin_upper"] for x in m)
        dm = min(x["delay_margin_s"] for x in m)
        return f"{pm:.1f}, {lo:.3f}-{up:.2f}, {1e3 * dm:.0f}"

    def share(_v, r, _k):
        ratios = [
            margin_bounds.worst_ratio(m["phase_margin_deg"], m["gain_margin_lower"], m["gain_margin_upper"])
            for m in r["margins"]
        ]
        return f"{100 * min(ratios):.1f} %"

    def passes(v, _r, k):
        if k != "dec":
            return "-"
        ramps = [human_fit.prts_ramp_rad_s(a) for a in population.AMPLITUDES_DEG]
        return " / ".join(f"{100 * max(0.0, 1.0 - v['tilt_threshold_rad_s'] / r):.0f} %" for r in ramps)

    def sensory(v, _r, k):
        if k == "dec":
            return f"{_g(math.degrees(v['tilt_threshold_rad_s']))} deg/s"
        return f"`w_vest` {_g(v['w_vest'])}"

    lines = [f"| the mean, eyes {eyes} | " + " | ".join(LABELS[k] for k in kinds) + " |\n"]
    lines.append("|---|" + "---|" * len(kinds) + "\n")
    lines.append(row("gravity model share (DEC: the ankle's)", gamma))
    lines.append(row("`kp.0`, `kd.0`", lambda v, r, k: ", ".join(_g(v[p]) for p in ("kp.0", "kd.0"))))
    lines.append(row("`kp.1`, `kd.1`", lambda v, r, k: ", ".join(_g(v[p]) for p in ("kp.1", "kd.1"))))
    lines.append(row("tilt threshold / `w_vest`", sensory))
    lines.append(row("the DEC's tilt estimate passes, of the PRTS ramp, 0.5 / 1 deg", passes))
    lines.append(
        row("fit error 0.5 / 1 deg [SD]", lambda v, r, k: " / ".join(f"{e:.2f}" for e in r["error"]))
    )
    lines.append(
        row(
            "bins up to 1 Hz within 1 SD, 0.5 / 1 deg",
            lambda v, r, k: " / ".join(f"{100 * w:.0f} %" for w in r["within_sd"]),
        )
    )
    lines.append(
        row(
            "held out: fitted to 0.5 deg, error at 1 deg [SD]",
            lambda v, r, k: f"{r['heldout_error_1deg']:.2f}",
        )
    )
    lines.append(row("phase margin [deg], gain margins, delay margin [ms] (exact)", margins))
    lines.append(row("least share of a bound its margins reach (`margin_bounds.worst_ratio`)", share))
    lines.append(
        row(
            "meets the stated constraints (PM 30 deg, GM 2 both ways)",
            lambda v, r, k: "yes" if r["feasible"] else "no",
        )
    )
    return "".join(lines)


def figure(eyes: str, group: population.Group, path: Path, ev: Evaluator) -> Path:
    """The Bode figure of ``group`` (mean +- SD) with both mean fits of ``eyes``."""
    recs = means(eyes)
    fits = {f"{LABELS[k]}, fitted to the mean": frf(k, recs[k]["values"], ev) for k in human_fit.KINDS}
    title = (
        f"Eyes {eyes}: the 49 subjects' mean +- SD and both controllers fitted to it, every margin held at "
        "73.6 % of its bound (linear model)"
    )
    return population_plot.bode_band(group, fits, path, overwrite=True, title=title)


#: The keys of a mean's entry of ``population.json``'s ``summary.mean`` that :data:`MEANS` keeps.
KEPT = ("values", "feasible", "error", "within_sd", "heldout_error_1deg", "margins")


def write_means(closed: Path, opened: Path, what: str) -> dict:
    """:data:`MEANS`' content from the ``population.json`` of each eyes condition (checked to be it)."""
    out: dict = {"what": what}
    for eyes, path in (("closed", closed), ("open", opened)):
        summary = json.loads(Path(path).read_text())["summary"]
        if summary["eyes"] != f"eyes_{eyes}":
            raise ValueError(f"{path}: eyes {summary['eyes']!r}, not eyes_{eyes}")
        out[f"eyes_{eyes}"] = {k: {key: m[key] for key in KEPT} for k, m in summary["mean"].items()}
    return out


def experiment_toml(eyes: str) -> str:
    """The mean DEC of ``eyes`` as an experiment file (``population_fit.write``'s ``mean/fitted.toml``)."""
    ctrl = human_fit.build("dec", means(eyes)["dec"]["values"])
    data = population_fit.experiment_data(ctrl, f"fit_population_mean_dec_eyes_{eyes}_published_share")
    return toml_text(
        data, header=[f"Written by bench/population_means.py --toml {eyes} (from {MEANS.name})."]
    )


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--markdown", action="store_true", help="print the page's tables (both eyes conditions)")
    ap.add_argument(
        "--means",
        type=Path,
        default=MEANS,
        metavar="FILE",
        help="with --markdown: the tables of another file of MEANS' form (its eyes conditions)",
    )
    ap.add_argument(
        "--figure", nargs=2, metavar=("EYES", "PATH"), help="write EYES's Bode figure (PNG) there"
    )
    ap.add_argument(
        "--toml", nargs=2, metavar=("EYES", "PATH"), help="write EYES's mean DEC's experiment file"
    )
    ap.add_argument(
        "--write-means", nargs=2, metavar=("CLOSED", "OPEN"), help="population.json files to MEANS"
    )
    ap.add_argument("--what", default="", help="with --write-means: the run that made them")
    ap.add_argument("--force", action="store_true", help="overwrite --figure's or --toml's PATH")
    args = ap.parse_args(argv)
    if args.write_means is not None:
        if not args.what:
            print("--write-means needs --what (the run that made the files)", file=sys.stderr)
            return 2
        data = write_means(Path(args.write_means[0]), Path(args.write_means[1]), args.what)
        MEANS.write_text(json.dumps(data, indent=1) + "\n")
        print(f"wrote {MEANS}")
    if args.markdown:
        if not args.means.is_file():
            print(f"--means: no such file: {args.means}", file=sys.stderr)
            return 2
        present = [e for e in EYES if f"eyes_{e}" in json.loads(args.means.read_text())]
        print("\n".join(table(e, args.means) for e in present), end="")
    if args.toml is not None:
        eyes, out = args.toml[0], Path(args.toml[1])
        if eyes not in EYES or (out.exists() and not args.force):
            print(
                f"--toml: EYES is one of {', '.join(EYES)}; PATH must not exist without --force",
                file=sys.stderr,
            )
            return 2
        out.write_text(experiment_toml(eyes))
        print(f"wrote {out}")
    if args.figure is not None:
        eyes, out = args.figure[0], Path(args.figure[1])
        if eyes not in EYES:
            print(f"--figure: EYES is one of {', '.join(EYES)}, not {eyes!r}", file=sys.stderr)
            return 2
        if out.exists() and not args.force:
            print(f"--figure: {out} exists; pass --force to replace it", file=sys.stderr)
            return 2
        path = lab_file()
        if not path.is_file():
            print(f"the lab's population file: not found at {path} (set POSTUROB_SHARED)", file=sys.stderr)
            return 2
        figure(eyes, population.read(path).group(eyes), out, Evaluator())
        print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
