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


class _LazyChoices:
    """Choices of an option looked up only when needed (help or parsing), because the modules that
    define them load MuJoCo, and the command line should start fast."""

    def __init__(self, load):
        self._load = load

    def __iter__(self):
        return iter(self._load())

    def __contains__(self, name) -> bool:
        return name in self._load()


def _scenario_names() -> list[str]:
    from posturob_mj.simulation.validate import SCENARIOS

    return [sc.name for sc in SCENARIOS]


def _foot_modes() -> tuple[str, ...]:
    from posturob_mj.physics.mjcf import FOOT_MODES

    return FOOT_MODES


def add_arguments(parser) -> None:
    parser.add_argument("--json", action="store_true", help="print the results as JSON instead of tables")
    parser.add_argument("--list", action="store_true", help="list the scenarios with their descriptions")
    parser.add_argument(
        "--scenario",
        action="append",
        metavar="NAME",
        choices=_LazyChoices(_scenario_names),
        help="run only this scenario (repeatable; one of %(choices)s); default all",
    )
    parser.add_argument(
        "--foot",
        action="append",
        metavar="MODE",
        choices=_LazyChoices(_foot_modes),
        help="foot mode (repeatable; one of %(choices)s); default all",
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

    if args.list:
        width = max(len(sc.name) for sc in SCENARIOS)
        for sc in SCENARIOS:
            print(f"{sc.name:<{width}}  {sc.description}")
        return 0
    chosen = SCENARIOS
    if args.scenario:
        chosen = tuple(sc for sc in SCENARIOS if sc.name in args.scenario)
    modes = tuple(args.foot) if args.foot else _foot_modes()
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
