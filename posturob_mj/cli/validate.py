"""``posturob-mj validate``: the analytic model against MuJoCo's physics, and the document against both."""

from __future__ import annotations

import dataclasses
import json
import sys
import time

NAME = "validate"
HELP = (
    "cross-validate the analytic model against MuJoCo (rigid and contact foot) over five scenarios, "
    "and show how far the document's own S-function is from physics; exit 1 if out of tolerance"
)


def add_arguments(parser) -> None:
    parser.add_argument("--json", action="store_true", help="print the results as JSON instead of tables")
    parser.add_argument(
        "--scenario", action="append", metavar="NAME", help="run only this scenario (repeatable); default all"
    )
    parser.add_argument(
        "--mode", action="append", choices=("rigid", "contact"), help="foot mode (repeatable); default both"
    )
    parser.add_argument(
        "--no-seed", action="store_true", help="skip the document's S-function (variant='seed') comparison"
    )
    parser.add_argument(
        "--no-robot",
        action="store_true",
        help="skip the robot as built (viscous damping, muscles, Coulomb friction; rigid foot)",
    )


def run(args) -> int:
    from posturob_mj.simulation.validate import SCENARIOS, format_table, validate

    names = {sc.name for sc in SCENARIOS}
    chosen = SCENARIOS
    if args.scenario:
        for n in args.scenario:
            if n not in names:
                raise ValueError(f"--scenario: expected one of {', '.join(sorted(names))}, got {n!r}")
        chosen = tuple(sc for sc in SCENARIOS if sc.name in args.scenario)
    modes = tuple(args.mode) if args.mode else ("rigid", "contact")
    t0 = time.perf_counter()
    checks = validate(
        scenarios=chosen,
        modes=modes,
        seed=not args.no_seed,
        robot=not args.no_robot,
        progress=lambda s: print(f"running {s} ...", file=sys.stderr, flush=True),
    )
    failed = [c for c in checks if c.passed is False]
    if args.json:
        rows = [
            {
                "scenario": c.scenario,
                "mode": c.mode,
                **dataclasses.asdict(c.error),
                "measure": c.measure,
                "tolerance": c.tolerance,
                "passed": c.passed,
            }
            for c in checks
        ]
        print(
            json.dumps({"checks": rows, "failed": len(failed), "wall_s": time.perf_counter() - t0}, indent=1)
        )
    else:
        print(format_table(checks))
    return 1 if failed else 0
