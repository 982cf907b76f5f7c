"""Tests of the twin in the loop (:mod:`posturob_mj.twin`, ``posturob-mj serve``): the datagram layout,
lockstep against ``run`` bit for bit, the result folder, and the faults of a real loop."""

from __future__ import annotations

import dataclasses
import json
import math
import signal
import socket
import struct
import subprocess
import sys
import textwrap
import threading
import time
import warnings
from pathlib import Path

import numpy as np
import pytest
from helpers import free_port, listening, private_loopback

from posturob_mj import cli
from posturob_mj.control.controllers import Controller, Law, SampledLoop
from posturob_mj.control.independent_channel import IndependentChannel
from posturob_mj.experiments.scenario import Scenario
from posturob_mj.physics.parameters import Parameters
from posturob_mj.simulation import analytic_engine, mujoco_engine, trajectory
from posturob_mj.simulation.trajectory import SIGNALS, Trajectory
from posturob_mj.stimuli.disturbance import Disturbance
from posturob_mj.stimuli.waveforms import Sine
from posturob_mj.twin import client, pacing, polling, protocol, server

SHORT = textwrap.dedent("""\
    name = "twin_short"
    duration_s = {duration}
    [stimulus.tilt]
    type = "sine"
    amplitude_deg = 1.0
    freq_hz = 1.0
    fade_s = 0.1
    [stimulus.push]
    type = "push_pulse"
    amplitude_N = 40.0
    t0_s = 0.2
    duration_s = 0.2
    [controller]
    type = "joint_pd"
    sensory_delay_s = 0.003
    motor_delay_s = 0.002
    passive_damping = [10.0, 2.0]
    """)


@pytest.fixture
def twin_experiment(tmp_path):
    """A 0.6 s MuJoCo experiment (tilt and push) with a sampled joint PD: 3 + 2 ms delays, a passive path."""
    path = tmp_path / "twin_short.toml"
    path.write_text(SHORT.format(duration=0.6))
    return path


def serve_in_thread(scenario, config, **serving):
    """``server.serve`` in a thread (``serving``: its other arguments); returns (thread, its result box,
    the bound address). A twin on the default address is bound to a private loopback address instead,
    so that its drop counts are of this test's datagrams alone."""
    if config.bind == server.ServeConfig.bind:
        config = dataclasses.replace(config, bind=private_loopback())
    box, ready = {}, threading.Event()

    def on_ready(remote):
        box["remote"] = remote
        ready.set()

    def target():
        try:
            box["result"] = server.serve(scenario, config, on_ready=on_ready, **serving)
        except BaseException as err:  # reported by the test
            box["error"] = err
            ready.set()

    th = threading.Thread(target=target, daemon=True)
    th.start()
    assert ready.wait(30)
    return th, box, box["remote"].address


def test_layout_is_fixed():
    """The documented offsets and sizes, and a round trip of both datagrams."""
    assert (protocol.STATE_SIZE, protocol.COMMAND_SIZE) == (176, 32)
    y = np.arange(10.0)
    data = protocol.pack_state(7, protocol.FLAG_FALLBACK, 100, 0.007, 0.001, y, 0.25, np.arange(6.0) + 20)
    assert data[:4] == b"PR2S" and struct.unpack_from("<I", data, 4)[0] == protocol.VERSION
    assert struct.unpack_from("<4I", data, 8) == (7, protocol.FLAG_FALLBACK, 100, 0)
    assert struct.unpack_from("<2d", data, 24) == (0.007, 0.001)
    assert struct.unpack_from("<10d", data, 40) == tuple(y)
    assert struct.unpack_from("<d", data, 120)[0] == 0.25
    assert struct.unpack_from("<6d", data, 128) == tuple(np.arange(6.0) + 20)
    s = protocol.unpack_state(data)
    assert (s.seq, s.n_samples, s.theta1_rad, s.final) == (7, 100, 0.25, False)
    c = protocol.pack_command(9, -1.5, 2.5)
    assert c == b"PR2C" + struct.pack("<3I2d", 1, 9, 0, -1.5, 2.5)
    assert protocol.parse_command(c) == protocol.Command(9, -1.5, 2.5)


@pytest.mark.parametrize(
    "data, reason",
    [
        (b"", "malformed"),
        (b"PR2C" + bytes(27), "malformed"),
        (b"XXXX" + struct.pack("<3I2d", 1, 0, 0, 0.0, 0.0), "malformed"),
        (b"PR2C" + struct.pack("<3I2d", 2, 0, 0, 0.0, 0.0), "malformed"),
        (protocol.pack_command(0, 0.0, 0.0) + b"\0", "oversized"),
        (protocol.pack_command(0, float("nan"), 0.0), "nonfinite"),
        (protocol.pack_command(0, 0.0, float("-inf")), "nonfinite"),
    ],
    ids=["empty", "short", "magic", "version", "long", "nan", "inf"],
)
def test_bad_commands_are_named(data, reason):
    assert protocol.parse_command(data) == reason


def test_law_ahead_gives_the_same_torques():
    """SampledLoop.ahead (the client computes the next step's delayed law while the twin steps) calls
    the law with the same inputs in the same order: the torques are bit-identical to those without it,
    for a law with state (the independent channel's filter and integrator) and a passive path."""
    ctrl = IndependentChannel(sensory_delay_s=0.003, motor_delay_s=0.002, passive_stiffness=(30.0, 5.0))
    rng = np.random.default_rng(3)
    Y, theta1 = rng.normal(0.0, 0.1, (40, 10)), rng.normal(0.0, 0.01, 40)
    Y[:, 6] += 9.81  # the accelerometer sees gravity
    runs = []
    for ahead in (False, True):
        loop = SampledLoop(ctrl, 41, 0.001, Y[0], theta1[0], params=Parameters())
        tau = []
        for k in range(40):
            tau.append(loop.torque(k))
            if ahead:  # as the client does: before sample k is known
                assert loop.ahead(k + 1)
            loop.observe(k, Y[k], theta1[k])
        runs.append(np.array(tau))
    assert np.array_equal(runs[0], runs[1])


@pytest.mark.parametrize("engine", ["analytic", "mujoco"])
def test_paced_sends_each_state_before_the_bookkeeping(engine):
    """The twin's loop (twin.pacing.paced) sends step k + 1's state (``prepare``) as soon as sample k
    exists, before the sample's bookkeeping (``record``), with the inputs that step k + 1's torques call
    then sees: each once, in order."""
    calls = []

    class Outside(Controller, Law):  # as RemoteController: its own law, no delays
        def law(self, params, dt):
            self.dt = dt
            return self

        def torques(self, t, y, theta1):
            calls.append(("torques", round(t / self.dt), tuple(y), float(theta1)))
            return np.zeros(2)

        def prepare(self, t, y, theta1):
            calls.append(("prepare", round(t / self.dt), tuple(y), float(theta1)))

        def start(self):
            calls.append(("start",))

        def slack_s(self):
            return math.inf

    outside = Outside()

    def spied(run):
        record = run.record
        run.record = lambda k: calls.append(("record", k)) or record(k)
        return pacing.paced(outside)(run)

    tilt = Disturbance(tilt=Sine(amplitude=math.radians(1.0), freq_hz=1.0))
    if engine == "analytic":
        traj = analytic_engine.simulate(disturbance=tilt, controller=outside, duration_s=0.02, drive=spied)
    else:
        traj = mujoco_engine.Engine(foot="rigid").run(tilt, outside, duration_s=0.02, drive=spied)
    n = len(traj)
    # told once that the loop starts: after the engine's making asked for the first command
    assert calls.count(("start",)) == 1 and calls.index(("start",)) == 1, calls[:3]
    torques = [c[1:] for c in calls if c[0] == "torques"][2:]  # the first command and step 0: y_init
    prepared = [c[1:] for c in calls if c[0] == "prepare"]
    assert prepared[:-1] == torques and len(prepared) == n  # the last: step n, beyond the run
    for k in range(1, n):
        sent = calls.index(("prepare", *prepared[k - 1]))
        assert calls[sent + 1] == ("record", k - 1)


def test_paced_splits_mujocos_euler_step_and_stays_run_bit_for_bit(monkeypatch):
    """The twin's loop computes the part of MuJoCo's step that the command does not change
    (``MujocoRun.begin``: ``mj_step1``) before asking for the command, and the rest after
    (``step_begun``: ``mj_step2``): with the contact foot's Euler integrator every step but the last
    sample is split, across a push and record pieces, and the record is that of ``run``'s loop (whole
    ``mj_step``s), every array bit for bit. With RK4 (the rigid foot) nothing is split."""
    from posturob_mj.simulation.mujoco_run import MujocoRun
    from posturob_mj.stimuli.pushes import PushPulse

    class Outside(Controller, Law):  # a PD on the sample, as the outside controller's answers
        def law(self, params, dt):
            return self

        def torques(self, t, y, theta1):
            return (-800.0 * y[0] - 200.0 * y[2], -400.0 * y[1] - 60.0 * y[3])

        def prepare(self, t, y, theta1):
            pass

        def start(self):
            pass

        def slack_s(self):
            return math.inf

    split = []  # (k, whether step k was split) of each call

    def spied(run, k):
        split.append((k, begin(run, k)))
        return split[-1][1]

    begin = MujocoRun.begin
    monkeypatch.setattr(MujocoRun, "begin", spied)
    monkeypatch.setattr(trajectory, "CHUNK_ROWS", 64)  # 301 samples: 5 pieces
    disturbance = Disturbance(
        tilt=Sine(amplitude=math.radians(1.0), freq_hz=1.0),
        push=PushPulse(amplitude_N=40.0, t0=0.1, duration_s=0.05),
    )
    for foot in ("contact", "rigid"):
        split.clear()
        served = mujoco_engine.Engine(foot=foot).run(
            disturbance, Outside(), duration_s=0.3, drive=pacing.paced(Outside())
        )
        reference = mujoco_engine.Engine(foot=foot).run(disturbance, Outside(), duration_s=0.3)
        for name in SIGNALS:
            a, b = np.asarray(getattr(reference, name)), np.asarray(getattr(served, name))
            assert a.shape == b.shape and np.array_equal(a, b, equal_nan=True), (foot, name)
        # asked for every step after the first; split where Euler, but the last sample (no step)
        euler = foot == "contact"
        assert split == [(k, euler and k < 300) for k in range(1, 301)], foot


def test_lockstep_is_run_bit_for_bit(twin_experiment, exchange, monkeypatch):
    """serve --lockstep driven by the Python client with JointPD (sensory and motor delays, a passive
    path) gives the trajectory of ``run`` with the same controller, every array bit-identical. With the
    compiled exchange every step but step 0 (its command comes while the engine is made), the pushed
    steps and the last sample goes in a compiled call, up to ``SPAN_STEPS`` consecutive ones a call; on
    the Python path none does."""
    from posturob_mj.simulation.mujoco_run import pushed_steps

    calls = record_exchanges(monkeypatch)
    scenario = Scenario.from_toml(twin_experiment)
    reference = scenario.run().trajectory
    th, box, address = serve_in_thread(scenario, server.ServeConfig(port=0, lockstep=True, timeout_s=20))
    steps = client.drive(scenario.controller.build(), scenario.params, address)
    th.join(30)
    assert "error" not in box, box.get("error")
    served, twin = box["result"]
    assert steps == scenario.n_steps + 1 == twin["commands_received"]
    for name in SIGNALS:
        a, b = np.asarray(getattr(reference, name)), np.asarray(getattr(served.trajectory, name))
        assert a.shape == b.shape and np.array_equal(a, b, equal_nan=True), name
    assert served.trajectory.meta["controller"] == "remote"
    assert twin["dropped"] == dict.fromkeys(protocol.DROP_REASONS, 0)
    t = np.arange(scenario.n_steps + 1) * scenario.dt_s
    pushed = pushed_steps(scenario.disturbance.force_held(t, scenario.dt_s), 0.0, 0)
    assert 0 < np.count_nonzero(pushed) < 400  # (the push: 0.2 s and the step after it)
    unpushed = [k for k in range(1, scenario.n_steps) if not pushed[k]]
    spans = [(k, last) for k, done, last in calls if done == pacing.TAKEN]
    # each run of unpushed steps in calls of SPAN_STEPS, the rest of it in the last
    assert spans == (runs_cut(unpushed, pacing.SPAN_STEPS) if exchange == "compiled" else [])


def record_exchanges(monkeypatch) -> list:
    """Record every call of ``RemoteController.exchange`` from now on: ``(k, what it did, the last step
    it took)`` (``k`` unless ``TAKEN``)."""
    calls, exchange = [], server.RemoteController.exchange

    def recorded(remote, k, *step):
        done = exchange(remote, k, *step)
        calls.append((k, done, remote.observed[0] if done == pacing.TAKEN else k))
        return done

    monkeypatch.setattr(server.RemoteController, "exchange", recorded)
    return calls


def runs_cut(steps: list, most: int) -> list:
    """The runs of consecutive numbers in ``steps`` (increasing) cut into pieces of ``most``, the rest of
    each run in its last: ``[(first, last)]``."""
    cut = []
    for k in steps:
        if cut and cut[-1][1] == k - 1 and cut[-1][1] - cut[-1][0] + 1 < most:
            cut[-1] = (cut[-1][0], k)
        else:
            cut.append((k, k))
    return cut


@pytest.mark.slow
@pytest.mark.parametrize("engine", ["mujoco", "analytic"])
def test_a_served_run_records_in_pieces_to_disk(engine, tmp_path, monkeypatch):
    """serve's record_to: the served run (lockstep, in pieces of 300 samples) is recorded piece by piece
    into the folder, as run records, and is ``run``'s record bit for bit; the twin keeps no real-time
    timings per step (no clock in lockstep)."""
    path = tmp_path / "twin_disk.toml"
    path.write_text(f'engine = "{engine}"\n' + SHORT.format(duration=1.0))
    scenario = Scenario.from_toml(path)
    reference = scenario.run().trajectory
    monkeypatch.setattr(trajectory, "CHUNK_ROWS", 300)  # 1001 samples: 4 pieces
    config = server.ServeConfig(port=0, lockstep=True, timeout_s=20)
    th, box, address = serve_in_thread(scenario, config, record_to=tmp_path / "record")
    client.drive(scenario.controller.build(), scenario.params, address, timeout_s=20)
    th.join(30)
    assert "error" not in box, box.get("error")
    served = box["result"][0].trajectory
    assert served.files and (tmp_path / "record" / "outputs.npy").is_file()  # a view of the files
    # the real-time timings per step, which lockstep has none of, hold no memory per step
    remote = box["remote"]
    assert remote.lateness_s.strides == remote.woke_late_s.strides == (0,)
    for name in SIGNALS:
        a, b = np.asarray(getattr(reference, name)), np.asarray(getattr(served, name))
        assert a.shape == b.shape and np.array_equal(a, b, equal_nan=True), name


def _huge_pages_off() -> bool:
    """Whether this process's transparent huge pages are off (Linux ``prctl(PR_GET_THP_DISABLE)``)."""
    import ctypes

    return bool(ctypes.CDLL(None).prctl(pacing._PR_GET_THP_DISABLE, 0, 0, 0, 0))


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="transparent huge pages are Linux's")
def test_a_real_time_served_run_has_no_huge_pages_and_gets_them_back(tmp_path):
    """A huge page's first write zero-fills 2 MB in the step that makes it (2 to 3 ms late steps, one
    page fault each, in bench_twin.py's trial): a real-time served run turns them off for its steps, and
    the process's setting is as before once it has ended; lockstep leaves them alone."""
    path = tmp_path / "twin_pages.toml"
    path.write_text(SHORT.format(duration=0.1))
    scenario = Scenario.from_toml(path)
    before = pacing.small_pages(False)  # huge pages allowed, as a process starts
    try:
        for lockstep in (False, True):
            seen = []
            config = server.ServeConfig(port=0, lockstep=lockstep, timeout_s=5)
            th, box, address = serve_in_thread(
                scenario, config, progress=lambda _f, seen=seen: seen.append(_huge_pages_off())
            )
            client.drive(scenario.controller.build(), scenario.params, address, timeout_s=10)
            th.join(30)
            assert "error" not in box, box.get("error")
            assert set(seen) == {not lockstep}, (lockstep, seen)
            assert not _huge_pages_off()
    finally:
        pacing.small_pages(bool(before))


@pytest.mark.parametrize("engine", ["mujoco", "analytic"])
def test_the_real_time_schedule_starts_with_the_loop_not_while_the_engine_is_made(
    engine, tmp_path, monkeypatch
):
    """The sampled loop asks for step 0's command while the engine is being made; what the making does
    after that (here 0.3 s more, put in front of the driver) must not make the first steps late: the
    schedule starts when the loop does. Before, step 0 was as late as the making took (0.3 s here; 17 to
    40 ms in bench_twin.py's trial) and the next ~40 steps late behind it."""
    path = tmp_path / "twin_start.toml"
    path.write_text(f'engine = "{engine}"\n' + SHORT.format(duration=0.2))
    scenario = Scenario.from_toml(path)
    paced = server.pacing.paced

    def slow_start(remote, **kw):
        drive = paced(remote, **kw)

        def later(run):
            time.sleep(0.3)
            return drive(run)

        return later

    monkeypatch.setattr(server.pacing, "paced", slow_start)
    th, box, address = serve_in_thread(scenario, server.ServeConfig(port=0, timeout_s=5))
    client.drive(scenario.controller.build(), scenario.params, address, timeout_s=10)
    th.join(30)
    assert "error" not in box, box.get("error")
    # step 0 late by less than a third of the 0.3 s put before the loop: a loaded machine can delay a
    # step by tens of milliseconds, never by the whole 0.3 s but through this
    assert box["remote"].lateness_s[0] < 0.1, box["remote"].lateness_s[:3]


@pytest.mark.slow
@pytest.mark.parametrize("engine", ["mujoco", "analytic"])
def test_real_time_across_piece_boundaries_records_its_torques(engine, tmp_path, monkeypatch):
    """A real-time served run in pieces of 300 samples (a piece boundary's work done in slices after the
    steps, twin/pacing.py) records what a run in one piece computes from the torques
    the twin applied, every array bit for bit (which commands came in time depends on the machine's
    load; what the engine made of them must not depend on the pieces or the slices)."""
    path = tmp_path / "twin_pieces.toml"
    path.write_text(f'engine = "{engine}"\n' + SHORT.format(duration=1.0))
    scenario = Scenario.from_toml(path)
    monkeypatch.setattr(trajectory, "CHUNK_ROWS", 300)  # 1001 samples: 4 pieces, 3 boundaries
    th, box, address = serve_in_thread(scenario, server.ServeConfig(port=0, timeout_s=5))
    steps = client.drive(scenario.controller.build(), scenario.params, address, timeout_s=10)
    th.join(30)
    assert "error" not in box, box.get("error")
    served, twin = box["result"]
    assert steps == scenario.n_steps + 1 and twin["stopped"] is None and twin["mode"] == "real_time"
    monkeypatch.undo()
    remote = box["remote"]
    reference = scenario.run(controller=lambda: remote.replayer(scenario.n_steps)).trajectory
    for name in SIGNALS:
        a, b = np.asarray(getattr(reference, name)), np.asarray(getattr(served.trajectory, name))
        assert a.shape == b.shape and np.array_equal(a, b, equal_nan=True), name


def watch_the_boundary_work(monkeypatch, run_class) -> dict:
    """Count, in every run of ``run_class`` from now on, the slices of its piece boundaries' work (each
    resumption of the generators ``_prepare`` and ``_record_piece`` queue): ``in_work``, those done by a
    ``work()`` call; ``at_finish``, those ``finish`` did; ``outside``, those done anywhere else (a
    ``record`` that made a piece's inputs at once); ``most``, the most ``work()`` calls between two
    ``record`` calls, i.e. between two steps; ``samples``, the samples ``record`` was called for, in order."""
    seen = {"in_work": 0, "at_finish": 0, "outside": 0, "most": 0, "samples": []}
    seen.update(working=False, finishing=False)
    between = [0]

    def counted(gen_fn):
        def gen(self, *args):
            inner = gen_fn(self, *args)
            while True:  # each resumption runs one slice, in the context of its caller
                if seen["working"]:
                    seen["in_work"] += 1
                elif seen["finishing"]:
                    seen["at_finish"] += 1
                else:
                    seen["outside"] += 1
                try:
                    got = next(inner)
                except StopIteration:
                    return
                yield got

        return gen

    work, record, finish = run_class.work, run_class.record, run_class.finish

    def watched_work(self):
        seen["working"] = True
        try:
            return work(self)
        finally:
            seen["working"] = False
            between[0] += 1

    def watched_record(self, k):
        seen["most"] = max(seen["most"], between[0])
        between[0] = 0
        seen["samples"].append(k)
        return record(self, k)

    def watched_finish(self):
        seen["finishing"] = True
        return finish(self)

    for name in ("_prepare", "_record_piece"):
        monkeypatch.setattr(run_class, name, counted(getattr(run_class, name)))
    monkeypatch.setattr(run_class, "work", watched_work)
    monkeypatch.setattr(run_class, "record", watched_record)
    monkeypatch.setattr(run_class, "finish", watched_finish)
    return seen


@pytest.mark.slow
@pytest.mark.parametrize("lockstep", [False, True], ids=["real_time", "lockstep"])
@pytest.mark.parametrize("engine", ["mujoco", "analytic"])
def test_a_served_runs_boundary_work_is_one_slice_after_a_step(engine, lockstep, tmp_path, monkeypatch):
    """A served run in pieces of 300 samples and slices of 50 (3 boundaries, each 13 slices of work on
    MuJoCo, 12 on the analytic model): every slice of a boundary's work is done by the run's ``work``
    after a step, at most one between two steps, none by ``record`` (a piece begun before its inputs were
    made), in real time and in lockstep, on both engines; in lockstep with the compiled exchange, the
    steps that no work waits for still go several a call. The record is what ``run`` computes from the
    torques the twin applied, bit for bit."""
    from posturob_mj.simulation.analytic_run import AnalyticRun
    from posturob_mj.simulation.mujoco_run import MujocoRun

    path = tmp_path / "twin_slices.toml"
    path.write_text(f'engine = "{engine}"\n' + SHORT.format(duration=1.0))
    scenario = Scenario.from_toml(path)
    monkeypatch.setattr(trajectory, "CHUNK_ROWS", 300)  # 1001 samples: 4 pieces, 3 boundaries
    monkeypatch.setattr(pacing, "SLICE_ROWS", 50)
    seen = watch_the_boundary_work(monkeypatch, MujocoRun if engine == "mujoco" else AnalyticRun)
    config = server.ServeConfig(port=0, lockstep=lockstep, timeout_s=5)
    th, box, address = serve_in_thread(scenario, config)
    steps = client.drive(scenario.controller.build(), scenario.params, address, timeout_s=10)
    th.join(30)
    assert "error" not in box, box.get("error")
    served, twin = box["result"]
    assert steps == scenario.n_steps + 1 and twin["stopped"] is None
    # Slices per boundary: the record's ceil(300 / 50) = 6 and the next piece's inputs' 6 (MuJoCo: and
    # its pushed steps' 1), for 3 boundaries and the second piece's inputs at the start; the last
    # piece's record is finish's. So at least 3 x 12 in work() in lockstep, which waits for each command
    # after its step's work. In real time a step's work is done only in its slack: on a loaded machine
    # the last boundary's slices can be left to finish (33 in work() at load 6), never to record.
    done = seen["in_work"] + (0 if lockstep else seen["at_finish"])
    assert done >= 36, (seen["in_work"], seen["at_finish"])
    # In real time a slice waits for 0.6 ms of slack before the next step, which 12 of the 300 steps
    # of a piece leave even on a loaded machine (a missed deadline is a step late, not 300).
    assert seen["outside"] == 0 and seen["most"] <= 1, (seen["outside"], seen["most"])
    # several steps a call only with the compiled exchange (not built, or POSTUROB_MJ_PURE_PYTHON=1: none)
    fused = lockstep and engine == "mujoco" and box["remote"]._link is not None
    jumps = np.diff(seen["samples"])
    assert jumps.min() >= 1 and (jumps.max() > 1) == fused, jumps.max()
    monkeypatch.undo()
    remote = box["remote"]
    reference = scenario.run(controller=lambda: remote.replayer(scenario.n_steps)).trajectory
    for name in SIGNALS:
        a, b = np.asarray(getattr(reference, name)), np.asarray(getattr(served.trajectory, name))
        assert a.shape == b.shape and np.array_equal(a, b, equal_nan=True), name


@pytest.fixture
def udp_pair():
    """Two non-blocking UDP sockets on loopback: (receiver, sender, the receiver's address)."""
    rx, tx = (socket.socket(socket.AF_INET, socket.SOCK_DGRAM) for _ in range(2))
    rx.bind(("127.0.0.1", 0))
    tx.bind(("127.0.0.1", 0))
    rx.setblocking(False)
    yield rx, tx, rx.getsockname()
    rx.close()
    tx.close()


@pytest.mark.slow
def test_poller_sleeps_when_nothing_comes(udp_pair):
    """A wait without a datagram polls for at most ``spin_s`` and sleeps the rest; after
    ``FAILURES`` such waits the next does not poll at all (backoff); a datagram that comes is returned
    with its sender."""
    rx, tx, address = udp_pair
    poller = polling.Poller(rx, spin_s=0.02)
    cpu, wall = time.process_time(), time.perf_counter()
    for _ in range(polling.FAILURES):
        assert poller.recvfrom(0.1) is None
    # 20 ms of polling per wait at most, then asleep: 3 x 20 ms of CPU plus 40 ms for a loaded
    # machine's noise, well below the 300 ms the waits would take spun throughout.
    assert time.perf_counter() - wall >= 0.3 and time.process_time() - cpu < 0.1
    cpu = time.process_time()
    assert poller.recvfrom(0.3) is None
    assert time.process_time() - cpu < 0.015  # no polling in the backoff: asleep (the noise: 15 ms)
    tx.sendto(b"x", address)
    data, sender = poller.recvfrom(1.0)
    assert data == b"x" and sender == tx.getsockname()
    with pytest.raises(ValueError, match="spin_s"):
        polling.Poller(rx, spin_s=-1.0)


@pytest.mark.parametrize(
    "mode",
    [pytest.param([], id="real_time", marks=pytest.mark.slow), pytest.param(["--lockstep"], id="lockstep")],
)
@pytest.mark.slow
def test_sigint_ends_a_served_run_cleanly(twin_experiment, tmp_path, mode):
    """``posturob-mj serve`` under SIGINT while a controller drives it: exit 0, the record up to then,
    the reason in ``summary.json``, the client told the run ended (its states end, no timeout)."""
    path = tmp_path / "twin_long.toml"
    path.write_text(SHORT.format(duration=60.0))
    port, out = free_port(), tmp_path / "served"
    proc = subprocess.Popen(
        [sys.executable, "-c", "import sys; from posturob_mj import cli; sys.exit(cli.main())"]
        + ["serve", str(path), "--port", str(port), "--out", str(out), *mode],
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        assert "waiting for a controller" in proc.stderr.readline()
        scenario = Scenario.from_toml(path)
        law = client.LocalController(scenario.controller.build(), scenario.params)
        with client.Client(("127.0.0.1", port), timeout_s=20) as link:
            for state in link.states():
                link.send(state.seq, *law.command(state))
                if state.seq == 300:
                    proc.send_signal(signal.SIGINT)
        assert proc.wait(30) == 0, proc.stderr.read()
    finally:
        proc.kill()
    twin = json.loads((out / "summary.json").read_text())["twin"]
    assert twin["stopped"] == "interrupted (SIGINT)"
    assert 300 <= twin["steps"] < 60_000


def test_serve_writes_runs_result_folder(twin_experiment, tmp_path, capsys):
    """``posturob-mj serve --lockstep`` writes the folder ``run`` writes, with a ``twin`` summary, and
    ``replay`` reads it."""
    port, out = free_port(), tmp_path / "served"
    codes = []
    th = threading.Thread(
        target=lambda: codes.append(
            cli.main(["serve", str(twin_experiment), "--lockstep", "--port", str(port), "--out", str(out)])
        ),
        daemon=True,
    )
    th.start()
    scenario = Scenario.from_toml(twin_experiment)
    client.drive(scenario.controller.build(), scenario.params, ("127.0.0.1", port), timeout_s=20)
    th.join(30)
    assert codes == [0], capsys.readouterr().err
    assert sorted(p.name for p in out.iterdir()) == [
        ".posturob-mj.json",
        "com.csv",
        "summary.json",
        "trajectory.npz",
    ]
    summary = json.loads((out / "summary.json").read_text())
    assert summary["twin"]["mode"] == "lockstep" and summary["twin"]["stopped"] is None
    assert summary["twin"]["commands_received"] == scenario.n_steps + 1
    assert cli.main(["replay", str(out), "--out", str(tmp_path / "r.rrd")]) == 0
    assert cli.main(["serve", str(twin_experiment), "--out", str(out)]) == 2  # never overwritten
    assert "use --force" in capsys.readouterr().err


def _states_until_the_twin_ends(link, th):
    """The twin's states, as ``link.states()`` yields them, but a receive timeout after the serve's thread
    has ended is the end: a client held off the CPU for longer than its socket's receive buffer holds
    states (about 0.2 s of them at 1 kHz) loses the last ones, the final state among them."""
    states = link.states()
    while True:
        try:
            yield next(states)
        except StopIteration:
            return
        except TimeoutError:
            th.join(30)
            if th.is_alive():
                raise
            return


@pytest.mark.slow
def test_faults_are_dropped_counted_and_logged(tmp_path, exchange):
    """Real time: bad datagrams are dropped and counted; a silent controller is held, then the watchdog
    engages the twin's hold (event), commands resume (event), torques are clipped, and commands that are
    all beyond the limits for the timeout end the run (event, reason "out of range"), whose record is
    complete up to then. Each check is on what the twin guarantees whatever the machine's load (a
    loaded machine makes some commands late, which moves where the twin's states change, not how)."""
    path = tmp_path / "twin_faults.toml"
    path.write_text(SHORT.format(duration=2.0))
    scenario = Scenario.from_toml(path)
    # the timeout, 0.3 s, well beyond the silence of 80 steps (0.08 s) that the run must survive
    timeout_s = 0.3
    config = server.ServeConfig(port=0, watchdog_s=0.05, timeout_s=timeout_s, torque_limit_Nm=(300.0, 150.0))
    th, box, address = serve_in_thread(scenario, config)
    law = client.LocalController(scenario.controller.build(), scenario.params)
    foreign = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    with client.Client(address, timeout_s=5) as link:
        for state in _states_until_the_twin_ends(link, th):
            k = state.seq
            tau = law.command(state)
            if k == 10:
                nonce = link.nonce
                for bad in (
                    b"junk",
                    protocol.pack_command(k, 0.0, 0.0, nonce)[:-1],
                    protocol.pack_command(k, 0.0, 0.0, nonce) + b"\0" * 100,
                    protocol.pack_command(k, float("nan"), 0.0, nonce),
                    protocol.pack_command(k, 0.0, float("inf"), nonce),
                    protocol.pack_command(k + 500, 0.0, 0.0, nonce),  # a step far ahead
                ):
                    link.sock.sendto(bad, link.server)
                foreign.sendto(protocol.pack_command(k, 1e3, 1e3), link.server)
            if 100 <= k < 180:
                continue  # silence: held, then the watchdog
            if k >= 200:
                tau = (1e4, -1e4)  # clipped to the limits, until the timeout ends the run
            link.send(k, *tau)
            if k == 10:
                link.send(k, *tau)  # a duplicate: stale when it is read
    foreign.close()
    th.join(30)
    assert "error" not in box, box.get("error")
    result, twin = box["result"]
    d = twin["dropped"]
    counted = (d["malformed"], d["oversized"], d["nonfinite"], d["out_of_order"], d["foreign_sender"])
    assert counted == (2, 1, 2, 1, 1), twin
    assert d["stale"] >= 1
    traj = result.trajectory
    kinds = [e.kind for e in traj.events if e.kind in ("watchdog", "resumed", "stopped")]
    assert kinds[:2] == ["watchdog", "resumed"] and kinds[-1] == "stopped"
    # per step: 0 its own command, 1 the last one held, 2 the twin's hold
    status = box["remote"].status[: twin["steps"]]
    # no command is sent for steps 100 to 179: the last one came at step 99 or before, so the last one is
    # held for 49 steps, and from 50 steps after it (step 149 at the latest) the twin holds the posture
    watchdogs = [round(e.time / scenario.dt_s) for e in traj.events if e.detail.startswith("no command for")]
    engaged = max(w for w in watchdogs if w < 180)
    assert engaged <= 149 and status[engaged - 50] == 0
    assert np.all(status[engaged - 49 : engaged] == 1) and np.all(status[engaged:180] == 2)
    assert twin["controller"]["held"] >= 49 and twin["controller"]["hold"] >= 180 - 149
    resumed = next(round(e.time / scenario.dt_s) for e in traj.events if e.kind == "resumed" and e.time > 0.1)
    assert resumed >= 180 and status[resumed] == 0 and np.all(status[engaged:resumed] != 0)
    # from step 200 every command is beyond the limits: every step from then on is clipped, and counted
    applied = box["remote"].applied[: twin["steps"]]
    at_limit = (np.abs(applied[:, 0]) == 300.0) & (np.abs(applied[:, 1]) == 150.0)
    first = int(np.argmax(at_limit))
    assert first >= 200 and np.all(at_limit[first:]) and twin["steps_clipped"] == np.count_nonzero(at_limit)
    Tl = traj.inputs[:, 0]
    assert np.max(np.abs(Tl)) <= 300.0 and np.isclose(np.max(np.abs(Tl)), 300.0)
    # the run ended 0.3 s after the last command within the limits (step 199 at the latest: 0.5 s into
    # the run, give or take the window of a step), sooner if commands before it came late
    assert twin["stopped"] == "out of range: the controller's torques were beyond the torque limits for 0.3 s"
    assert 0.2 < traj.time[-1] <= 0.2 + timeout_s + 0.005


def _saving_viewer_server(port: int, path):
    """``rerun --serve-grpc`` (rerun-sdk's own server) on ``port``, saving what it receives to ``path``;
    returned once it listens."""
    exe = Path(sys.executable).with_name("rerun")
    proc = listening([str(exe), "--serve-grpc", "--port", str(port), "--save", str(path)], port, 30)
    if proc is not None:
        return proc
    pytest.fail("rerun --serve-grpc did not start listening")


def _stored(path) -> dict:
    """entity path -> (times [ns], scalars or None) of the temporal chunks of a saved stream; and for
    each plotted series (a field of the ``series`` component of a run's ``plots/<run>`` entity),
    ``"<entity path>#<panel key>:<kind>"`` -> (times [ns], values)."""
    import pyarrow as pa
    from helpers import plotted_series
    from rerun.chunk import RrdReader

    from posturob_mj.replay.columns import SERIES

    out: dict = {}
    with warnings.catch_warnings():  # a saved live stream has no footer: rerun reads it by scanning
        warnings.simplefilter("ignore")
        chunks = list(RrdReader(path).stream())
    for chunk in chunks:
        path = chunk.entity_path.lstrip("/")
        if chunk.is_static:
            out.setdefault(path, (np.zeros(0, np.int64), None))
            continue
        batch = chunk.to_record_batch()
        t = batch.column("sim_time").cast(pa.int64()).to_numpy()
        names = [f.name for f in batch.schema]
        v = batch.column("Scalars:scalars").flatten().to_numpy() if "Scalars:scalars" in names else None
        series = plotted_series(batch.column(SERIES)) if SERIES in names else {}
        for key, values in [(path, v)] + [(f"{path}#{n}", values) for n, (_, values) in series.items()]:
            old_t, old_v = out.get(key, (np.zeros(0, np.int64), None))
            out[key] = (
                np.concatenate([old_t, t]),
                values if old_v is None else (old_v if values is None else np.concatenate([old_v, values])),
            )
    return out


@pytest.mark.slow
def test_live_stream_reaches_a_rerun_server(twin_experiment, tmp_path, capsys, monkeypatch):
    """``run --connect`` streams the run to a rerun gRPC server while it runs: the recording's entity
    layout, every 10th sample of the outputs exactly, the robot's poses.

    The stream's nice-19 process is given the time it needs to start and to send what it was handed
    on a loaded machine (as in test_viewer_render's live tests): this test is about what a stream
    delivers; what streaming costs a run is ``bench/bench_live.py``'s."""
    from posturob_mj.replay.live import LiveStream

    monkeypatch.setattr(LiveStream, "START_S", 300.0)  # a start-up at nice 19, at load 15: minutes
    monkeypatch.setattr(LiveStream, "CLOSE_S", 120.0)
    port, saved, out = free_port(), tmp_path / "live.rrd", tmp_path / "run"
    server_proc = _saving_viewer_server(port, saved)
    try:
        code = cli.main(["run", str(twin_experiment), "--connect", f"127.0.0.1:{port}", "--out", str(out)])
        assert code == 0, capsys.readouterr().err
        time.sleep(1.0)  # the server writes what it received
    finally:
        server_proc.send_signal(signal.SIGINT)
        server_proc.wait(30)
    stored = _stored(saved)
    traj = Trajectory.load_npz(out / "trajectory.npz")
    for path in (
        "world/mujoco/torso",
        "world/mujoco/foot/forces",
        "world/mujoco/torso/push",
        "plots/mujoco#torques:value",
    ):
        assert path in stored, path
    from posturob_mj.replay.panels import PANELS

    for panel in (p for p in PANELS if p.key.startswith("outputs/")):
        t_ns, values = stored[f"plots/mujoco#{panel.key}:value"]
        k = np.round(t_ns / 1e6).astype(int)  # 1 ms steps
        assert len(k) >= 20 and np.all(k % 10 == 0)
        # each panel's signals in its display units, as the recording has them
        np.testing.assert_array_equal(values, panel.get(traj)[k].ravel())
    summary = json.loads((out / "summary.json").read_text())["live_view"]
    assert summary["viewer"] and summary["handed"] >= 20 and 0 <= summary["undelivered"] <= summary["handed"]
    t_ns, _ = stored["world/mujoco/torso"]
    assert len(t_ns) >= 20


@pytest.mark.parametrize("lockstep", [False, True])
def test_the_platforms_program_rows_are_made_a_block_at_a_time(lockstep):
    """The state's platform row ``k`` is the program's row ``k`` bit for bit across blocks, made a block
    of ``BLOCK_ROWS`` (lockstep ``LOCKSTEP_BLOCK_ROWS``) samples at a time, one block held: freeing a
    block of 2^16 rows took 8 ms in the step that asked for the next (docs/twin.md)."""
    from posturob_mj.twin import rows

    program = Disturbance(tilt=Sine(amplitude=math.radians(1.0), freq_hz=1.0)).platform
    n, dt = 10_000, 1e-3
    made = []

    def block(a, b):
        made.append((a, b))
        return program(np.arange(a, b) * dt)

    program_rows = rows.ProgramRows(block, n, lockstep=lockstep)
    whole = program(np.arange(n) * dt)
    got = np.array([program_rows[k] for k in range(n)])
    assert np.array_equal(got, whole)
    size = rows.LOCKSTEP_BLOCK_ROWS if lockstep else rows.BLOCK_ROWS
    assert made == [(a, min(a + size, n)) for a in range(0, n, size)]
    assert len(program_rows._rows) == n - made[-1][0]  # the last block only
