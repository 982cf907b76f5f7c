"""``posturob-mj schema``: the experiment file's JSON Schema (for editors), or its reference in markdown."""

from __future__ import annotations

import argparse

NAME = "schema"
HELP = "print the experiment file's JSON Schema (for editors), or with --markdown its reference of every key"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--markdown", action="store_true", help="the reference of every key (docs/experiment-files.md)"
    )


def run(args: argparse.Namespace) -> int:
    from posturob_mj.experiments import schema

    print(schema.markdown() if args.markdown else schema.json_text(), end="")
    return 0
