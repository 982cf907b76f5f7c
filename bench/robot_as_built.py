"""The ideal robot against the robot as built: the numbers and the figure of ``docs/robot.md``.

Runs the two shipped experiments ``robot_as_built_ideal`` and ``robot_as_built_posturob2`` (COMTEST's PRTS
tilt, 1 deg peak to peak, contact foot, default joint PD), analyzes both as ``posturob-mj analyze`` does,
prints COMTEST's scores, the PRTS FRFs per bin, the torques' and pressures' ranges, and writes
``docs/img/robot_as_built.png`` (or ``--png PATH``).
Run: ``python bench/robot_as_built.py``.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from posturob_mj.analysis.report import analyze_trajectory  # noqa: E402
from posturob_mj.experiments.scenario import Scenario, shipped  # noqa: E402
from posturob_mj.physics.robot import MUSCLE_NAMES  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--png", type=Path, default=ROOT / "docs" / "img" / "robot_as_built.png")
    args = ap.parse_args(argv)
    runs, analyses = {}, {}
    for name in ("ideal", "posturob2"):
        result = Scenario.from_toml(shipped()[f"robot_as_built_{name}"]).run()
        runs[name] = result.trajectory
        analyses[name] = analyze_trajectory(result.trajectory, predict=False).as_dict()
        print(f"{name}: {result.simulated_s:g} s simulated in {result.wall_time_s:.1f} s")

    print("\nCOMTEST PRTS FRF (COM deg per normalized stimulus) and human-likeness score")
    c = {k: a["comtest_prts"] for k, a in analyses.items()}
    print(f"{'f [Hz]':>7} {'gain ideal':>11} {'as built':>9} {'phase ideal':>12} {'as built':>9}")
    for i, f in enumerate(c["ideal"]["freq_hz"]):
        print(
            f"{f:7.2f} {c['ideal']['gain'][i]:11.3f} {c['posturob2']['gain'][i]:9.3f} "
            f"{c['ideal']['phase_deg'][i]:12.1f} {c['posturob2']['phase_deg'][i]:9.1f}"
        )
    for k in c:
        print(f"score {k}: {c[k]['score']:.3f}")

    print("\ntorques and pressures during the PRTS (2 s to 62 s)")
    for k, tr in runs.items():
        sel = (tr.time >= 2.0) & (tr.time <= 62.0)
        T = tr.inputs[sel, :2]
        print(
            f"{k}: Tl {T[:, 0].min():.1f} .. {T[:, 0].max():.1f} N m (RMS about the mean "
            f"{np.std(T[:, 0]):.2f}), Tt {T[:, 1].min():.1f} .. {T[:, 1].max():.1f} N m "
            f"(RMS {np.std(T[:, 1]):.2f})"
        )
        if "pressure" in tr.extra:
            P = tr.extra["pressure"][sel] / 1e5
            for j, n in enumerate(MUSCLE_NAMES):
                print(f"   {n}: {P[:, j].min():.3f} .. {P[:, j].max():.3f} bar")
        if "measured" in tr.extra:
            err = tr.extra["measured"][sel] - tr.outputs[sel]
            print(
                f"   sensor error RMS theta2 {np.std(err[:, 0]):.2e} rad, omega {np.std(err[:, 4]):.2e} rad/s"
            )

    fig, ax = plt.subplots(2, 2, figsize=(11, 7))
    colours = {"ideal": "tab:blue", "posturob2": "tab:red"}
    labels = {"ideal": "ideal robot", "posturob2": "robot as built (posturob2)"}
    for k in c:
        f = np.asarray(c[k]["freq_hz"])
        ax[0, 0].loglog(
            f, c[k]["gain"], "o-", color=colours[k], label=f"{labels[k]}, score {c[k]['score']:.2f}"
        )
        ax[0, 0].fill_between(f, c[k]["gain_lo"], c[k]["gain_hi"], color=colours[k], alpha=0.15)
        ax[1, 0].semilogx(f, c[k]["phase_deg"], "o-", color=colours[k])
    ref = np.asarray(c["ideal"]["reference_human_h"])
    gain_ref = np.abs(ref[:, 0] + 1j * ref[:, 1]) if ref.ndim == 2 else np.abs(ref)
    ax[0, 0].loglog(c["ideal"]["freq_hz"], gain_ref, "k--", label="COMTEST's reference humans (mean)")
    ax[0, 0].set_ylabel("COM sway gain [deg / normalized stimulus]")
    ax[0, 0].set_title("COMTEST PRTS FRF, 1 deg peak to peak")
    ax[0, 0].legend(fontsize=8)
    ax[1, 0].set_ylabel("phase [deg]")
    ax[1, 0].set_xlabel("frequency [Hz]")
    window = (20.0, 30.0)
    for k, tr in runs.items():
        sel = (tr.time >= window[0]) & (tr.time <= window[1])
        ax[0, 1].plot(tr.time[sel], tr.inputs[sel, 0], color=colours[k], lw=0.8, label=f"Tl, {labels[k]}")
        ax[0, 1].plot(
            tr.time[sel], tr.inputs[sel, 1], color=colours[k], lw=0.8, ls=":", label=f"Tt, {labels[k]}"
        )
    ax[0, 1].set_ylabel("joint torque [N m]")
    ax[0, 1].set_title("ankle (solid) and hip (dotted) torques")
    ax[0, 1].legend(fontsize=7)
    tr = runs["posturob2"]
    sel = (tr.time >= window[0]) & (tr.time <= window[1])
    for j, n in enumerate(MUSCLE_NAMES):
        (line,) = ax[1, 1].plot(tr.time[sel], tr.extra["pressure"][sel, j] / 1e5, lw=0.9, label=n)
        ax[1, 1].plot(
            tr.time[sel], tr.extra["pressure_command"][sel, j] / 1e5, lw=0.5, ls="--", color=line.get_color()
        )
    ax[1, 1].set_ylabel("muscle pressure [bar] (dashed: valve command)")
    ax[1, 1].set_xlabel("time [s]")
    ax[1, 1].set_title("robot as built: the four muscles' pressures")
    ax[1, 1].legend(fontsize=7, ncol=2)
    fig.tight_layout()
    args.png.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(args.png, dpi=110)
    print(f"\nwrote {args.png}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
