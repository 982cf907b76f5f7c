"""Falls, lift-off, slip and the centre of pressure at the foot's edge, found in a finished run.

Detection reads only the trajectory record (:class:`~posturob_mj.simulation.trajectory.Trajectory`), after
the run:
the engines stay free of experiment logic, and the same rules apply to either engine's record.

=============  ============================================================================================
kind           when (thresholds are the fields of :class:`EventRules`)
=============  ============================================================================================
toe_liftoff    contact mode: the toe's touch sensor reads zero (``Trajectory.contact[:, 0]`` false)
heel_liftoff   contact mode: the heel's touch sensor reads zero (``Trajectory.contact[:, 1]`` false)
touchdown      contact mode: a lifted toe or heel touches the platform again (detail says which)
slip           contact mode: the foot has slid ``slip_m`` along the platform from where it started
               (``foot_x``, which is relative to the platform), or slides faster than ``slip_speed_m_s``
               (the mean speed over ``slip_window_s``, which filters the contact's micro-vibration)
cop_edge       the centre of pressure comes within ``cop_margin_m`` of the toe (``Df``) or heel (``-Db``)
               edge of the sole; with a rigid foot it may also pass the edge (the foot would tip)
fall           the ankle-to-centre-of-mass line leans more than ``fall_com_angle_rad`` from the vertical,
               or (contact mode) the foot pitches more than ``fall_foot_pitch_rad`` on the platform
unphysical     the record holds a state the robot as built cannot be in: a joint folded half a turn
               (the torso through the leg, the leg through the foot) or the leg or torso more than
               ``UNPHYSICAL_DEPTH_M`` below the platform's top within its length (a model without
               joint stops or body contacts lets a fallen robot pass through itself and the platform);
               once per cause, and not a threshold of the rules: such a record is not physics
=============  ============================================================================================

A condition must hold for ``min_duration_s`` to count, and gaps shorter than that are bridged, so that a
soft contact's chatter is one lift-off, not fifty; the event's time is the first sample of the condition.
There is at most one ``fall`` and at most one displacement ``slip``.

Stopping: :func:`apply` detects after the whole run and, when ``stop_on_fall`` is set, truncates the
record ``stop_margin_s`` after the fall (the margin shows how the fall develops). The samples after that
were simulated but are dropped; a run that diverges *after* a fall is handled by the scenario (it reruns
up to the divergence and keeps the fall, see :meth:`posturob_mj.experiments.scenario.Scenario.run`).
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from posturob_mj.physics import analytic
from posturob_mj.simulation.trajectory import Event, Trajectory

__all__ = [
    "EventRules",
    "detect",
    "apply",
    "truncate",
    "MAX_EVENTS_PER_KIND",
    "unphysical",
    "UNPHYSICAL_DEPTH_M",
]

#: A run reports at most this many events of one kind (a chattering contact would otherwise flood it).
MAX_EVENTS_PER_KIND = 100
#: How far below the platform's top a point of the leg or torso may be before the state cannot exist
#: [m]: well beyond the soft contacts' sinking (~0.03 mm) and a body contact's penetration (mm).
UNPHYSICAL_DEPTH_M = 0.01
#: Half the length of the platform's top (``platform_top`` in ``models/posturob2.xml``) [m]: beyond it
#: there is no platform for a body to pass through.
PLATFORM_HALF_LENGTH_M = 0.5


@dataclasses.dataclass(frozen=True)
class EventRules:
    """Thresholds of event detection and what to do on a fall (SI units: m, s, rad).

    Parameters
    ----------
    stop_on_fall : bool
        Truncate the record ``stop_margin_s`` after a fall.
    stop_margin_s : float
        Record kept after the fall [s], >= 0.
    fall_com_angle_rad : float
        Centre-of-mass angle from the vertical (at the ankle) that counts as a fall [rad], > 0. The
        default, 15 deg, is well beyond the edge of the support (the toe edge ``Df`` = 0.15 m under a
        centre of mass about 0.9 m above the ankle is atan(0.15 / 0.9) = 9.5 deg).
    fall_foot_pitch_rad : float
        Foot pitch on the platform that counts as a fall [rad], > 0 (contact mode).
    slip_m : float
        Slide of the foot along the platform from its initial place that counts as a slip [m], > 0.
    slip_speed_m_s : float
        Sliding speed that counts as a slip [m/s], > 0.
    slip_window_s : float
        Window of the mean sliding speed [s], > 0.
    cop_margin_m : float
        Distance from the sole's edge within which the centre of pressure counts as at the edge [m].
    min_duration_s : float
        Shortest condition that counts, and longest gap bridged [s], >= 0.
    """

    stop_on_fall: bool = True
    stop_margin_s: float = 0.5
    fall_com_angle_rad: float = math.radians(15.0)
    fall_foot_pitch_rad: float = math.radians(15.0)
    slip_m: float = 0.005
    slip_speed_m_s: float = 0.05
    slip_window_s: float = 0.02
    cop_margin_m: float = 0.005
    min_duration_s: float = 0.005

    def __post_init__(self) -> None:
        if not isinstance(self.stop_on_fall, bool):
            raise ValueError(f"stop_on_fall: expected true or false, got {self.stop_on_fall!r}")
        for f in dataclasses.fields(self):
            if f.name == "stop_on_fall":
                continue
            v = getattr(self, f.name)
            positive = f.name not in ("stop_margin_s", "min_duration_s", "cop_margin_m")
            if (
                isinstance(v, bool)
                or not isinstance(v, (int, float))
                or not math.isfinite(v)
                or v < 0
                or (positive and v == 0)
            ):
                raise ValueError(
                    f"{f.name}: expected a finite number {'> 0' if positive else '>= 0'}, got {v!r}"
                )
            object.__setattr__(self, f.name, float(v))


def _runs(mask: np.ndarray, min_len: int) -> list[tuple[int, int]]:
    """Runs ``[start, end)`` of True in ``mask``: gaps shorter than ``min_len`` bridged, runs shorter
    than ``min_len`` dropped unless they reach the end of the record."""
    m = np.concatenate([[False], np.asarray(mask, dtype=bool), [False]])
    edges = np.flatnonzero(np.diff(m.astype(np.int8)))
    runs = [(int(a), int(b)) for a, b in zip(edges[::2], edges[1::2])]
    merged: list[list[int]] = []
    for a, b in runs:
        if merged and a - merged[-1][1] < min_len:
            merged[-1][1] = b
        else:
            merged.append([a, b])
    n = len(mask)
    return [(a, b) for a, b in merged if b - a >= max(min_len, 1) or b == n]


def _first(mask: np.ndarray, min_len: int) -> int | None:
    runs = _runs(mask, min_len)
    return runs[0][0] if runs else None


def detect(traj: Trajectory, rules: EventRules = EventRules()) -> tuple[Event, ...]:
    """The events of a run, in time order.

    Parameters
    ----------
    traj : Trajectory
        A record of either engine; lift-off, slip and foot pitch only exist in contact mode
        (``traj.meta["foot_mode"] == "contact"``).
    rules : EventRules

    Returns
    -------
    tuple of Event
    """
    n = len(traj)
    if n == 0:
        return ()
    t = np.asarray(traj.time)
    dt = float(t[1] - t[0]) if n > 1 else float(traj.meta.get("dt", 1e-3))
    min_len = max(1, round(rules.min_duration_s / dt))
    contact_mode = traj.meta.get("foot_mode") == "contact"
    p = traj.params
    found: list[Event] = []

    def add(kind: str, k: int, detail: str) -> None:
        found.append(Event(float(t[k]), kind, detail))

    if contact_mode:
        for col, part in ((0, "toe"), (1, "heel")):
            lifted = ~np.asarray(traj.contact)[:, col]
            for a, b in _runs(lifted, min_len)[:MAX_EVENTS_PER_KIND]:
                add(f"{part}_liftoff", a, f"{part} off the platform")
                if b < n:
                    add("touchdown", b, f"{part} back on the platform")
        foot_x = np.asarray(traj.foot)[:, 0]
        slide = np.abs(foot_x - foot_x[0])
        k = _first(slide > rules.slip_m, 1)
        if k is not None:
            add(
                "slip",
                k,
                f"foot slid {slide[k] * 1e3:.1f} mm along the platform (threshold {rules.slip_m * 1e3:g} mm)",
            )
        w = max(1, round(rules.slip_window_s / dt))
        if n > w:
            speed = np.zeros(n)
            speed[w:] = np.abs(foot_x[w:] - foot_x[:-w]) / (w * dt)
            for a, _ in _runs(speed > rules.slip_speed_m_s, min_len)[:MAX_EVENTS_PER_KIND]:
                add("slip", a, f"foot sliding at {speed[a]:.3g} m/s (threshold {rules.slip_speed_m_s:g} m/s)")

    cop = np.asarray(traj.cop, dtype=float)
    known = np.isfinite(cop)
    c = np.where(known, cop, 0.0)
    for edge, mask, name in (
        (p.Df, known & (c >= p.Df - rules.cop_margin_m), "toe"),
        (p.Db, known & (c <= -p.Db + rules.cop_margin_m), "heel"),
    ):
        for a, _ in _runs(mask, min_len)[:MAX_EVENTS_PER_KIND]:
            beyond = " (beyond it: a free foot would tip)" if abs(c[a]) > edge else ""
            label, at = ("Df", edge) if name == "toe" else ("-Db", -edge)
            add(
                "cop_edge",
                a,
                f"centre of pressure {c[a]:+.4f} m at the {name} edge ({label} = {at:+g} m){beyond}",
            )

    lean = np.abs(traj.com_angle)
    fall_com = _first(lean > rules.fall_com_angle_rad, min_len)
    fall_foot = None
    if contact_mode:
        pitch = np.abs(np.asarray(traj.foot)[:, 2])
        fall_foot = _first(pitch > rules.fall_foot_pitch_rad, min_len)
    candidates = [k for k in (fall_com, fall_foot) if k is not None]
    if candidates:
        k = min(candidates)
        if k == fall_com:
            detail = (
                f"centre of mass {math.degrees(traj.com_angle[k]):+.1f} deg from the vertical "
                f"(threshold {math.degrees(rules.fall_com_angle_rad):g} deg)"
            )
        else:
            detail = (
                f"foot pitched {math.degrees(traj.foot[k, 2]):+.1f} deg on the platform "
                f"(threshold {math.degrees(rules.fall_foot_pitch_rad):g} deg)"
            )
        add("fall", k, detail)
    found += unphysical(traj)
    order = {"fall": 0}
    return tuple(sorted(found, key=lambda e: (e.time, order.get(e.kind, 1), e.kind)))


def unphysical(traj: Trajectory) -> list[Event]:
    """``unphysical`` events: the first sample of each state the robot as built cannot be in.

    A joint folded half a turn or more (``|theta2|`` or ``|theta3|`` >= pi), or the hip, the imu on the
    torso or a segment's centre of mass more than :data:`UNPHYSICAL_DEPTH_M` below the platform's top
    within :data:`PLATFORM_HALF_LENGTH_M` of the ankle axis, along the platform. Positions are taken in
    the platform's frame (the foot's pose on it included), so a tilted platform changes nothing.
    """
    if len(traj) == 0:
        return []
    t = np.asarray(traj.time)
    out: list[Event] = []
    state = np.asarray(traj.state)
    folds = (("theta2", "the leg through the foot"), ("theta3", "the torso through the leg"))
    for j, (name, what) in enumerate(folds):
        folded = np.flatnonzero(np.abs(state[:, j]) >= math.pi)
        if folded.size:
            k = folded[0]
            detail = f"{name} = {math.degrees(state[k, j]):+.0f} deg: {what} (no joint stop held it)"
            out.append(Event(float(t[k]), "unphysical", detail))
    foot = np.asarray(traj.foot)
    pts = analytic.segment_points(traj.params, state[:, :2], foot[:, 2], foot[:, 0])
    for name in ("hip", "imu", "com_leg", "com_torso"):
        X = pts[name][:, 0]
        height = pts[name][:, 1] + foot[:, 1] + traj.params.L1  # above the platform's top
        below = np.flatnonzero((height < -UNPHYSICAL_DEPTH_M) & (np.abs(X) <= PLATFORM_HALF_LENGTH_M))
        if below.size:
            k = below[0]
            label = name.replace("com_", "centre of mass of the ")
            detail = (
                f"{label} {-height[k] * 1e3:.0f} mm below the platform's top: it passes through the "
                "platform (no body contact held it)"
            )
            out.append(Event(float(t[k]), "unphysical", detail))
            break
    return out


def truncate(traj: Trajectory, end_s: float) -> Trajectory:
    """The record up to and including time ``end_s`` [s] (events after it dropped); two samples at least,
    so that the record keeps a sampling interval."""
    k = int(np.searchsorted(traj.time, end_s, side="right"))
    k = max(2, min(k, len(traj)))
    if k == len(traj):
        return traj
    kept = tuple(e for e in traj.events if e.time <= traj.time[k - 1])
    return dataclasses.replace(traj.rows(slice(None, k)), events=kept)


def apply(traj: Trajectory, rules: EventRules = EventRules()) -> Trajectory:
    """The record with its events, truncated ``stop_margin_s`` after a fall if ``stop_on_fall``.

    A truncated record says so in its metadata: ``stopped_on_fall`` (true) and ``stopped_at_s``.
    """
    found = detect(traj, rules)
    out = dataclasses.replace(traj, events=tuple(traj.events) + found)
    falls = [e for e in found if e.kind == "fall"]
    if rules.stop_on_fall and falls:
        end = falls[0].time + rules.stop_margin_s
        if end < traj.time[-1]:
            out = truncate(out, end)
            out = dataclasses.replace(
                out, meta={**out.meta, "stopped_on_fall": True, "stopped_at_s": float(out.time[-1])}
            )
    return out
