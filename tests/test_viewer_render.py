"""The recordings in rerun's own viewer: each shipped experiment's replay and a live stream's recording,
rendered by ``rerun --screenshot-to`` under Xvfb (software Vulkan, lavapipe), are not blank.

Skipped, saying so, where Xvfb or the viewer is missing. Slow: each render takes 10-20 s of CPU.
"""

from __future__ import annotations

import os
import shutil
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from posturob_mj.experiments.scenario import Scenario, shipped
from posturob_mj.replay.recording import record

pytestmark = pytest.mark.slow

RERUN = Path(sys.executable).with_name("rerun")


@pytest.fixture(scope="module")
def display():
    """A private X display (Xvfb, 1920x1080, 24 bit, Composite), on a number no other X server uses."""
    if shutil.which("Xvfb") is None or not RERUN.exists():
        pytest.skip("Xvfb or the rerun viewer is not installed")
    number = next(n for n in range(120, 200) if not Path(f"/tmp/.X11-unix/X{n}").exists())
    proc = subprocess.Popen(
        ["Xvfb", f":{number}", "-screen", "0", "1920x1080x24", "-extension", "Composite"],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    deadline = time.monotonic() + 20
    while not Path(f"/tmp/.X11-unix/X{number}").exists():
        if time.monotonic() > deadline or proc.poll() is not None:
            proc.kill()
            pytest.skip("Xvfb did not start")
        time.sleep(0.1)
    yield f":{number}"
    proc.send_signal(signal.SIGTERM)
    proc.wait(10)


def render(display: str, rrd: Path, png: Path) -> np.ndarray:
    """The viewer's screenshot of ``rrd`` (1600x900 window), as an (h, w, 3) float array in 0..1."""
    import matplotlib.image

    env = {**os.environ, "DISPLAY": display}
    with socket.socket() as s:  # a port of its own: on rerun's default port another viewer may run,
        s.bind(("127.0.0.1", 0))  # and rerun would hand the file to it instead of opening a window
        port = s.getsockname()[1]
    subprocess.run(
        [str(RERUN), "--port", str(port), "--window-size", "1600x900", "--screenshot-to", str(png), str(rrd)],
        env=env,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
        timeout=300,
        check=True,
    )
    assert png.is_file(), "the viewer wrote no screenshot"
    return matplotlib.image.imread(png)[..., :3]


def assert_not_blank(image: np.ndarray) -> None:
    """The robot's view (left) and the plots (right) both hold drawing: more than 2 % of their pixels
    differ from the panel's background colour by more than 0.1 (the background is one flat colour,
    the drawing a few per cent of the area even for a quiet run)."""
    h, w, _ = image.shape
    for region in (
        image[int(0.08 * h) : int(0.75 * h), : int(0.38 * w)],
        image[int(0.08 * h) :, int(0.42 * w) :],
    ):
        pixels = region.reshape(-1, 3)
        background = np.median(pixels, axis=0)
        drawn = np.abs(pixels - background).max(1) > 0.1
        assert drawn.mean() > 0.02, drawn.mean()


@pytest.mark.parametrize("name", sorted(shipped()))
def test_shipped_recording_renders(name, display, tmp_path):
    result = Scenario.from_toml(shipped()[name]).run()
    rrd = record(list(result.trajectories), tmp_path / f"{name}.rrd")
    assert_not_blank(render(display, rrd, tmp_path / f"{name}.png"))


def test_live_stream_recording_renders(display, tmp_path):
    """A live stream, saved by rerun's own gRPC server, renders like a recording."""
    from test_twin import SHORT, _saving_viewer_server, free_port

    from posturob_mj import cli

    path = tmp_path / "twin_short.toml"
    path.write_text(SHORT.format(duration=2.0))
    port, saved = free_port(), tmp_path / "live.rrd"
    server = _saving_viewer_server(port, saved)
    try:
        code = cli.main(["run", str(path), "--connect", f"127.0.0.1:{port}", "--out", str(tmp_path / "run")])
        assert code == 0
        time.sleep(1.0)  # the server writes what it received
    finally:
        server.send_signal(signal.SIGINT)
        server.wait(30)
    assert_not_blank(render(display, saved, tmp_path / "live.png"))
