"""Drive ``posturob-mj serve`` with the controller of an experiment file, as ``posturob-mj run`` would.

    posturob-mj serve tilt_sine &            # the twin, waiting on udp 127.0.0.1:5005
    python examples/twin_controller.py tilt_sine

The controller is built from the file's ``[controller]`` table and runs with ``run``'s timing
(:class:`posturob_mj.twin.client.LocalController`); ``--lockstep`` on the twin makes the served run
bit-identical to ``run`` for a sampled controller (one with delays; a delay-free joint PD runs inside
MuJoCo in ``run``, at every integrator stage, which a 1 kHz loop cannot reproduce exactly).
"""

import argparse

from posturob_mj.experiments.scenario import Scenario, resolve
from posturob_mj.twin.client import drive


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("file", help="scenario file or shipped scenario name (the twin's)")
    parser.add_argument("--server", default="127.0.0.1:5005", help="the twin's HOST:PORT")
    args = parser.parse_args()
    scenario = Scenario.from_toml(resolve(args.file))
    host, _, port = args.server.rpartition(":")
    steps = drive(scenario.controller.build(), scenario.params, (host, int(port)))
    print(f"answered {steps} steps")


if __name__ == "__main__":
    main()
