"""The ``posturob-mj`` command line.

Each subcommand is a module of :mod:`posturob_mj.cli` that defines ``NAME``, ``HELP``,
``add_arguments(parser)`` and ``run(args) -> int``; this module only finds them and handles errors:
bad input (a malformed file, an unknown key, a NaN, a missing file, ...) is one line on stderr naming the
field, exit code 2, no traceback and no partial output; a simulation that diverges is one line with the
time it happened, exit code 1.
"""

from __future__ import annotations

import argparse
import importlib
import pkgutil
import sys

from posturob_mj import __version__

__all__ = ["main", "UsageError"]


class UsageError(ValueError):
    """A user's mistake: reported as one line, exit code 2."""


def _parser() -> tuple[argparse.ArgumentParser, dict]:
    parser = argparse.ArgumentParser(
        prog="posturob-mj",
        description="PostuRob II simulation: analytic model, MuJoCo model, perturbation experiments, "
        "analyses and rerun replay.",
    )
    parser.add_argument("--version", action="version", version=f"%(prog)s {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    modules = {}
    for info in sorted(pkgutil.iter_modules(__path__), key=lambda i: i.name):
        mod = importlib.import_module(f"{__name__}.{info.name}")
        p = sub.add_parser(mod.NAME, help=mod.HELP, description=mod.HELP)
        mod.add_arguments(p)
        modules[mod.NAME] = mod
    return parser, modules


def main(argv: list[str] | None = None) -> int:
    """Entry point; returns the exit code."""
    parser, modules = _parser()
    args = parser.parse_args(argv)
    if args.command is None:
        parser.print_help()
        return 2
    from posturob_mj.simulation.trajectory import DivergenceError

    try:
        return int(modules[args.command].run(args) or 0)
    except DivergenceError as err:
        print(f"posturob-mj {args.command}: error: {err}", file=sys.stderr)
        return 1
    except BrokenPipeError:
        # the reader went away (``posturob-mj list | head``): stop quietly, as Unix tools do
        sys.stderr.close()
        return 0
    except (
        ValueError,
        FileNotFoundError,
        FileExistsError,
        IsADirectoryError,
        NotADirectoryError,
        PermissionError,
    ) as err:
        msg = str(err).splitlines()[0] if str(err) else type(err).__name__
        print(f"posturob-mj {args.command}: error: {msg}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"posturob-mj {args.command}: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
