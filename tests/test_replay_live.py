"""The live view (``run --connect``): a viewer that is not there costs one warning line and no time,
and what is not delivered is counted, on the console and in ``summary.json``."""

from __future__ import annotations

import io
import json
import signal
import socket
import sys
import time

import pytest
from helpers import free_port, run_cli

from posturob_mj.replay import live
from posturob_mj.replay.live import LiveStream, viewer_reachable


def test_missing_viewer_warns_once_and_costs_no_time(short, tmp_path, capsys):
    port = free_port(socket.SOCK_STREAM)
    assert not viewer_reachable(f"rerun+http://127.0.0.1:{port}/proxy")
    out = tmp_path / "out"
    t0 = time.monotonic()
    rc, _, stderr = run_cli(capsys, "run", short, "--connect", f"127.0.0.1:{port}", "--out", out)
    elapsed = time.monotonic() - t0
    assert rc == 0, stderr
    warning = [line for line in stderr.splitlines() if "no rerun viewer" in line]
    assert len(warning) == 1 and f"127.0.0.1:{port}" in warning[0]
    # The 0.2 s run on its own takes about 1 s here with start-up; 60 s was the old wait for a
    # viewer that never came. 10 s bounds it with room for a loaded machine.
    assert elapsed < 10.0
    live = json.loads((out / "summary.json").read_text())["live_view"]
    assert live["viewer"] is False and live["handed"] > 0 and live["undelivered"] == live["handed"]


def test_a_closed_stream_counts_every_sample_it_could_not_send(tmp_path):
    stream = LiveStream(
        f"rerun+http://127.0.0.1:{free_port(socket.SOCK_STREAM)}/proxy", warn=open(tmp_path / "w", "w")
    )
    assert not stream.active
    stream.close()
    assert stream.summary() == {"handed": 0, "undelivered": 0, "viewer": False}


@pytest.mark.slow
def test_events_are_streamed(tmp_path, capsys, monkeypatch):
    """A push that lifts the heel: the stream carries the run's events as they are found. The stream's
    start-up and close are given minutes, as in test_twin's and test_viewer_render's live tests: on a
    loaded machine its 2 s close dropped the whole stream once (nothing saved); this test is about what
    a stream delivers."""
    from test_twin import _saving_viewer_server, _stored

    from posturob_mj.experiments.scenario import shipped

    monkeypatch.setattr(LiveStream, "START_S", 300.0)
    monkeypatch.setattr(LiveStream, "CLOSE_S", 120.0)

    source = tmp_path / "push.toml"
    source.write_text(shipped()["push_pulses"].read_text().replace("duration_s = 14.0", "duration_s = 10.5"))
    port, saved, out = free_port(), tmp_path / "live.rrd", tmp_path / "run"
    server = _saving_viewer_server(port, saved)
    try:
        rc, _, stderr = run_cli(capsys, "run", source, "--connect", f"127.0.0.1:{port}", "--out", out)
        assert rc == 0, stderr
        time.sleep(1.0)  # the server writes what it received
    finally:
        server.send_signal(signal.SIGINT)
        server.wait(30)
    from posturob_mj.simulation.trajectory import Trajectory

    kinds = {e.kind for e in Trajectory.load_npz(out / "trajectory.npz").events}
    assert "heel_liftoff" in kinds  # the run has events to stream
    live_view = json.loads((out / "summary.json").read_text())["live_view"]
    assert live_view["viewer"] and live_view["handed"] > live_view["undelivered"], live_view
    stored = _stored(saved)
    assert "events/mujoco" in stored and len(stored["events/mujoco"][0]) >= len(kinds)
    assert any(k.startswith("events/mujoco/markers/") for k in stored)


def test_the_runs_layout_replaces_the_one_a_viewer_kept():
    """The stream hands the viewer the run's own layout as its default and makes it the active one: a
    viewer otherwise shows the layout it last had active for the application id (a two-engine one from
    an earlier run, say) in preference to a recording's default."""
    import inspect

    import rerun as rr

    from posturob_mj.replay.blueprint import default_blueprint
    from posturob_mj.replay.live import DEFAULT_VIEWER_URL, _live_layout, _open_viewer

    calls = []

    class Recorder:
        def connect_grpc(self, url, *, default_blueprint=None):
            calls.append(("connect", url, default_blueprint))

        def spawn(self, *, default_blueprint=None):
            calls.append(("spawn", default_blueprint))

        def send_blueprint(self, blueprint, **options):
            calls.append(("send", blueprint, options))

    defaults = {
        k: p.default for k, p in inspect.signature(rr.RecordingStream.send_blueprint).parameters.items()
    }
    blueprint = default_blueprint(_live_layout(("mujoco",), (0.0, 1.0), ("tilt",), "ideal"))
    for spawn in (False, True):
        calls.clear()
        _open_viewer(Recorder(), DEFAULT_VIEWER_URL, spawn, blueprint)
        assert calls[0][-1] is blueprint  # the default layout given on connecting
        kind, sent, options = calls[-1]
        assert kind == "send" and sent is blueprint
        for option in ("make_active", "make_default"):
            assert options.get(option, defaults[option]) is True, option


@pytest.mark.skipif(
    not sys.platform.startswith("linux"), reason="the display check is Linux's (X or Wayland)"
)
def test_spawn_without_a_display_is_one_warning_and_starts_nothing(monkeypatch):
    """``--spawn`` with no display to open a viewer on is one warning line naming the variables, and no
    stream process is started (a viewer started there fails, and the run would wait on it)."""
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    warned = io.StringIO()
    stream = LiveStream(spawn=True, warn=warned)
    assert not stream.active and not hasattr(stream, "_process")
    lines = warned.getvalue().strip().splitlines()
    assert len(lines) == 1 and "DISPLAY" in lines[0] and lines[0].startswith("posturob-mj: warning: ")


@pytest.mark.slow  # the stream's process, a new interpreter that loads rerun: 2.7 s of CPU in all
def test_a_viewer_that_cannot_start_is_one_warning_line_and_does_not_hold_the_run(monkeypatch, capfd):
    """A viewer that cannot be started (here: no ``rerun`` executable to be found) is one warning line
    from the stream's process, no traceback, and the run goes on at once: the stream is inactive and
    every sample handed to it counted as undelivered. The start's time limit is raised to ten minutes,
    so a run held until that limit would show as a hang, not pass."""
    monkeypatch.setenv("DISPLAY", ":99")
    monkeypatch.setenv("PATH", "/nonexistent")
    monkeypatch.setattr(live, "_VIEWER_DIR", "/nonexistent")
    monkeypatch.setattr(LiveStream, "START_S", 600.0)
    stream = LiveStream(spawn=True)
    assert not stream.active and not stream._process.is_alive()
    stream.close()
    err = capfd.readouterr().err
    ours = [line for line in err.strip().splitlines() if line.startswith("posturob-mj")]
    assert "Traceback" not in err, err
    assert len(ours) == 1 and "the live view could not start" in ours[0], err
    assert "Rerun Viewer executable" in ours[0], err
