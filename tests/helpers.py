"""Helpers the test modules share: the short scenario, running the command line in-process, the shape
of a refusal. Fixtures built on them are in ``conftest.py``."""

from __future__ import annotations

import ast
import functools
import random
import re
import shutil
import signal
import socket
import subprocess
import textwrap
import time
from pathlib import Path

from posturob_mj import cli


def fuzz_settings(**settings) -> dict:
    """hypothesis settings of the fuzz tests, with ``settings`` added (each test its own
    ``max_examples``): the same inputs every run (derandomized, no example database), no deadline (a run
    of the CLI takes what it takes), and no health check that a slow or filtered generator would fail.
    hypothesis is imported here, not with this module, so that only the fuzz tests' modules load it."""
    from hypothesis import HealthCheck

    return dict(
        deadline=None,
        derandomize=True,
        database=None,
        suppress_health_check=[
            HealthCheck.function_scoped_fixture,
            HealthCheck.too_slow,
            HealthCheck.data_too_large,
            HealthCheck.filter_too_much,
        ],
        **settings,
    )


SHORT = textwrap.dedent("""\
    # a short run for the tests
    name = "short"
    description = "0.2 s of tilt and push"
    duration_s = 0.2
    engine = "{engine}"
    foot = "{foot}"

    [stimulus.tilt]
    type = "sine"
    amplitude_deg = 1.0
    freq_hz = 2.0
    fade_s = 0.05

    [stimulus.push]
    type = "push_pulse"
    amplitude_N = 30.0
    t0_s = 0.05
    duration_s = 0.1

    [outputs]
    decimation = {decimation}
    """)


@functools.cache
def parsed(path: Path) -> ast.Module:
    """The syntax tree of the Python file at ``path``, parsed once per process: the tests that read the
    package's source share it (``tests/test_architecture.py``, ``tests/test_constants.py``). Read it;
    never change it."""
    return ast.parse(path.read_text(encoding="utf-8"), filename=str(path))


def bench_script(name: str):
    """The script ``bench/<name>.py`` as a module (the benchmarks' own runs, tested where they are used)."""
    import importlib.util

    path = Path(__file__).resolve().parents[1] / "bench" / f"{name}.py"
    spec = importlib.util.spec_from_file_location(name, path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def write_short(
    folder: Path, name: str = "short.toml", *, engine="mujoco", foot="contact", decimation=1
) -> Path:
    """Write the short scenario (:data:`SHORT`) as ``folder / name``; return its path."""
    path = Path(folder) / name
    path.write_text(SHORT.format(engine=engine, foot=foot, decimation=decimation))
    return path


def results_of(scenario_text: str, folder: Path, name: str = "scenario.toml") -> Path:
    """Write ``scenario_text`` as ``folder / name``, ``posturob-mj run`` it into ``folder / "results"``
    (which must succeed); return that results folder."""
    scenario = Path(folder) / name
    scenario.write_text(scenario_text)
    assert cli.main(["run", str(scenario), "--out", str(Path(folder) / "results")]) == 0
    return Path(folder) / "results"


def copy_folder(folder: Path, tmp_path: Path) -> Path:
    """A copy of ``folder`` as ``tmp_path / "copy"``, to change without touching the shared one."""
    dest = Path(tmp_path) / "copy"
    shutil.copytree(folder, dest)
    return dest


def run_cli(capsys, *argv) -> tuple[int, str, str]:
    """``posturob-mj ARGV`` in-process: (exit code, stdout, stderr); argparse's exits count as codes."""
    try:
        rc = cli.main([str(a) for a in argv])
    except SystemExit as exc:
        rc = exc.code
    out, err = capsys.readouterr()
    return rc, out, err


def one_line_error(rc: int, err: str, *names) -> None:
    """Exit code 2 and one line on stderr that names each of ``names``, with no traceback."""
    assert rc == 2, err
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert "Traceback" not in err
    for name in names:
        assert str(name) in lines[0], (name, err)


def interruptible() -> None:
    """In a child before it starts: SIGINT's default action, so that the SIGINT the tests stop it with
    works even where this process was started with SIGINT ignored (a non-interactive shell ignores it in
    the commands it runs in the background, and children inherit that)."""
    signal.signal(signal.SIGINT, signal.SIG_DFL)


#: The relative tolerance of a figure a page quotes to 4 significant digits: half a unit of the 4th is
#: 5e-4 of the leading digit's unit; 1e-3 of the value covers it (and the rounding of a leading 1).
QUOTED_REL = 1e-3

#: The relative tolerance of a fit's recorded errors against the errors of its recorded parameters on a
#: fresh evaluator. The search's evaluator answered from form-cache models built at other gains of its
#: path; a DEC's linear form is central differences through its law, and such a model agrees with the
#: direct form to the cache's check, 1e-6 of each matrix's largest entry (``analysis/form_cache.py``),
#: which the loop's FRF near its resonance amplifies: up to 1.3e-5 relative in the errors (measured on the
#: fits with no integral: the eyes-closed DEC mean 1.2e-6, two DEC half-means 1.3e-5; the independent
#: channel's, whose form is exact, not at all).
SEARCH_REL = 5e-5


def quoted_section(page: str, name: str) -> str:
    """``page``'s text from its first mention of ``name`` (a file it quotes) to the next bold heading or
    section (``\n**`` or ``\n## ``), or to its end."""
    assert name in page, f"the page does not show {name}"
    start = page.index(name)
    ends = [i for i in (page.find("\n**", start), page.find("\n## ", start)) if i > 0]
    return page[start : min(ends) if ends else len(page)]


def table_row(section: str, first: str) -> list[str]:
    """The cells of the Markdown table row of ``section`` whose first cell is ``first``."""
    for line in section.splitlines():
        cells = [c.strip() for c in line.strip().strip("|").split("|")]
        if cells and cells[0] == first:
            return cells
    raise AssertionError(f"no row {first!r} in: {section[:80]}...")


def numbers_in(cell: str) -> list[float]:
    """The decimal numbers written in ``cell``, in order."""
    return [float(x) for x in re.findall(r"-?\d+(?:\.\d+)?(?:e[+-]?\d+)?", cell)]


def free_port(kind: int = socket.SOCK_DGRAM) -> int:
    """A loopback port free for sockets of ``kind`` (UDP by default; ``socket.SOCK_STREAM`` for TCP):
    bound, then released, so nothing listens on it when it is returned."""
    with socket.socket(socket.AF_INET, kind) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def private_loopback() -> str:
    """A loopback address of its own in 127.0.0.0/8 (Linux answers on all of it): a twin bound there
    gets no datagram another test sends to 127.0.0.1, such as a flood or a client still sending to a
    port that has since been freed and bound again by this twin."""
    return "127.{}.{}.{}".format(*random.SystemRandom().choices(range(1, 255), k=3))


def listening(argv: list[str], port: int, timeout_s: float) -> subprocess.Popen | None:
    """``argv`` started (quiet, interruptible) and returned once something accepts TCP connections on
    ``port`` of the loopback; ``None``, the process killed, if nothing does within ``timeout_s`` or the
    process ends first."""
    proc = subprocess.Popen(
        argv, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, preexec_fn=interruptible
    )
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline and proc.poll() is None:
        with socket.socket() as s:
            if s.connect_ex(("127.0.0.1", port)) == 0:
                return proc
        time.sleep(0.1)
    proc.kill()
    proc.wait()
    return None


#: The kinds of series a run's plots entity holds per panel (``posturob_mj.replay.columns.series_field``).
SERIES_KINDS = ("value", "measured", "command")


def plotted_series(column) -> dict:
    """The series of a run's plots entity, from its ``series`` component's column (a list of one struct
    per row, a field per panel and kind): ``"<panel key>:<kind>"`` -> (instances per row (n,), every
    instance's value, flat (n * k,)). A field no panel of ``panels.PANELS`` names fails the test."""
    import numpy as np

    from posturob_mj.replay.columns import series_field
    from posturob_mj.replay.panels import PANELS

    names = {series_field(p.key, kind): f"{p.key}:{kind}" for p in PANELS for kind in SERIES_KINDS}
    assert np.all(np.diff(column.offsets.to_numpy()) == 1), "expected one struct per row"
    struct = column.flatten()
    out = {}
    for i, field in enumerate(struct.type):
        child = struct.field(i)  # fixed_size_list<double>[k]
        k = child.type.list_size
        out[names[field.name]] = (np.full(len(child), k), child.flatten().to_numpy())
    return out


def series_name(selector: str) -> str:
    """``"<panel key>:<kind>"`` of the series a plot's selector (``.<field>[]``) picks."""
    from posturob_mj.replay.columns import series_selector
    from posturob_mj.replay.panels import PANELS

    names = {series_selector(p.key, kind): f"{p.key}:{kind}" for p in PANELS for kind in SERIES_KINDS}
    return names[selector]
