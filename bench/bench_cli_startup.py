"""Benchmark: start-up time of ``posturob-mj --help`` and ``posturob-mj list`` against ``python -c pass``.

Each command loads only the modules it needs, and only inside its ``run()``: the parser is built from
light modules, so that asking for help or the list of experiments does not load MuJoCo, rerun, SciPy or
matplotlib. Target: each under 0.3 s of wall time. The ratio to a bare interpreter start
(``python -c pass``) is printed beside it; it measures the package's own share of the start-up.

Every command is started ``--repeat`` times, alternating, and the best of each is compared (the best is
the least disturbed by other processes on a shared machine).

Run: ``python bench/bench_cli_startup.py [--repeat 15]``; exit code 1 on FAIL.
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import time
from pathlib import Path

TARGET_S = 0.3

#: The ``posturob-mj`` command line started by the interpreter running this script.
ENTRY = [sys.executable, "-c", "import sys; from posturob_mj.cli import main; sys.exit(main())"]

COMMANDS = {
    "python -c pass": [sys.executable, "-c", "pass"],
    "posturob-mj --help": [*ENTRY, "--help"],
    "posturob-mj list": [*ENTRY, "list"],
}


def _wall_s(cmd: list[str]) -> float:
    t0 = time.perf_counter()
    subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL, cwd=Path(__file__).resolve().parent)
    return time.perf_counter() - t0


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=15, help="starts of each command (best one kept)")
    args = parser.parse_args(argv)
    times: dict[str, list[float]] = {name: [] for name in COMMANDS}
    for _ in range(args.repeat):
        for name, cmd in COMMANDS.items():
            times[name].append(_wall_s(cmd))
    bare = min(times["python -c pass"])
    ok = True
    print(f"{'command':<22} {'best [s]':>9} {'median [s]':>11} {'x python -c pass':>17}  target")
    for name, t in times.items():
        best, median = min(t), sorted(t)[len(t) // 2]
        target = "" if name == "python -c pass" else f"< {TARGET_S} s"
        passed = name == "python -c pass" or best < TARGET_S
        ok &= passed
        verdict = "" if not target else ("PASS" if passed else "FAIL")
        print(f"{name:<22} {best:>9.3f} {median:>11.3f} {best / bare:>17.1f}  {target} {verdict}")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
