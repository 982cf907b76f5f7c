"""Tests of the twin's session and of its recipes: the handshake against a flood, refusals at a bounded
rate, ``--peer`` by host name, lockstep that recovers lost datagrams, a client that behaves as
Simulink's UDP blocks do, the shipped C client, and ``serve``'s options, waits and signals."""

from __future__ import annotations

import json
import os
import re
import shutil
import signal
import socket
import struct
import subprocess
import sys
import textwrap
import threading
import time
from pathlib import Path

import numpy as np
import pytest
from helpers import free_port, one_line_error, run_cli
from test_twin import serve_in_thread

from posturob_mj.experiments.scenario import Scenario
from posturob_mj.simulation.mujoco_run import MujocoRun
from posturob_mj.simulation.trajectory import SIGNALS
from posturob_mj.twin import client, protocol, server, session

ROOT = Path(__file__).resolve().parents[1]

SAMPLED = textwrap.dedent("""\
    name = "twin_sampled"
    duration_s = {duration}
    [stimulus.tilt]
    type = "sine"
    amplitude_deg = 1.0
    freq_hz = 1.0
    fade_s = 0.1
    [controller]
    type = "joint_pd"
    sensory_delay_s = 0.002
    passive_damping = [10.0, 2.0]
    """)


@pytest.fixture
def sampled(tmp_path):
    """A 0.4 s MuJoCo experiment (a tilt sine) with a sampled joint PD (2 ms of delay, a passive path)."""
    path = tmp_path / "twin_sampled.toml"
    path.write_text(SAMPLED.format(duration=0.4))
    return path


def assert_same_record(reference, served) -> None:
    for name in SIGNALS:
        a, b = np.asarray(getattr(reference, name)), np.asarray(getattr(served, name))
        assert a.shape == b.shape and np.array_equal(a, b, equal_nan=True), name


# A flood of every kind from four ports, 4000 datagrams a second in all, blind (it never reads):
# hellos with their own nonces, commands for guessed steps with and without those nonces, junk.
FLOOD = textwrap.dedent("""\
    import socket, struct, sys, time
    host, port = sys.argv[1], int(sys.argv[2])
    socks = [socket.socket(socket.AF_INET, socket.SOCK_DGRAM) for _ in range(4)]
    def cmd(seq, nonce, tl=0.0):
        return struct.pack("<4I2d", 0x43325250, 1, seq, nonce, tl, 0.0)
    i = 0
    while True:
        for j, s in enumerate(socks):
            nonce = 1000 + j
            for d in (cmd(0xFFFFFFFF, nonce), cmd(i % 50, nonce, 300.0), cmd(i % 7, 0, -300.0), b"junk"):
                try:
                    s.sendto(d, (host, port))
                except OSError:
                    pass
        if i == 0:
            print("flooding", flush=True)
        i += 1
        time.sleep(0.004)
    """)


def test_a_flood_before_the_controller_cannot_take_the_twin(sampled, exchange):
    """Lockstep: a blind flood from four ports, started before the controller (its hellos start the
    run), never takes the twin: the controller that comes later owns the session, and the record is
    ``run``'s bit for bit (nothing of the flood applied). The flood is counted and refused, at a bounded
    rate."""
    scenario = Scenario.from_toml(sampled)
    reference = scenario.run().trajectory
    th, box, address = serve_in_thread(scenario, server.ServeConfig(port=0, lockstep=True, timeout_s=20))
    flood = subprocess.Popen(
        [sys.executable, "-c", FLOOD, address[0], str(address[1])], stdout=subprocess.PIPE, text=True
    )
    try:
        # once the flood has begun (its interpreter's start takes a loaded machine up to half a second),
        # 0.5 s of it: its hellos have started the run, which waits for step 0's command
        assert flood.stdout.readline() == "flooding\n"
        time.sleep(0.5)
        started = time.perf_counter()
        with client.Client(address, timeout_s=20) as link:
            me = link.sock.getsockname()
            law = client.LocalController(scenario.controller.build(), scenario.params)
            for state in link.states():
                link.send(state.seq, *law.command(state))
        th.join(60)
        elapsed = time.perf_counter() - started
    finally:
        flood.kill()
        flood.wait()
    assert "error" not in box, box.get("error")
    result, twin = box["result"]
    assert twin["peer"] == f"{me[0]}:{me[1]}" and twin["nonce"] == link.nonce and twin["stopped"] is None
    assert_same_record(reference, result.trajectory)
    # counted, both kinds: how many depends on the kernel's receive buffer (what arrives while the twin
    # does not read, as while the engine is made after the first hello, beyond what the buffer holds is
    # dropped unread) and on the run's length (lockstep took this 0.4 s run in 36 to 66 ms), so no count
    # is sure but that some came (72 to 1084 foreign in three runs at load 3)
    assert twin["dropped"]["foreign_sender"] > 0 and twin["dropped"]["malformed"] > 0
    # refusals: at most one per sender every 0.1 s (four flood ports), and 50 a second in all
    assert 0 < twin["refusals_sent"] <= (elapsed + 1.0) * min(4 / session.REFUSAL_INTERVAL_S + 1, 50)


def test_a_refused_sender_is_told_why(sampled, exchange):
    """While the session is owned, a command and then a hello from another port each get a refusal
    "busy", the documented 16-byte datagram with the refused datagram's nonce."""
    scenario = Scenario.from_toml(sampled)
    th, box, address = serve_in_thread(scenario, server.ServeConfig(port=0, lockstep=True, timeout_s=20))
    stranger = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    stranger.bind(("127.0.0.1", 0))
    stranger.settimeout(5.0)
    law = client.LocalController(scenario.controller.build(), scenario.params)
    reasons, done = [], set()
    with client.Client(address, timeout_s=20) as link:
        for state in link.states():
            if state.seq in (5, 100) and state.seq not in done:  # a command, then a hello (the twin
                done.add(state.seq)  # sends a state again while this waits: answered once)
                seq = 5 if state.seq == 5 else protocol.HELLO_SEQ
                stranger.sendto(protocol.pack_command(seq, 1.0, 1.0, 9), address)
                data = stranger.recv(64)
                assert len(data) == protocol.REFUSAL_SIZE and data[:4] == b"PR2R"
                reasons.append(protocol.unpack_refusal(data))
                time.sleep(session.REFUSAL_INTERVAL_S)
            link.send(state.seq, *law.command(state))
    th.join(30)
    stranger.close()
    assert "error" not in box, box.get("error")
    assert reasons == [(session.BUSY, 9), (session.BUSY, 9)]
    assert protocol.REFUSAL_REASONS[reasons[0][0]].startswith("busy")


def test_a_lone_command_gets_no_session(exchange):
    """Before any hello, a command is refused with reason 3 ("say hello first"), and does not start the
    twin."""
    scenario = Scenario.from_toml(ROOT / "posturob_mj" / "scenarios" / "quiet_stance.toml")
    config = server.ServeConfig(port=0, lockstep=True, wait_s=0.3)
    th, box, address = serve_in_thread(scenario, config)
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.settimeout(5.0)
        s.sendto(protocol.pack_command(0, 0.0, 0.0, 4), address)
        assert protocol.unpack_refusal(s.recv(64)) == (session.NO_SESSION, 4)
    th.join(30)
    assert isinstance(box.get("error"), ValueError) and "no controller within 0.3 s" in str(box["error"])


class Lossy:
    """Loses datagrams on purpose, the same ones every time: the first copy of every 37th state and
    the first command for every 53rd step."""

    def __init__(self):
        self.seen: set[int] = set()
        self.lost_states = self.lost_commands = 0

    def drops_state(self, seq: int) -> bool:
        first = seq not in self.seen
        self.seen.add(seq)
        if first and seq % 37 == 11:
            self.lost_states += 1
            return True
        return False

    def drops_command(self, seq: int, copies: dict) -> bool:
        copies[seq] = copies.get(seq, 0) + 1
        if copies[seq] == 1 and seq % 53 == 7:
            self.lost_commands += 1
            return True
        return False


def test_lockstep_recovers_lost_datagrams_bit_for_bit(sampled, exchange):
    """Lockstep with states and commands lost on purpose: each loss is recovered by the twin sending the
    state again after ``resend_s``; the record is ``run``'s bit for bit, and the re-sends are counted, at
    least one per loss."""
    scenario = Scenario.from_toml(sampled)
    reference = scenario.run().trajectory
    config = server.ServeConfig(port=0, lockstep=True, timeout_s=20, resend_s=0.01)
    th, box, address = serve_in_thread(scenario, config)
    lossy, copies = Lossy(), {}
    law = client.LocalController(scenario.controller.build(), scenario.params)
    with client.Client(address, timeout_s=20) as link:
        for state in link.states():
            if lossy.drops_state(state.seq):
                continue
            tau = law.command(state)
            if not lossy.drops_command(state.seq, copies):
                link.send(state.seq, *tau)
    th.join(60)
    assert "error" not in box, box.get("error")
    result, twin = box["result"]
    assert twin["stopped"] is None
    assert_same_record(reference, result.trajectory)
    lost = lossy.lost_states + lossy.lost_commands
    # 401 steps: 11 states and 8 commands lost, each sent for again; a loaded machine can make an answer
    # later than resend_s, which is sent for again too (and its second answer dropped as stale)
    assert lost >= 15 and twin["states_resent"] >= lost


def test_lockstep_a_command_that_came_before_its_state_is_not_its_answer(sampled, exchange, monkeypatch):
    """Lockstep: a command for step 51 sent before the twin sent step 51's state (a client that guessed the
    step, with torques no law gives) is dropped as out of order, and the state's own answer is applied:
    the record is ``run``'s bit for bit. The twin is held 0.2 s before sending that state, so that the
    guess, sent 5 ms after the command for step 50, has arrived by then (on the compiled path, where step
    51 is made to begin a call, it is read only after the state is out, and told by the kernel's arrival
    stamp)."""
    scenario = Scenario.from_toml(sampled)
    reference = scenario.run().trajectory
    send_state, exchange_step = server.RemoteController._send_state, server.RemoteController.exchange

    def held(remote, k, y, theta1):
        if k == 51:
            time.sleep(0.2)
        send_state(remote, k, y, theta1)

    def held_exchange(remote, k, *step):  # compiled lockstep steps send their own states
        if k == 51:
            time.sleep(0.2)
        return exchange_step(remote, k, *step)

    def span_to_50(run, k, most):  # so that step 51 starts a call of its own
        return split_span(run, k, min(most, 51 - k) if k < 51 else most)

    split_span = MujocoRun.split_span
    monkeypatch.setattr(server.RemoteController, "_send_state", held)
    monkeypatch.setattr(server.RemoteController, "exchange", held_exchange)
    monkeypatch.setattr(MujocoRun, "split_span", span_to_50)
    th, box, address = serve_in_thread(scenario, server.ServeConfig(port=0, lockstep=True, timeout_s=20))
    law = client.LocalController(scenario.controller.build(), scenario.params)
    with client.Client(address, timeout_s=20) as link:
        for state in link.states():
            link.send(state.seq, *law.command(state))
            if state.seq == 50:
                time.sleep(0.005)
                link.send(51, 1e3, -1e3)
    th.join(30)
    assert "error" not in box, box.get("error")
    result, twin = box["result"]
    assert twin["stopped"] is None and twin["dropped"]["out_of_order"] == 1
    assert_same_record(reference, result.trajectory)


def test_lockstep_ends_after_its_resends(sampled, exchange):
    """Lockstep: a controller that stops answering is sent the state again every ``resend_s`` until
    ``timeout_s``, then the run ends saying so."""
    scenario = Scenario.from_toml(sampled)
    config = server.ServeConfig(port=0, lockstep=True, timeout_s=0.3, resend_s=0.05)
    th, box, address = serve_in_thread(scenario, config)
    law = client.LocalController(scenario.controller.build(), scenario.params)
    with client.Client(address, timeout_s=20) as link:
        for state in link.states():
            if state.seq < 100:
                link.send(state.seq, *law.command(state))
    th.join(30)
    assert "error" not in box, box.get("error")
    _, twin = box["result"]
    # 0.3 s / 0.05 s: sent again 5 times at most (the sixth would come at the timeout itself). Each
    # resend is due resend_s after the one before was sent, so on a loaded machine a late wake-up pushes
    # the later ones back and the last may not fit: at least one does, unless the twin is stalled for
    # the whole 0.25 s after the first is due.
    stopped = re.fullmatch(
        r"controller silent for 0\.3 s: no command for step 100, its state sent again (\d) times",
        twin["stopped"],
    )
    assert stopped, twin["stopped"]
    assert 1 <= int(stopped[1]) <= 5
    assert twin["states_resent"] == int(stopped[1])
    assert twin["steps"] == 100


def simulink_like(port: int, local_port: int, nonce: int, stop: threading.Event, sent: list) -> None:
    """A controller that behaves as the Simulink recipe's blocks do (docs/twin.md): UDP Send from a fixed
    local port, a fixed-step loop that sends every tick whatever came, UDP Receive that holds its last
    datagram (so the old step number is sent again until a new state comes), a hello while no valid
    state has come (the magic check), and the end on the final flag. The loop ticks at 2 kHz and UDP
    Receive runs at every second tick (its sample time twice UDP Send's): the state it holds is sent at
    two ticks at least, its step number again at the second, whatever the machine's timing. ``sent``
    gets the step number of each command sent (``HELLO_SEQ`` for a hello)."""
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.bind(("127.0.0.1", local_port))
    sock.setblocking(False)
    held = bytes(protocol.STATE_SIZE)  # UDP Receive's output before any datagram: zeros
    tick, ticks = time.perf_counter(), 0
    while not stop.is_set():
        if ticks % 2 == 0:  # UDP Receive's tick
            try:
                while True:
                    data = sock.recv(4096)
                    if len(data) == protocol.STATE_SIZE:  # UDP Receive's width: a refusal does not fit
                        held = data
            except BlockingIOError:
                pass
        magic, version, seq, flags = struct.unpack_from("<4I", held)
        if magic != protocol.STATE_MAGIC or version != protocol.VERSION:
            seq = protocol.HELLO_SEQ
            datagram = protocol.pack_command(seq, 0.0, 0.0, nonce)
        elif flags & protocol.FLAG_FINAL:
            break
        else:
            y = struct.unpack_from("<10d", held, 40)
            Tl, Tt = -2000 * y[0] - 300 * y[2], -800 * y[1] - 80 * y[3]
            datagram = protocol.pack_command(seq, Tl, Tt, nonce)
        sock.sendto(datagram, ("127.0.0.1", port))
        sent.append(seq)
        ticks += 1
        tick += 0.0005
        time.sleep(max(0.0, tick - time.perf_counter()))
    sock.close()


@pytest.mark.slow
def test_simulink_like_client_with_peer_drives_the_twin(tmp_path, exchange):
    """``serve --lockstep --peer localhost:PORT`` (a host name: it must match the sender 127.0.0.1)
    driven by :func:`simulink_like` from that port: the run goes to its end with the controller's own
    command at every step, and every repeated old step number is dropped as stale (never applied).
    Lockstep waits for each command, so none of this depends on the machine's load."""
    path = tmp_path / "twin_sampled.toml"
    path.write_text(SAMPLED.format(duration=1.0))
    port, local, out = free_port(), free_port(), tmp_path / "served"
    stop, sent = threading.Event(), []
    proc = _serve_process(path, port, out, "--peer", f"localhost:{local}")
    ctl = threading.Thread(target=simulink_like, args=(port, local, 7, stop, sent), daemon=True)
    ctl.start()
    try:
        assert proc.wait(60) == 0, proc.stderr.read()
    finally:
        stop.set()
        ctl.join(10)
        proc.kill()
    twin = json.loads((out / "summary.json").read_text())["twin"]
    assert twin["stopped"] is None and twin["peer"] == f"127.0.0.1:{local}"
    n = twin["steps"]
    assert twin["commands_received"] == n and twin["controller"]["on_time"] == n
    commands = [seq for seq in sent if seq != protocol.HELLO_SEQ]
    repeats = len(commands) - len(set(commands))
    # Each step's number is sent again at the tick after its first (UDP Receive has not run), before
    # the next step's command, which the twin awaits: so it reads the repeat of every step but perhaps
    # the last (n - 1 at least), and never more stale commands than the client repeated.
    assert n - 1 <= twin["dropped"]["stale"] <= repeats
    assert twin["dropped"]["out_of_order"] == 0 and twin["dropped"]["late"] == 0


def test_c_example_client_drives_the_twin(sampled, tmp_path, exchange):
    """``examples/twin_controller.c``, compiled with the machine's C compiler, drives ``serve --lockstep``
    to the run's end: every step answered, nothing dropped."""
    cc = shutil.which("cc") or shutil.which("gcc") or shutil.which("clang")
    if cc is None:
        pytest.skip("no C compiler (cc, gcc or clang) on PATH")
    exe = tmp_path / "twin_controller"
    subprocess.run([cc, "-O2", "-o", str(exe), str(ROOT / "examples" / "twin_controller.c")], check=True)
    scenario = Scenario.from_toml(sampled)
    # no state sent again (a loaded machine can delay an answer by the default 50 ms): every state once
    config = server.ServeConfig(port=0, lockstep=True, timeout_s=20, resend_s=10.0)
    th, box, address = serve_in_thread(scenario, config)
    done = subprocess.run([str(exe), address[0], str(address[1])], capture_output=True, text=True, timeout=60)
    th.join(30)
    assert done.returncode == 0, done.stderr
    assert done.stdout.strip() == f"answered {scenario.n_steps + 1} states"
    assert "error" not in box, box.get("error")
    _, twin = box["result"]
    assert twin["commands_received"] == scenario.n_steps + 1 and twin["stopped"] is None
    assert sum(twin["dropped"].values()) == 0


def test_serve_without_a_controller_gives_up(sampled, capsys):
    """No controller: ``serve`` waits ``--wait-s``, then one line and exit 2, nothing written."""
    out = sampled.parent / "served"
    started = time.perf_counter()
    rc, _, err = run_cli(capsys, "serve", sampled, "--port", 0, "--wait-s", 0.5, "--out", out)
    assert time.perf_counter() - started < 10
    assert rc == 2 and "no controller within 0.5 s" in err and not out.exists()


@pytest.mark.parametrize(
    "option, value",
    [
        ("--window-ms", "-1"),
        ("--rt-priority", "0"),
        ("--resend-ms", "0"),
        ("--timeout-s", "nan"),
        ("--wait-s", "-3"),
        ("--torque-limit", "1,-1"),
        ("--peer", "no-such-host.invalid:5"),
    ],
)
def test_serve_option_errors_name_the_option(sampled, capsys, option, value):
    rc, _, err = run_cli(capsys, "serve", sampled, "--port", 0, option, value)
    one_line_error(rc, err, option)


@pytest.mark.parametrize(
    "argv, named",
    [
        (["--window-ms", "-1"], "--window-ms"),
        (["--spin-ms", "-1"], "--spin-ms"),
        (["--watchdog-ms", "0"], "--watchdog-ms"),
        (["--fallback", "float"], "--fallback"),
        (["--resend-ms", "inf"], "--resend-ms"),
        (["--timeout-s", "0"], "--timeout-s"),
        (["--wait-s", "nan"], "--wait-s"),
        (["--torque-limit", "1"], "--torque-limit"),
        (["--rt-priority", "100"], "--rt-priority"),
        (["--port", "70000"], "--port"),
        (["--bind", "192.0.2.1"], "--bind"),  # TEST-NET-1: no interface of this machine has it
        (["--bind", "\x80"], "--bind"),  # a name IDNA cannot encode (was a TypeError traceback)
        (["--bind", "a\x00b"], "--bind"),
        (["--peer", "localhost:0"], "--peer"),
        (["--peer", "\x80:9000"], "--peer"),
        (["--peer", "a\x00b:9000"], "--peer"),
        (["--connect", "nonsense"], "--connect"),
        (["--set", "durration_s=1"], "durration_s"),
        (["--port", "IN_USE"], "--port"),
        (["--rt-priority", "REFUSED"], "--rt-priority"),
    ],
)
def test_serve_reports_an_option_error_before_an_existing_result(
    sampled, results_folder, capsys, monkeypatch, argv, named
):
    """Into a folder that holds a result, without ``--force``: the option's error, not "already
    exists" (which the same command line without the bad option gives)."""
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as taken:
        taken.bind(("127.0.0.1", 0))
        if argv[1] == "IN_USE":
            argv = [argv[0], str(taken.getsockname()[1])]
        if argv[1] == "REFUSED":  # the kernel's answer to a process without the privilege
            argv = [argv[0], "10"]

            def refuse(*_):
                raise PermissionError(1, "Operation not permitted")

            monkeypatch.setattr(os, "sched_setscheduler", refuse)
        rc, _, err = run_cli(capsys, "serve", sampled, "--out", results_folder, *argv)
    one_line_error(rc, err, named)
    assert "exists" not in err and "--force" not in err, err
    rc, _, err = run_cli(capsys, "serve", sampled, "--port", 0, "--out", results_folder)
    one_line_error(rc, err, "--force")


@pytest.mark.slow
@pytest.mark.parametrize("name", ["SIGTERM", "SIGHUP"])
def test_a_signal_ends_a_served_run_cleanly(tmp_path, name):
    """SIGTERM and SIGHUP end a served run as SIGINT does: exit 0, the record up to then, the reason
    in ``summary.json``, the client told (its states end without a timeout)."""
    path = tmp_path / "twin_long.toml"
    path.write_text(SAMPLED.format(duration=60.0))
    port, out = free_port(), tmp_path / "served"
    proc = _serve_process(path, port, out)
    try:
        scenario = Scenario.from_toml(path)
        law = client.LocalController(scenario.controller.build(), scenario.params)
        with client.Client(("127.0.0.1", port), timeout_s=20) as link:
            for state in link.states():
                link.send(state.seq, *law.command(state))
                if state.seq == 300:
                    proc.send_signal(getattr(signal, name))
        assert proc.wait(30) == 0, proc.stderr.read()
    finally:
        proc.kill()
    twin = json.loads((out / "summary.json").read_text())["twin"]
    assert twin["stopped"] == f"interrupted ({name})" and 300 <= twin["steps"] < 60_000


@pytest.mark.slow
def test_a_signal_after_the_end_keeps_the_session(tmp_path):
    """A SIGTERM that comes once the run has ended (the client has its final state; the twin is making
    and writing the record) changes nothing: exit 0, the whole session written."""
    path = tmp_path / "twin_sampled.toml"
    path.write_text(SAMPLED.format(duration=2.0))
    port, out = free_port(), tmp_path / "served"
    proc = _serve_process(path, port, out)
    try:
        scenario = Scenario.from_toml(path)
        client.drive(scenario.controller.build(), scenario.params, ("127.0.0.1", port), timeout_s=20)
        proc.send_signal(signal.SIGTERM)
        assert proc.wait(30) == 0, proc.stderr.read()
    finally:
        proc.kill()
    twin = json.loads((out / "summary.json").read_text())["twin"]
    assert twin["stopped"] is None and twin["steps"] == scenario.n_steps + 1


def _serve_process(path, port: int, out, *options, lockstep: bool = True) -> subprocess.Popen:
    """``posturob-mj serve`` (``--lockstep`` by default) in a process of its own, once it waits for a
    controller."""
    mode = ["--lockstep"] if lockstep else []
    proc = subprocess.Popen(
        [sys.executable, "-c", "import sys; from posturob_mj import cli; sys.exit(cli.main())"]
        + ["serve", str(path), "--port", str(port), "--out", str(out), *mode, *options],
        stderr=subprocess.PIPE,
        text=True,
    )
    assert "waiting for a controller" in proc.stderr.readline()
    return proc
