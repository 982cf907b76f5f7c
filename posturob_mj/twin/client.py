"""A Python controller for the twin: the UDP client, and any of our controllers driving it as ``run`` does.

:class:`Client` speaks the datagrams of :mod:`posturob_mj.twin.protocol`; :class:`LocalController` runs a
:class:`~posturob_mj.control.controllers.Controller` on the states it receives with the timing of
:class:`~posturob_mj.control.controllers.SampledLoop` (its sensory and motor delays, its passive path),
so that ``posturob-mj serve`` driven by :func:`drive` computes what ``posturob-mj run`` computes with the
same controller. A minimal loop::

    from posturob_mj.control.controllers import JointPD
    from posturob_mj.physics.parameters import Parameters
    from posturob_mj.twin.client import Client, LocalController

    with Client(("127.0.0.1", 5005)) as client:
        law = LocalController(JointPD.delayed(), Parameters())
        for state in client.states():          # until the twin says the run has ended
            client.send(state.seq, *law.command(state))
"""

from __future__ import annotations

import socket
import time
from collections.abc import Iterator

import numpy as np

from posturob_mj.control.controllers import Controller, SampledLoop
from posturob_mj.physics.parameters import Parameters
from posturob_mj.twin import protocol
from posturob_mj.twin.polling import Poller

__all__ = ["Client", "LocalController", "drive"]


class Client:
    """The controller's end of the twin's UDP link.

    Parameters
    ----------
    server : (str, int)
        The twin's address (``posturob-mj serve`` prints it).
    bind : (str, int)
        The client's own address; port 0 picks a free one.
    timeout_s : float
        :meth:`receive` gives up after this long without a state [s] (``TimeoutError``).
    spin_s : float
        Busy-poll the socket for up to this long before sleeping in the kernel [s], while states come
        that quickly (a lockstep twin; see :class:`~posturob_mj.twin.polling.Poller`); 0: always sleep.
    """

    def __init__(
        self,
        server=("127.0.0.1", 5005),
        *,
        bind=("127.0.0.1", 0),
        timeout_s: float = 5.0,
        spin_s: float = 0.0003,
    ):
        self.server = (socket.gethostbyname(server[0]), int(server[1]))
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(bind)
        self.sock.setblocking(False)
        self.timeout_s = timeout_s
        self._poller = Poller(self.sock, spin_s)
        #: wall time [s] at which the last state arrived
        self.received_at = float("nan")

    def __enter__(self) -> Client:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def close(self) -> None:
        self.sock.close()

    def hello(self) -> None:
        """Announce this client to the twin (it starts the run on the first one)."""
        self.sock.sendto(protocol.pack_command(protocol.HELLO_SEQ, 0.0, 0.0), self.server)

    def receive(self, timeout_s: float | None = None) -> protocol.State:
        """The next state datagram from the twin (others are skipped); ``TimeoutError`` after
        ``timeout_s`` (default: the client's) without one."""
        clock = time.perf_counter
        end = clock() + (self.timeout_s if timeout_s is None else timeout_s)
        while True:
            got = self._poller.recvfrom(end - clock())
            if got is None:
                raise TimeoutError(f"no state from the twin at {self.server[0]}:{self.server[1]}")
            self.received_at = clock()
            data, sender = got
            if sender != self.server:
                continue
            try:
                return protocol.unpack_state(data)
            except ValueError:
                continue

    def send(self, seq: int, Tl_Nm: float, Tt_Nm: float) -> None:
        """The torques [N m] for step ``seq``."""
        self.sock.sendto(protocol.pack_command(seq, Tl_Nm, Tt_Nm), self.server)

    def states(self, *, hello_every_s: float = 0.2) -> Iterator[protocol.State]:
        """Say hello, then yield every state until the twin's final one.

        The hello is repeated every ``hello_every_s`` until the first state comes (the twin may start
        after the client)."""
        start = time.perf_counter()
        while True:
            self.hello()
            try:
                state = self.receive(hello_every_s)
                break
            except TimeoutError:
                if time.perf_counter() - start > self.timeout_s:
                    raise
        while not state.final:
            yield state
            state = self.receive()


class LocalController:
    """One of our controllers, fed by the twin's states with ``run``'s timing.

    Parameters
    ----------
    controller : Controller
        Its law is made afresh at step 0.
    params : Parameters
        The robot's parameters (those of the served experiment).
    """

    def __init__(self, controller: Controller, params: Parameters):
        self.controller = controller
        self.params = params
        self.loop: SampledLoop | None = None

    def command(self, state: protocol.State) -> np.ndarray:
        """The torques ``[Tl, Tt]`` [N m] for the state's step."""
        k = state.seq
        if k == 0:
            self.loop = SampledLoop(
                self.controller, state.n_samples, state.dt_s, state.y, state.theta1_rad, params=self.params
            )
            self._k = -1
        elif self.loop is None:
            raise ValueError(f"LocalController: the run's step 0 was missed (first state: step {k})")
        if k <= self._k:  # a repeated state: the same answer
            return self.loop.commands[k] if self.loop.n_motor == 0 else self._tau
        for j in range(self._k, k):  # states lost on the way: their samples taken as the newest
            if j >= 0:
                self.loop.observe(j, state.y, state.theta1_rad)
        for j in range(self._k + 1, k):
            self.loop.torque(j)
        self._k = k
        self._tau = self.loop.torque(k)
        return self._tau


def drive(controller: Controller, params: Parameters, server=("127.0.0.1", 5005), **client) -> int:
    """Drive the twin at ``server`` with ``controller`` until the run ends; returns the steps answered."""
    steps = 0
    with Client(server, **client) as link:
        law = LocalController(controller, params)
        for state in link.states():
            Tl, Tt = law.command(state)
            link.send(state.seq, Tl, Tt)
            steps += 1
    return steps
