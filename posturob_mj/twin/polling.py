"""Waiting for the next datagram: a short busy poll, then the kernel.

A process that sleeps in the kernel until a datagram comes pays for its wake-up (on a virtual machine whose
idle cores halt, tens to hundreds of microseconds), twice per step of a lockstep loop (once at each end). A
busy poll of a non-blocking socket sees the datagram within a microsecond of its arrival, but takes a
whole core while it waits, and on a machine whose cores are all busy it competes with the processes
that want them, the partner among them. :class:`Poller` polls for at most ``spin_s`` and then sleeps in
the kernel; ``FAILURES`` polls in a row that came to nothing (the partner took longer than ``spin_s``:
it answers once a millisecond, as the twin in real time, or not at all) or that the kernel interrupted
to run another process (the cores are contended) turn polling off for ``BACKOFF_S``. So a partner that
answers quickly on a machine with a core to spare (a lockstep loop) is polled for; anything else is
slept for, and no core is spun for longer than ``FAILURES * spin_s`` in ``BACKOFF_S``.

The poll asks the kernel whether a datagram is waiting (:func:`ready`, a ``poll`` with no timeout, a
third of a microsecond) rather than trying to read one (a failed read raises, three times as long), so
that a datagram is seen sooner and the waiting costs less.
"""

from __future__ import annotations

import math
import select
import socket
import time

__all__ = ["Poller", "ready", "FAILURES", "BACKOFF_S", "PREEMPTED_S"]

#: After this many polls in a row that came to nothing, or were preempted, no polling for ``BACKOFF_S``.
FAILURES = 3
#: [s]
BACKOFF_S = 0.1
#: A gap this long between two reads of the clock in a poll: the process was preempted [s] (a poll of
#: the socket takes about a microsecond; an interrupt some microseconds).
PREEMPTED_S = 50e-6


def ready(sock: socket.socket):
    """A function of no arguments, true when a datagram (or an error) is waiting on ``sock``, without
    waiting (``select.poll`` where the platform has it, else ``select.select``)."""
    if hasattr(select, "poll"):
        poll = select.poll()
        poll.register(sock, select.POLLIN)
        return lambda: poll.poll(0)
    return lambda: select.select([sock], [], [], 0.0)[0]


class Poller:
    """Receives datagrams from a non-blocking UDP socket, polling first while the partner answers quickly.

    Parameters
    ----------
    sock : socket.socket
        Non-blocking (``sock.setblocking(False)``).
    spin_s : float
        Longest busy poll before sleeping in the kernel [s]; 0 never polls.
    bufsize : int
        Largest datagram read [bytes] (a longer one is cut to this length).
    """

    def __init__(self, sock: socket.socket, spin_s: float, bufsize: int = 65536):
        if not (math.isfinite(spin_s) and spin_s >= 0.0):
            raise ValueError(f"spin_s: expected a non-negative number of seconds, got {spin_s!r}")
        self.sock = sock
        self.spin_s = float(spin_s)
        self.bufsize = bufsize
        self._ready = ready(sock)
        self._buf = bytearray(bufsize)
        self._view = memoryview(self._buf)
        #: how long the last wait took [s] (a datagram already waiting: 0)
        self.waited_s = 0.0
        self._quiet_until = -math.inf
        self._failures = 0

    def recvfrom(self, timeout_s: float) -> tuple[bytes, tuple] | None:
        """The next datagram and its sender, or ``None`` after ``timeout_s`` [s] without one.

        ``OSError`` other than "nothing to read" (e.g. an ICMP port unreachable reported by the kernel)
        is raised, as by :meth:`socket.socket.recvfrom`."""
        got = self.recvfrom_into(self._buf, timeout_s)
        return None if got is None else (bytes(self._view[: got[0]]), got[1])

    def recvfrom_into(self, buf, timeout_s: float) -> tuple[int, tuple] | None:
        """As :meth:`recvfrom`, the datagram written into the writable buffer ``buf`` (no allocation:
        a loop reuses one buffer, as large as the largest datagram to be read): its length [bytes] and
        its sender, or ``None`` after ``timeout_s`` [s] without one."""
        recv, waiting, clock = self.sock.recvfrom_into, self._ready, time.perf_counter
        start = clock()
        if self.spin_s > 0.0 and start >= self._quiet_until:
            end = start + min(self.spin_s, timeout_s)
            last = start
            while True:
                if waiting():
                    try:
                        got = recv(buf)
                    except (BlockingIOError, InterruptedError):
                        got = None
                    if got is not None:
                        self.waited_s = clock() - start
                        self._failures = 0
                        return got
                now = clock()
                if now - last > PREEMPTED_S or now >= end:
                    self._failures += 1
                    if self._failures >= FAILURES:
                        self._failures = 0
                        self._quiet_until = now + BACKOFF_S
                    break
                last = now
        while True:
            try:
                got = recv(buf)
            except (BlockingIOError, InterruptedError):
                left = start + timeout_s - clock()
                if left <= 0.0:
                    self.waited_s = clock() - start
                    return None
                select.select([self.sock], [], [], left)
                continue
            self.waited_s = clock() - start
            return got
