"""``posturob-mj list``: the shipped experiments, each with its one-line description."""

from __future__ import annotations

import argparse

from posturob_mj.experiments.scenario import SCENARIO_DIR, Scenario, shipped

NAME = "list"
HELP = "list the shipped experiments with their descriptions"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--paths", action="store_true", help="also show each experiment's file")


def run(args: argparse.Namespace) -> int:
    files = shipped()
    if not files:
        raise ValueError(f"{SCENARIO_DIR}: no shipped experiments found")
    width = max(len(n) for n in files)
    for name, path in files.items():
        s = Scenario.from_toml(path)
        extra = f"  [{path}]" if args.paths else ""
        print(f"{name:<{width}}  {s.engine:<8} {s.duration_s:>7g} s  {s.description}{extra}")
    return 0
