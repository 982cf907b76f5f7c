"""``posturob-mj replay RESULTS -o run.rrd``: write the rerun recording of a run already made.

``RESULTS`` is a results folder (``posturob-mj run`` writes one) holding ``trajectory.npz`` and, for engine
``both``, ``trajectory_analytic.npz``; or one ``.npz`` file written by :meth:`Trajectory.save_npz`. Both
records of a folder go in, side by side (:func:`posturob_mj.replay.recording.record`). Open the result with
``rerun run.rrd``.

Exit codes: 0 written; 2 bad input (no such folder or file, not a trajectory file, an existing output
without ``--force``, an output name not ending in ``.rrd``, a bad ``--pose-stride``).
"""

from __future__ import annotations

import argparse
from pathlib import Path

from posturob_mj.simulation.trajectory import Trajectory

NAME = "replay"
HELP = "write a rerun recording (.rrd) of a results folder or a trajectory .npz, both engines side by side"

#: The trajectory files of a results folder, in recording order (the first is the reference of the
#: recorded differences).
TRAJECTORY_FILES = ("trajectory.npz", "trajectory_analytic.npz")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "results",
        metavar="RESULTS",
        type=Path,
        help="results folder holding trajectory.npz (and trajectory_analytic.npz), or a trajectory .npz file",
    )
    parser.add_argument(
        "-o",
        "--output",
        metavar="RUN.rrd",
        type=Path,
        required=True,
        help="the recording to write (open it with `rerun RUN.rrd`)",
    )
    parser.add_argument("--force", action="store_true", help="replace an existing recording")
    parser.add_argument(
        "--pose-stride",
        metavar="N",
        type=int,
        default=1,
        help="record the 3D poses at every N-th sample (default 1; the plots keep every sample)",
    )


def _load(path: Path) -> Trajectory:
    """One trajectory file; any failure to read it is one ValueError naming the file."""
    return Trajectory.load_npz(path)


def load_results(results: str | Path) -> list[Trajectory]:
    """The trajectories of a results folder (:data:`TRAJECTORY_FILES` present), or of one ``.npz``.

    Raises
    ------
    FileNotFoundError
        If ``results`` does not exist, or a folder holds no ``trajectory.npz``.
    ValueError
        If a file is not a trajectory file.
    """
    results = Path(results)
    if results.is_dir():
        first = results / TRAJECTORY_FILES[0]
        if not first.is_file():
            raise FileNotFoundError(
                f"{results}: expected {TRAJECTORY_FILES[0]} in the results folder; found none"
            )
        return [_load(results / n) for n in TRAJECTORY_FILES if (results / n).is_file()]
    if not results.exists():
        raise FileNotFoundError(f"{results}: no such results folder or trajectory file")
    if results.suffix != ".npz":
        raise ValueError(f"{results}: expected a results folder or a trajectory .npz file")
    return [_load(results)]


def run(args: argparse.Namespace) -> int:
    from posturob_mj.replay.recording import record  # rerun is imported only by this command

    out = Path(args.output)
    if out.is_dir():
        raise IsADirectoryError(f"{out}: is a folder; name the recording to write, e.g. {out / 'replay.rrd'}")
    if out.exists() and not args.force:  # before reading anything
        raise FileExistsError(f"{out}: exists; use --force to replace it")
    if args.pose_stride < 1:
        raise ValueError(f"--pose-stride: expected a whole number >= 1, got {args.pose_stride}")
    trajectories = load_results(args.results)
    path = record(trajectories, out, overwrite=args.force, pose_stride=args.pose_stride)
    runs = ", ".join(f"{t.meta.get('engine', 'run')} {len(t)} samples" for t in trajectories)
    print(f"wrote {path} ({runs}); open it with: rerun {path}")
    return 0
