"""Benchmark: the MuJoCo engine's overhead against a bare ``mj_step`` loop of the same compiled model.

The trial: 60 s closed loop at 1 kHz, contact foot, platform tilt sine 1 deg 0.2 Hz,
recording included.

* bare: ``for k in range(n): mj_step(m, d)`` on the very model the engine compiled (joint PD inside MuJoCo),
  ctrl set once: the floor for this model and step;
* engine, controller inside MuJoCo: :func:`posturob_mj.simulation.mujoco_engine.simulate` with a
  :class:`JointPD`
  (actuator gains and gravity compensation, platform drive precomputed, run by MuJoCo's C rollout) and the
  whole trajectory record built; target <= 1.5x the bare loop's wall time;
* engine, Python controller: the same PD with a 1-sample sensory delay, which makes it a sampled Python
  controller called every step; its overhead is reported beside it.

Prints wall times, ratios and real-time factors measured in this one run.
Run: ``python bench/bench_mujoco.py [--duration 60]``.
"""

from __future__ import annotations

import argparse
import functools
import math
import time

import mujoco
import numpy as np

from posturob_mj.control.controllers import JointPD
from posturob_mj.simulation.mujoco_engine import Engine
from posturob_mj.stimuli.disturbance import Disturbance
from posturob_mj.stimuli.waveforms import Sine

#: The trial's stimulus: platform tilt sine 1 deg 0.2 Hz, faded in over 1 s (``bench_robot.py`` runs it too).
TILT = Disturbance(tilt=Sine(amplitude=math.radians(1.0), freq_hz=0.2, fade_s=1.0))


def trial_arguments(description: str, argv=None) -> argparse.Namespace:
    """``--duration`` (the trial's length [s]) and ``--repeat`` (best of N runs of each)."""
    ap = argparse.ArgumentParser(description=description)
    ap.add_argument("--duration", type=float, default=60.0, help="trial length [s] (default 60)")
    ap.add_argument("--repeat", type=int, default=3, help="best of N runs of each (default 3)")
    return ap.parse_args(argv)


def best_of(repeat: int, fn):
    """``(wall time [s], result)``: the shortest of ``repeat`` calls of ``fn`` and the last one's result."""
    walls, out = [], None
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = fn()
        walls.append(time.perf_counter() - t0)
    return min(walls), out


def bare_loop(engine: Engine, duration_s: float):
    """``for k in range(n): mj_step(m, d)`` on the model ``engine`` compiled, from its reset state."""
    m, d = engine.model, engine.data
    n = round(duration_s / engine.dt)

    def loop():
        mujoco.mj_resetData(m, d)
        for _ in range(n):
            mujoco.mj_step(m, d)

    return loop


def main(argv=None) -> int:
    args = trial_arguments(__doc__.splitlines()[0], argv)
    T, dist = args.duration, TILT

    inside = Engine(foot="contact", inside=JointPD())
    n = round(T / inside.dt)

    def engine_inside():
        return inside.run(dist, duration_s=T)

    python_ctrl = Engine(foot="contact")

    def engine_python():
        return python_ctrl.run(dist, JointPD(sensory_delay_s=0.001), duration_s=T)

    best = functools.partial(best_of, args.repeat)
    w_bare, _ = best(bare_loop(inside, T))
    w_in, tr = best(engine_inside)
    w_py, tr_py = best(engine_python)
    assert len(tr) == n + 1 and np.isfinite(tr.outputs).all()

    print(f"trial: {T:g} s at 1 kHz, contact foot, tilt sine 1 deg 0.2 Hz, recording included")
    print(f"{'run':<40}{'wall [s]':>10}{'x bare':>9}{'real-time x':>13}")
    for name, w in (
        ("bare mj_step loop", w_bare),
        ("engine, controller inside MuJoCo", w_in),
        ("engine, Python controller every step", w_py),
    ):
        print(f"{name:<40}{w:>10.3f}{w / w_bare:>9.2f}{T / w:>13.1f}")
    ratio = w_in / w_bare
    print(
        f"controller inside MuJoCo: {ratio:.2f}x bare (target <= 1.5x) {'PASS' if ratio <= 1.5 else 'FAIL'}"
    )
    print(
        f"Python controller overhead: {(w_py - w_bare) / n * 1e6:.1f} us per step ({w_py / w_bare:.2f}x bare)"
    )
    print(f"platform tracking error (max): {tr.meta['platform_tracking_error_max']}")
    return 0 if ratio <= 1.5 else 1


if __name__ == "__main__":
    raise SystemExit(main())
