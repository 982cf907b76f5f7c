"""``posturob-mj serve FILE``: the experiment's robot in real time, driven by an outside controller over UDP.

``FILE`` is a scenario file or a shipped scenario's name; its controller is left out. Each step the twin
sends a state datagram (the 10 outputs, the time, the step number, the platform) and applies the torques
of the command that answers it (layout: :mod:`posturob_mj.twin.protocol`, docs/twin.md). It waits for a
controller's first datagram, runs at the file's rate paced by the wall clock (``--lockstep``: waiting for
each command instead), and ends after the experiment's duration, on SIGINT (Ctrl-C), or when the
controller is silent for ``--timeout-s``. The results folder is ``run``'s (``trajectory.npz``,
``com.csv``, ``summary.json`` with a ``twin`` section, ``replay.rrd`` with ``--rrd``), so ``analyze`` and
``replay`` read it.

Exit codes: 0 done (also when stopped early: the record up to then is written); 1 the simulation
diverged; 2 bad input (scenario, options, an existing result, an address that cannot be bound, no
controller before the timeout).
"""

from __future__ import annotations

import argparse
import signal
import sys
import threading

from posturob_mj.cli.run import add_experiment_arguments, live_stream, open_experiment

NAME = "serve"
HELP = "serve an experiment in real time to an outside controller over UDP (the twin in the loop)"


def _address(text: str, option: str) -> tuple[str, int]:
    host, sep, port = text.rpartition(":")
    if not sep or not host or not port.isdigit() or not 0 < int(port) < 65536:
        raise ValueError(f"{option}: expected HOST:PORT, got {text!r}")
    return host, int(port)


def _pair(text: str, option: str) -> tuple[float, float]:
    try:
        a, b = (float(v) for v in text.split(","))
    except ValueError:
        raise ValueError(f"{option}: expected two numbers TL,TT, got {text!r}") from None
    return a, b


def add_arguments(parser: argparse.ArgumentParser) -> None:
    add_experiment_arguments(parser)
    parser.add_argument(
        "--bind",
        metavar="ADDR",
        default="127.0.0.1",
        help="address to bind (default 127.0.0.1: this machine only)",
    )
    parser.add_argument("--port", type=int, default=5005, help="UDP port (default 5005; 0: any free port)")
    parser.add_argument(
        "--peer",
        metavar="HOST:PORT",
        default=None,
        help="the controller's address (default: the sender of the first command)",
    )
    parser.add_argument(
        "--lockstep", action="store_true", help="wait for each command instead of the clock (deterministic)"
    )
    parser.add_argument(
        "--window-ms",
        type=float,
        default=None,
        help="how long after a step's start a late command is still awaited [ms] (default 0.5 step)",
    )
    parser.add_argument(
        "--spin-ms",
        type=float,
        default=0.2,
        help="busy-poll this long before each step's start (lockstep: for each command) instead of "
        "sleeping [ms] (default 0.2; 0: never)",
    )
    parser.add_argument(
        "--watchdog-ms",
        type=float,
        default=50.0,
        help="hold the last command this long, then fall back (default 50)",
    )
    parser.add_argument(
        "--fallback",
        choices=("gravity", "zero"),
        default="gravity",
        help="torques after the watchdog (default gravity: hold the posture)",
    )
    parser.add_argument(
        "--timeout-s",
        type=float,
        default=2.0,
        help="end the run after this long without a command (default 2)",
    )
    parser.add_argument(
        "--rt-priority",
        metavar="N",
        type=int,
        default=None,
        help="real-time scheduling (Linux SCHED_FIFO, priority 1-99; needs the privilege) for the live loop",
    )
    parser.add_argument(
        "--torque-limit",
        metavar="TL,TT",
        default="400,200",
        help="clip ankle and hip torques to +- these [N m] (default 400,200)",
    )


def run(args: argparse.Namespace) -> int:
    from posturob_mj.experiments import results
    from posturob_mj.twin.server import ServeConfig, serve

    scenario, out_dir, record = open_experiment(args)
    for option, value in (("--watchdog-ms", args.watchdog_ms), ("--timeout-s", args.timeout_s)):
        if not value > 0:
            raise ValueError(f"{option}: expected a positive number, got {value}")
    if args.window_ms is not None and not args.window_ms > 0:
        raise ValueError(f"--window-ms: expected a positive number, got {args.window_ms}")
    if not 0.0 <= args.spin_ms < 1e3:
        raise ValueError(f"--spin-ms: expected a number of ms from 0 to 1000, got {args.spin_ms}")
    limit = _pair(args.torque_limit, "--torque-limit")
    if not min(limit) > 0:
        raise ValueError(f"--torque-limit: expected two positive numbers, got {args.torque_limit!r}")
    config = ServeConfig(
        bind=args.bind,
        port=args.port,
        peer=None if args.peer is None else _address(args.peer, "--peer"),
        lockstep=args.lockstep,
        window_s=None if args.window_ms is None else args.window_ms * 1e-3,
        spin_s=args.spin_ms * 1e-3,
        watchdog_s=args.watchdog_ms * 1e-3,
        fallback=args.fallback,
        timeout_s=args.timeout_s,
        torque_limit_Nm=limit,
        rt_priority=args.rt_priority,
    )
    main_thread = threading.current_thread() is threading.main_thread()  # only it may take signals
    previous = signal.getsignal(signal.SIGINT)

    def ready(remote) -> None:
        if main_thread:
            signal.signal(signal.SIGINT, lambda *_: remote.request_stop("interrupted (SIGINT)"))
        host, port = remote.address
        mode = "lockstep" if config.lockstep else f"real time, {1 / scenario.dt_s:g} Hz"
        print(
            f"serving {scenario.name} on udp {host}:{port} ({mode}, {scenario.duration_s:g} s); "
            f"waiting for a controller",
            file=sys.stderr,
            flush=True,
        )

    live = live_stream(args, scenario)
    try:
        result, twin = serve(scenario, config, on_ready=ready, watch=live)
    finally:
        if main_thread:
            signal.signal(signal.SIGINT, previous)
        if live is not None:
            live.close()
    written = results.write(result, out_dir, force=args.force, record=record)
    d = twin["deadline"]
    timing = (
        f"; deadlines met {100 * d['met_share']:.2f} %"
        if d is not None and d["met_share"] is not None
        else ""
    )
    stopped = f"; stopped: {twin['stopped']}" if twin["stopped"] else ""
    dropped = sum(twin["dropped"].values())
    print(
        f"{scenario.name}: served {result.simulated_s:g} s to {twin['peer']}, {twin['commands_received']} "
        f"commands, {twin['steps_held']} held, {twin['steps_fallback']} fallback, {dropped} datagrams "
        f"dropped{timing}{stopped}"
    )
    print(f"wrote {out_dir}/ ({', '.join(p.name for p in written)})")
    return 0
