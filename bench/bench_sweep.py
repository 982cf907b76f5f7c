"""Benchmark: a sweep's throughput on 2 processes against one process, measured in this one run.

The trial: ``tilt_prts`` (contact foot, COMTEST PRTS tilt) cut to 10 s
simulated, its joint PD given a 10 ms sensory delay (so it runs as a sampled Python controller called
every step, as delayed, human-like controllers do: ~0.4 s of CPU a trial), swept over 64 tilt amplitudes
from 0.5 to 2 deg peak to peak. The same sweep (:func:`posturob_mj.experiments.sweep.run`) runs

* in this process (``workers=1``): the single-thread throughput;
* on 2 processes (``workers=2``: this one and a ``forkserver`` process pool of one): its wall time
  includes starting the pool and importing the package in its worker, as a user's ``posturob-mj sweep``
  does.

The two sweeps alternate, ``--repeat`` times each, and the fastest of each is compared (the least
disturbed by other processes on a shared machine; every repeat is printed). Target: 2 processes >= 1.7x
the single-thread throughput (trials per second). Every sweep must give the same figures (all but the
wall time, bit for bit). Prints both throughputs, the ratio and PASS/FAIL; exits
1 on FAIL.
Run: ``python bench/bench_sweep.py [--trials 64] [--duration 10] [--workers 2] [--delay 0.01] [--repeat 2]``.
"""

from __future__ import annotations

import argparse
import os
import sys

import numpy as np

from posturob_mj.experiments import sweep
from posturob_mj.experiments.scenario import Scenario, resolve

TARGET = 1.7


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--trials", type=int, default=64, help="variants in the sweep (default 64)")
    ap.add_argument("--duration", type=float, default=10.0, help="simulated time of a trial [s] (default 10)")
    ap.add_argument("--workers", type=int, default=2, help="processes of the parallel sweep (default 2)")
    ap.add_argument(
        "--delay",
        type=float,
        default=0.01,
        help="the joint PD's sensory delay [s] (default 0.01; 0 runs it inside MuJoCo, ~0.25 s "
        "of CPU a trial, where the pool's start, ~1.3 s, weighs more)",
    )
    ap.add_argument("--repeat", type=int, default=2, help="sweeps of each kind, alternating (default 2)")
    args = ap.parse_args(argv)

    base = Scenario.from_toml(resolve("tilt_prts")).with_overrides(
        {"duration_s": args.duration, "controller.sensory_delay_s": args.delay}
    )
    amplitudes = tuple(float(a) for a in np.round(np.linspace(0.5, 2.0, args.trials), 6))
    sw = sweep.Sweep(base, sweep.Grid(("stimulus.tilt.amplitude_deg",), (amplitudes,)))
    sw.validate()

    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else 0.0
    ones, manys = [], []
    for _ in range(max(1, args.repeat)):
        ones.append(sweep.run(sw, workers=1))
        manys.append(sweep.run(sw, workers=args.workers))
    one = min(ones, key=lambda r: r.wall_time_s)
    many = min(manys, key=lambda r: r.wall_time_s)

    def figures(r):
        return [{k: v for k, v in x.figures.items() if k != "wall_time_s"} for x in r.variants]

    same = all(figures(r) == figures(one) for r in ones + manys)
    rate1 = args.trials / one.wall_time_s
    rate_n = args.trials / many.wall_time_s
    ratio = rate_n / rate1
    sim = sum(x.figures["simulated_s"] or 0.0 for x in one.variants)
    print(
        f"trial: tilt_prts, {args.duration:g} s simulated at 1 kHz, contact foot, joint PD with "
        f"{args.delay * 1e3:g} ms sensory delay; {args.trials} trials ({sim:g} s simulated in all)"
    )
    print(
        f"{'run':<28}{'wall [s]':>10}{'trials/s':>10}{'real-time x':>13}{'cores got':>11}"
        f"{'CPU/trial [s]':>15}"
    )
    rows = [(f"1 process, #{i + 1}", r) for i, r in enumerate(ones)]
    rows += [(f"{many.workers} processes, #{i + 1}", r) for i, r in enumerate(manys)]
    for name, r in rows:
        rate = args.trials / r.wall_time_s
        # cores got: the runs' CPU time over the wall time; below 1 (or 2) when others share the machine.
        # CPU per trial: more with 2 processes than with 1 where the two cores share hardware (caches,
        # a physical core's other thread on the host), which no sweep can win back.
        cpu = sum(x.cpu_time_s for x in r.variants)
        print(
            f"{name:<28}{r.wall_time_s:>10.2f}{rate:>10.2f}{sim / r.wall_time_s:>13.1f}"
            f"{cpu / r.wall_time_s:>11.2f}{cpu / len(r.variants):>15.3f}"
        )
    print(f"same figures in all: {'yes' if same else 'NO'}")
    if load > 0.5:
        print(
            f"warning: the machine was busy before the bench (load average {load:.2f}); other "
            f"processes share the cores, so the ratio understates the sweep's"
        )
    ok = same and ratio >= TARGET
    print(
        f"{many.workers} processes: {ratio:.2f}x the single-thread throughput, fastest of each "
        f"(target >= {TARGET}x) "
        f"{'PASS' if ok else 'FAIL'}"
    )
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
