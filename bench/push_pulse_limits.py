"""The largest single push each controller stands: the tables of ``docs/controllers.md``.

One raised-cosine pulse of 0.2 s on the torso at 1 s, quiet stance, MuJoCo, standing foot, 4 s, stopped on a
fall (as ``tests/test_dec.py`` pushes); the largest amplitude without a fall is found by bisection between
0 and 400 N to 2 N. Controllers: the stiff joint PD of ``push_pulses``, the independent channel, and the DEC
with one of these varied at a time: its ankle's intrinsic damping, its push gain, its hip servo's stiffness,
its hip's intrinsic damping, its lumped delay (split 2:1 into sensory and motor parts, as the defaults are,
to whole steps); the hip's and the delay's cases at the ankle damping of before (300 N m s/rad), as
``docs/controllers.md``'s tables were measured. Run: ``python bench/push_pulse_limits.py [--match TEXT]``.

``--random N`` instead draws DEC configurations at random (each of the ankle's and hip's ``kp``, ``kd``,
intrinsic stiffness and intrinsic damping a log-uniform factor 0.5 to 2 on its default, ``push_gain`` and
``translation_gain`` uniform in 0 to 1.5), keeps the first N whose loop is stable with at least 30 ms of
delay margin in both regimes of the dead zones (as it is and :meth:`DEC.without_thresholds`), and runs
each under the 220 N pulse of ``push_pulses``: ``python bench/push_pulse_limits.py --random 46 [--seed S]``.

``--controller FILE`` bisects the ``[controller]`` of an experiment file instead (a fitted DEC, for one),
and ``--robot PRESET`` runs on that ``[robot] preset`` (default the ideal robot, as the cases are run):
``python bench/push_pulse_limits.py --controller docs/fits/population_mean_dec_published_share.toml
--robot posturob2``.
"""

from __future__ import annotations

import argparse
import sys
import time
import tomllib
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from population_dec_robots import controller_table  # noqa: E402

from posturob_mj.control import stability
from posturob_mj.control.dec import DEC
from posturob_mj.experiments.scenario import Scenario
from posturob_mj.physics.parameters import Parameters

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
    "DEC, ankle damping 300 (the default before)": {"type": "dec", "passive_damping": [300.0, 20.0]},
    "DEC (default, ankle damping 60)": {"type": "dec"},
    "DEC (default), push_gain 0": {"type": "dec", "push_gain": 0.0},
    "DEC, ankle damping 300, hip kp 10": {
        "type": "dec",
        "kp": [130.0, 10.0],
        "passive_damping": [300.0, 20.0],
    },
    "DEC, ankle damping 300, hip kp 60": {
        "type": "dec",
        "kp": [130.0, 60.0],
        "passive_damping": [300.0, 20.0],
    },
    "DEC, hip intrinsic damping 5": {"type": "dec", "passive_damping": [300.0, 5.0]},
    "DEC, hip intrinsic damping 40": {"type": "dec", "passive_damping": [300.0, 40.0]},
}
for delay_ms in (0, 50, 100, 200):
    sensory_ms = round(2 * delay_ms / 3)  # whole time steps
    split = {"sensory_delay_s": 1e-3 * sensory_ms, "motor_delay_s": 1e-3 * (delay_ms - sensory_ms)}
    CASES[f"DEC, ankle damping 300, delay {delay_ms} ms"] = {
        "type": "dec",
        "passive_damping": [300.0, 20.0],
        **split,
    }
    CASES[f"DEC, ankle damping 80, delay {delay_ms} ms"] = {
        "type": "dec",
        "passive_damping": [80.0, 20.0],
        **split,
    }


def falls(amplitude_N: float, controller: dict, robot: str = "ideal") -> bool:
    scen = Scenario.from_dict(
        {
            "name": "pulse",
            "robot": {"preset": robot},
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


def largest(controller: dict, hi: float = 400.0, resolution_N: float = 2.0, robot: str = "ideal") -> float:
    lo = 0.0
    while hi - lo > resolution_N:
        mid = 0.5 * (lo + hi)
        lo, hi = (lo, mid) if falls(mid, controller, robot) else (mid, hi)
    return lo


#: The pairs (ankle, hip) drawn by ``--random`` as a factor on their defaults.
RANDOM_PAIRS = ("kp", "kd", "passive_stiffness", "passive_damping")
MIN_DELAY_MARGIN_S = 0.030


def random_dec(rng: np.random.Generator) -> DEC:
    """One DEC drawn as the module docstring says."""
    pairs = {
        n: tuple(
            float(v * f) for v, f in zip(getattr(DEC, n), np.exp(rng.uniform(np.log(0.5), np.log(2.0), 2)))
        )
        for n in RANDOM_PAIRS
    }
    return DEC(**pairs, push_gain=float(rng.uniform(0.0, 1.5)), translation_gain=float(rng.uniform(0.0, 1.5)))


def delay_margin_s(dec: DEC, params: Parameters) -> float:
    """The smaller delay margin of the two regimes [s]; -inf where either nominal loop is unstable."""
    plant = stability.plant(params)
    worst = np.inf
    for ctrl in (dec, dec.without_thresholds()):
        form = ctrl.linear_form(params)
        if stability.closed_loop_poles(form, plant, dt=1e-3)[0].real >= 0.0:
            return -np.inf
        worst = min(worst, stability.delay_margin(form, plant, dt=1e-3)[0])
    return worst


def random_search(count: int, seed: int) -> None:
    """Draw DECs until ``count`` meet the delay margin; print each and whether it stands 220 N."""
    rng, params = np.random.default_rng(seed), Parameters()
    drawn = kept = stood = 0
    while kept < count:
        dec = random_dec(rng)
        drawn += 1
        dm = delay_margin_s(dec, params)
        if dm < MIN_DELAY_MARGIN_S:
            continue
        kept += 1
        config = {"type": "dec", **{n: list(getattr(dec, n)) for n in RANDOM_PAIRS}}
        config |= {"push_gain": dec.push_gain, "translation_gain": dec.translation_gain}
        ok = not falls(220.0, config)
        stood += ok
        values = " ".join(f"{n}={v[0]:.0f},{v[1]:.1f}" for n, v in config.items() if n in RANDOM_PAIRS)
        print(
            f"{kept:3d} {'stands' if ok else 'falls '} margin {1e3 * dm:4.0f} ms  {values} "
            f"push_gain={dec.push_gain:.2f} translation_gain={dec.translation_gain:.2f}",
            flush=True,
        )
    print(f"{stood} of {kept} stand 220 N ({drawn} drawn, seed {seed})")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--match", default="", help="only the cases whose name contains this")
    ap.add_argument("--random", type=int, default=0, metavar="N", help="N random DECs instead (docstring)")
    ap.add_argument("--seed", type=int, default=0, help="seed of --random")
    ap.add_argument("--controller", type=Path, metavar="FILE", help="a file's [controller] instead")
    ap.add_argument("--robot", default="ideal", help="the [robot] preset to run on (default ideal)")
    args = ap.parse_args(argv)
    if args.random:
        random_search(args.random, args.seed)
        return 0
    cases = {name: CASES[name] for name in CASES if args.match in name}
    if args.controller:
        try:
            cases = {str(args.controller): controller_table(args.controller)}
        except (OSError, tomllib.TOMLDecodeError, KeyError) as err:
            print(f"--controller {args.controller}: {err!r}", file=sys.stderr)
            return 2
    for name, controller in cases.items():
        t0 = time.perf_counter()
        limit = largest(controller, robot=args.robot)
        print(f"{name:45s} {limit:6.0f} N on {args.robot}  ({time.perf_counter() - t0:.0f} s)", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
