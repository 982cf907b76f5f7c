"""The largest single push each controller stands: the tables of ``docs/controllers.md``.

One raised-cosine pulse of 0.2 s on the torso at 1 s, quiet stance, MuJoCo, standing foot, 4 s, stopped on a
fall (as ``tests/test_dec.py`` pushes); the largest amplitude without a fall is found by bisection between
0 and 400 N to 2 N. Controllers: the stiff joint PD of ``push_pulses``, the independent channel, and the DEC
with one of these varied at a time: its ankle's intrinsic damping, its push gain, its hip servo's stiffness,
its hip's intrinsic damping, its lumped delay (split 2:1 into sensory and motor parts, as the defaults are,
to whole steps). Run: ``python bench/push_pulse_limits.py [--match TEXT]``.
"""

from __future__ import annotations

import argparse
import time

from posturob_mj.experiments.scenario import Scenario

CASES = {
    "stiff joint PD": {"type": "joint_pd"},
    "independent channel": {"type": "independent_channel"},
    "DEC, ankle damping 80": {"type": "dec", "passive_damping": [80.0, 20.0]},
    "DEC, ankle damping 200": {"type": "dec", "passive_damping": [200.0, 20.0]},
    "DEC, ankle damping 250": {"type": "dec", "passive_damping": [250.0, 20.0]},
    "DEC, ankle damping 250, push_gain 0": {
        "type": "dec",
        "passive_damping": [250.0, 20.0],
        "push_gain": 0.0,
    },
    "DEC (default, 300)": {"type": "dec"},
    "DEC, hip kp 10": {"type": "dec", "kp": [130.0, 10.0]},
    "DEC, hip kp 60": {"type": "dec", "kp": [130.0, 60.0]},
    "DEC, hip intrinsic damping 5": {"type": "dec", "passive_damping": [300.0, 5.0]},
    "DEC, hip intrinsic damping 40": {"type": "dec", "passive_damping": [300.0, 40.0]},
}
for delay_ms in (0, 50, 100, 200):
    sensory_ms = round(2 * delay_ms / 3)  # whole time steps
    split = {"sensory_delay_s": 1e-3 * sensory_ms, "motor_delay_s": 1e-3 * (delay_ms - sensory_ms)}
    CASES[f"DEC (default), delay {delay_ms} ms"] = {"type": "dec", **split}
    CASES[f"DEC, ankle damping 80, delay {delay_ms} ms"] = {
        "type": "dec",
        "passive_damping": [80.0, 20.0],
        **split,
    }


def falls(amplitude_N: float, controller: dict) -> bool:
    scen = Scenario.from_dict(
        {
            "name": "pulse",
            "duration_s": 4.0,
            "engine": "mujoco",
            "foot": "contact",
            "stimulus": {
                "push": [{"type": "push_pulse", "amplitude_N": amplitude_N, "t0_s": 1.0, "duration_s": 0.2}]
            },
            "controller": controller,
            "events": {"stop_on_fall": True},
        },
        where="pulse",
    )
    return any(e.kind == "fall" for e in scen.run().trajectory.events)


def largest(controller: dict, hi: float = 400.0, resolution_N: float = 2.0) -> float:
    lo = 0.0
    while hi - lo > resolution_N:
        mid = 0.5 * (lo + hi)
        lo, hi = (lo, mid) if falls(mid, controller) else (mid, hi)
    return lo


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--match", default="", help="only the cases whose name contains this")
    args = ap.parse_args(argv)
    for name in [n for n in CASES if args.match in n]:
        t0 = time.perf_counter()
        print(f"{name:45s} {largest(CASES[name]):6.0f} N  ({time.perf_counter() - t0:.0f} s)", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
