"""``posturob-mj list``: the shipped experiments, each with its one-line description."""

from __future__ import annotations

import argparse

from posturob_mj.experiments.catalog import SCENARIO_DIR, heading, shipped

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
        h = heading(path)
        extra = f"  [{path}]" if args.paths else ""
        print(f"{name:<{width}}  {h['engine']:<8} {h['duration_s']:>7g} s  {h['description']}{extra}")
    return 0
