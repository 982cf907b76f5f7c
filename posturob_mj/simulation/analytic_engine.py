"""Simulation of the analytic model: fixed-step fourth-order Runge–Kutta, one trajectory record out.

The integrator takes the same steps as MuJoCo's ``RK4`` integrator with the same ``dt``, and applies
inputs with the same timing, so that the two engines can be compared sample by sample:

* the platform motion is evaluated exactly at every Runge–Kutta stage (it is a known function of time);
* open-loop torques are sampled at the middle of each step and held over it (midpoint zero-order
  hold, second-order accurate), as the MuJoCo engine writes ``ctrl``; the push is held at its mean over
  the step (:meth:`~posturob_mj.stimuli.disturbance.Disturbance.force_held`), so that each step
  carries its impulse, also a push shorter than a step, as the MuJoCo engine writes ``xfrc_applied``;
* a controller follows :mod:`posturob_mj.control.controllers`: sampled (one-sample transport delay plus its
  own
  sensory and motor delays), or evaluated at every stage if it is ``continuous``.

Sample ``k`` of the record holds the state at ``t_k = k dt``, the inputs applied over ``[t_k, t_k+dt)``
and the outputs computed from both.
"""

from __future__ import annotations

import dataclasses
import math
import os
from collections.abc import Callable

import numpy as np

from posturob_mj.control.controllers import Controller, SampledLoop
from posturob_mj.physics import analytic
from posturob_mj.physics import robot as robot_model
from posturob_mj.physics.parameters import Parameters
from posturob_mj.physics.robot import Robot
from posturob_mj.simulation.sensors import SensorRun
from posturob_mj.simulation.trajectory import (
    DIVERGED_RAD,
    DivergenceError,
    RecordFiles,
    Trajectory,
    piece_bounds,
    rigid_foot,
    run_description,
)
from posturob_mj.stimuli.disturbance import Disturbance

__all__ = ["simulate", "rk4_batch", "platform_from_samples", "LEFT_LIMIT_STEPS"]

#: How far before a sample, in steps, a step's last Runge-Kutta stage evaluates the platform: its left
#: limit, so that a stimulus that jumps on a sample jumps at the step's end, not inside the step.
LEFT_LIMIT_STEPS = 1e-9


def _check_run(duration_s: float, dt: float) -> int:
    if not (math.isfinite(dt) and dt > 0):
        raise ValueError(f"dt: expected a positive time step [s], got {dt!r}")
    if not (math.isfinite(duration_s) and duration_s > 0):
        raise ValueError(f"duration_s: expected a positive duration [s], got {duration_s!r}")
    n = round(duration_s / dt)
    if n < 1:
        raise ValueError(f"duration_s: expected at least one step of {dt} s, got {duration_s!r}")
    return n


def simulate(
    params: Parameters = Parameters(),
    disturbance: Disturbance = Disturbance(),
    controller: Controller | None = None,
    *,
    duration_s: float,
    dt: float = 1e-3,
    x0=(0.0, 0.0, 0.0, 0.0),
    torques: Callable | None = None,
    variant: str = "physics",
    platform: Callable | None = None,
    meta: dict | None = None,
    progress: Callable[[float], None] | None = None,
    robot: Robot | None = None,
    record_to: str | os.PathLike | None = None,
) -> Trajectory:
    """Run the analytic model and return its :class:`~posturob_mj.simulation.trajectory.Trajectory`.

    Parameters
    ----------
    params : Parameters
    disturbance : Disturbance
        Platform tilt and translation, and the push Fe.
    controller : Controller, optional
        Closed-loop torques; mutually exclusive with ``torques``. Default: no torque.
    duration_s : float
        Length of the run [s]; the record has ``round(duration_s / dt) + 1`` samples.
    dt : float
        Step [s].
    x0 : array_like, shape (4,)
        Initial ``[theta2, theta3, theta2_dot, theta3_dot]``.
    torques : callable, optional
        Open-loop torques ``t -> [Tl, Tt]`` [N m], sampled at mid-step and held; with a controller,
        they are added to its torques (a feedforward pattern on a stabilized robot).
    variant : {"physics", "seed"}
        Which equations to integrate (``"seed"``: the document's S-function).
    platform : callable, optional
        ``t -> [x, x_dot, x_ddot, theta1, theta1_dot, theta1_ddot]`` overriding the disturbance's
        platform (used to replay the platform motion that MuJoCo realized).
    meta : dict, optional
        Extra metadata for the record.
    progress : callable, optional
        Told the fraction done (0 to 1) every 1 % of the run.
    robot : Robot, optional
        The robot as built (:mod:`posturob_mj.physics.robot`): muscles, friction, stops, sensors; default
        the ideal robot. See :func:`_simulate_robot`.
    record_to : path-like, optional
        A folder where the record is written piece by piece as the run goes
        (:class:`~posturob_mj.simulation.trajectory.RecordFiles`; the record returned is a view of those
        files), so that memory does not grow with the run's length; default in memory. The run goes in
        pieces either way (:func:`~posturob_mj.simulation.trajectory.piece_bounds`) and the record does
        not depend on them. The robot as built runs in one piece, in memory.

    Returns
    -------
    Trajectory
    """
    n = _check_run(duration_s, dt)
    x0 = np.asarray(x0, dtype=float)
    if x0.shape != (4,) or not np.all(np.isfinite(x0)):
        raise ValueError(
            f"x0: expected 4 finite numbers [theta2, theta3, theta2_dot, theta3_dot], got {x0.tolist()}"
        )
    analytic._check_variant(variant)
    platform_fn = platform if platform is not None else disturbance.platform

    def inputs(a: int, b: int):
        """Samples ``a .. b - 1`` of everything that is a known function of time, evaluated once,
        vectorized: their times, the platform at the stage times t_k, t_k + dt/2 (the two middle
        stages share it) and at the end of the step, the command, the push's mean over each step and
        the ZOH torques at t_k + dt/2. The last stage of step k is evaluated just before t_{k+1} (its
        left limit), so that a stimulus whose acceleration jumps on a sample (a raised cosine's edges)
        is integrated exactly."""
        t = np.arange(a, b) * dt
        t_mid = t + 0.5 * dt
        plat = np.asarray(platform_fn(t), dtype=float)
        plat_mid = np.asarray(platform_fn(t_mid), dtype=float)
        plat_end = np.asarray(platform_fn(t + dt * (1.0 - LEFT_LIMIT_STEPS)), dtype=float)
        command = np.asarray(disturbance.platform(t), dtype=float)
        Fe = np.asarray(disturbance.force_held(t, dt), dtype=float)
        ff = (
            np.zeros((b - a, 2))
            if torques is None
            else np.asarray(torques(t_mid), dtype=float).reshape(b - a, 2)
        )
        return t, plat, plat_mid, plat_end, command, Fe, ff

    meta = {**run_description(disturbance, controller), **(meta or {})}
    if robot is not None and not robot.ideal:
        if variant != "physics":
            raise ValueError("variant: the robot as built runs on the physics variant only")
        t, plat, plat_mid, plat_end, command, Fe, ff = inputs(0, n + 1)
        return _simulate_robot(
            params,
            robot,
            controller,
            n=n,
            dt=dt,
            x0=x0,
            t=t,
            plat=plat,
            plat_mid=plat_mid,
            plat_end=plat_end.tolist(),
            command=command,
            Fe=Fe,
            ff=ff.tolist(),
            meta=meta,
            progress=progress,
        )
    c = analytic.coefficients(params)
    seed = variant == "seed"

    def qdd(x, tau, pl, fe):
        u7 = (tau[0], tau[1], pl[2], pl[3], pl[4], pl[5], fe)
        if seed:
            return analytic.derivatives(params, x, u7, variant="seed")[2:]
        return analytic.joint_accelerations(c, x[0], x[1], x[2], x[3], *u7, sin=math.sin, cos=math.cos)

    # The run goes in pieces, each recorded as it ends: memory holds one piece, whatever the run's length.
    pieces = piece_bounds(n + 1)
    first = inputs(*pieces[0])
    plat0 = first[1][0]
    loop = law = None
    if controller is not None:
        if controller.continuous:
            law = controller.law(params, dt).continuous_torques
        else:
            # held still before the run: the holding torques, G(q, theta1)
            hold = analytic.gravity_terms(params, plat0[3] + x0[0], plat0[3] + x0[0] + x0[1])
            y_init = analytic.outputs(params, x0, _u(hold, plat0, 0.0), variant=variant)
            loop = SampledLoop(controller, n + 1, dt, y_init, plat0[3], params=params)
    xk = tuple(x0.tolist())
    report = max(1, n // 100)
    record = [] if record_to is None else RecordFiles(record_to, n + 1)
    try:
        for a, b in pieces:
            t, plat, plat_mid, plat_end, command, Fe, ff = first if a == 0 else inputs(a, b)
            plat_list, plat_mid_list, plat_end_list = plat.tolist(), plat_mid.tolist(), plat_end.tolist()
            Fe_list, ff_list = Fe.tolist(), ff.tolist()
            X = np.empty((b - a, 4))
            TAU = np.empty((b - a, 2))
            X[0] = xk
            for j in range(b - a):
                k = a + j
                if progress is not None and k % report == 0:
                    progress(k / n)
                x = X[j]
                pl0, plm, pl1 = plat_list[j], plat_mid_list[j], plat_end_list[j]
                # -- torques for this step: the controller's plus the open-loop pattern
                if law is not None:
                    t_law = law(xk, pl0[3])
                    tau = (t_law[0] + ff_list[j][0], t_law[1] + ff_list[j][1])
                elif loop is not None:
                    t_loop = loop.torque(k)
                    tau = (t_loop[0] + ff_list[j][0], t_loop[1] + ff_list[j][1])
                else:
                    tau = tuple(ff_list[j])
                TAU[j] = tau
                if k == n:
                    break
                # -- one RK4 step, on Python floats (the hot loop: no small-array allocations)
                xn = _rk4_step(qdd, law, xk, tau, ff_list[j], pl0, plm, pl1, Fe_list[j], dt)
                if not (
                    all(map(math.isfinite, xn)) and abs(xn[0]) < DIVERGED_RAD and abs(xn[1]) < DIVERGED_RAD
                ):
                    raise DivergenceError((k + 1) * dt, f"state {xn}")
                if j + 1 < b - a:
                    X[j + 1] = xn
                xk_prev, xk = xk, tuple(xn)
                if loop is not None:
                    u7 = (tau[0], tau[1], pl0[2], pl0[3], pl0[4], pl0[5], Fe_list[j])
                    y = (
                        analytic.outputs(params, x, u7, variant="seed")
                        if seed
                        else analytic.outputs_scalar(params, xk_prev, u7)
                    )
                    loop.observe(k, y, pl0[3])
            U = np.concatenate([TAU, plat[:, 2:6], Fe[:, None]], 1)
            Y = analytic.outputs(params, X, U, variant=variant)
            record.append(_record(params, t, X, U, Y, plat, command, dt, variant, meta))
    except BaseException:
        if record_to is not None:
            record.close()
        raise
    fields = {"params": params, "meta": _record_meta(dt, variant, meta)}
    return Trajectory.joined(record, **fields) if record_to is None else record.trajectory(**fields)


def _simulate_robot(
    params, robot, controller, *, n, dt, x0, t, plat, plat_mid, plat_end, command, Fe, ff, meta, progress
) -> Trajectory:
    """The analytic model of the robot as built: the same RK4 steps and input timing as :func:`simulate`.

    * Muscles: the state grows by the four pressures, integrated by the same RK4 steps with the valves'
      first-order lag; the torque command of each step (controller plus open-loop pattern) is turned into
      pressure commands by :func:`posturob_mj.physics.robot.allocate` and held over the step, and the
      joint torques are the muscles' at every stage (:func:`posturob_mj.physics.robot.muscle_torques`).
      The record's torques ``Tl, Tt`` are the muscles' at each sample, as MuJoCo's ``jointactfrc``.
    * Friction: :func:`posturob_mj.physics.robot.friction_torques` at every stage.
    * Sensors: the controller sees the :class:`~posturob_mj.simulation.sensors.SensorRun` reading of
      each sample; the record keeps the true outputs and adds the measured ones.
    * Stops: the run ends at the first sample beyond a joint's range, or with the leg's or torso's axis
      (hip, head) below the platform's top; ``meta["stopped"]`` says when and which, since the model
      no longer holds there.

    A controller runs sampled (like the lab's 1 kHz loop) whenever muscles or sensors are on, since its
    command must pass through the valves or its input through the sensors; otherwise a ``continuous``
    one is evaluated at every stage, as for the ideal robot.
    """
    c = analytic.coefficients(params)
    mus, fr = robot.muscles, robot.friction
    levers = (params.Dla, params.Dta)
    friction_on = fr.active
    sensed = robot.sensors.active
    continuous = controller is not None and bool(controller.continuous) and mus is None and not sensed
    law = controller.law(params, dt).continuous_torques if continuous else None
    plat_list, plat_mid_list, Fe_list = plat.tolist(), plat_mid.tolist(), Fe.tolist()
    sin, cos = math.sin, math.cos

    X = np.empty((n + 1, 4))
    TAU = np.empty((n + 1, 2))
    TAU_JOINT = np.empty((n + 1, 2))  # actuator plus friction: what the outputs' equations see
    X[0] = x0
    loop = sensors = None
    first = tuple(ff[0])
    if controller is not None:
        if not continuous:
            hold = analytic.gravity_terms(params, plat[0, 3] + x0[0], plat[0, 3] + x0[0] + x0[1])
            y_init = analytic.outputs(params, x0, _u(hold, plat[0], 0.0))
            if sensed:
                sensors = SensorRun(robot.sensors, n + 1, dt, y_init)
                y_init = sensors.initial
            loop = SampledLoop(controller, n + 1, dt, y_init, plat[0, 3], params=params)
            first = (loop.first[0] + ff[0][0], loop.first[1] + ff[0][1])
    P = None
    PRESS = PCMD = None
    if mus is not None:
        P = robot_model.allocate(mus, levers, first).tolist()
        PRESS = np.empty((n + 1, 4))
        PCMD = np.empty((n + 1, 4))
        inv_tv = 1.0 / mus.time_constant_s
        alloc = robot_model.allocator(mus, levers)

    def joint_torques(xs, p_or_tau):
        if mus is not None:
            t0, t1 = robot_model.muscle_torques(mus, levers, xs[0], xs[1], p_or_tau)
        else:
            t0, t1 = p_or_tau
        if friction_on:
            f0, f1 = robot_model.friction_torques(fr, xs[2], xs[3])
            return t0 + f0, t1 + f1
        return t0, t1

    def deriv(xs, pl, fe, held, ffk, pcmd):
        if mus is not None:
            tau = joint_torques(xs, xs[4:])
        elif law is not None:
            t_law = law(xs[:4], pl[3])
            tau = joint_torques(xs, (t_law[0] + ffk[0], t_law[1] + ffk[1]))
        else:
            tau = joint_torques(xs, held)
        a = analytic.joint_accelerations(
            c, xs[0], xs[1], xs[2], xs[3], tau[0], tau[1], pl[2], pl[3], pl[4], pl[5], fe, sin=sin, cos=cos
        )
        out = [xs[2], xs[3], float(a[0]), float(a[1])]
        if mus is not None:
            out.extend((pc - pi) * inv_tv for pc, pi in zip(pcmd, xs[4:]))
        return out

    xk = list(map(float, x0)) + (P if P is not None else [])
    stopped = None
    ranges = robot.stops.ranges_rad if robot.stops is not None else None
    report = max(1, n // 100)
    last = n
    for k in range(n + 1):
        if progress is not None and k % report == 0:
            progress(k / n)
        pl0, plm, pl1 = plat_list[k], plat_mid_list[k], plat_end[k]
        if law is not None:
            t_law = law(tuple(xk[:4]), pl0[3])
            cmd = (t_law[0] + ff[k][0], t_law[1] + ff[k][1])
        elif loop is not None:
            t_loop = loop.torque(k)
            cmd = (t_loop[0] + ff[k][0], t_loop[1] + ff[k][1])
        else:
            cmd = tuple(ff[k])
        pcmd = None
        if mus is not None:
            pcmd = alloc(cmd[0], cmd[1])
            PCMD[k] = pcmd
            PRESS[k] = xk[4:]
            TAU[k] = robot_model.muscle_torques(mus, levers, xk[0], xk[1], xk[4:])
        else:
            TAU[k] = cmd
        TAU_JOINT[k] = joint_torques(xk, xk[4:] if mus is not None else cmd)
        if loop is not None:
            u7 = (TAU_JOINT[k, 0], TAU_JOINT[k, 1], pl0[2], pl0[3], pl0[4], pl0[5], Fe_list[k])
            y = analytic.outputs_scalar(params, xk[:4], u7)
            loop.observe(k, sensors.measure(k, y) if sensors is not None else y, pl0[3])
        if k == n:
            break
        h, fe = dt, Fe_list[k]
        k1 = deriv(xk, pl0, fe, cmd, ff[k], pcmd)
        k2 = deriv([a + 0.5 * h * b for a, b in zip(xk, k1)], plm, fe, cmd, ff[k], pcmd)
        k3 = deriv([a + 0.5 * h * b for a, b in zip(xk, k2)], plm, fe, cmd, ff[k], pcmd)
        k4 = deriv([a + h * b for a, b in zip(xk, k3)], pl1, fe, cmd, ff[k], pcmd)
        xn = [a + h / 6.0 * (p + 2.0 * q + 2.0 * r + s) for a, p, q, r, s in zip(xk, k1, k2, k3, k4)]
        if not (all(map(math.isfinite, xn)) and abs(xn[0]) < DIVERGED_RAD and abs(xn[1]) < DIVERGED_RAD):
            raise DivergenceError((k + 1) * dt, f"state {xn[:4]}")
        X[k + 1] = xn[:4]
        xk = xn
        if ranges is not None:
            stopped = _first_stop(params, ranges, xn[0], xn[1])
            if stopped is not None:
                last = k + 1
                stopped = {"time_s": last * dt, "what": stopped}
                break
    m = last + 1
    if stopped is not None:
        # the last sample's inputs: those of the state where the model stopped holding
        if mus is not None:
            PRESS[last] = xk[4:]
            PCMD[last] = PCMD[last - 1]
            TAU[last] = robot_model.muscle_torques(mus, levers, xk[0], xk[1], xk[4:])
        else:
            TAU[last] = TAU[last - 1]
        TAU_JOINT[last] = joint_torques(xk, xk[4:] if mus is not None else TAU[last])
    X, TAU, TAU_JOINT, t = X[:m], TAU[:m], TAU_JOINT[:m], t[:m]
    plat, command, Fe = plat[:m], command[:m], Fe[:m]
    U = np.concatenate([TAU, plat[:, 2:6], Fe[:, None]], 1)
    Y = analytic.outputs(params, X, np.concatenate([TAU_JOINT, plat[:, 2:6], Fe[:, None]], 1))
    extra = {}
    if mus is not None:
        extra["pressure"] = PRESS[:m]
        extra["pressure_command"] = PCMD[:m]
    if robot.sensors.active:
        if sensors is None:  # no controller read them: the same readings, after the run
            sensors = SensorRun(robot.sensors, m, dt, Y[0])
            for k in range(m):
                sensors.measure(k, Y[k])
        extra["measured"] = sensors.measured[:m]
    info = {"robot": robot.name}
    if stopped is not None:
        info["stopped"] = stopped
    traj = _record(params, t, X, U, Y, plat, command, dt, "physics", {**info, **(meta or {})})
    return dataclasses.replace(traj, extra=extra)


def _first_stop(params, ranges, th2, th3) -> str | None:
    """Which joint stop or body contact the posture ``(th2, th3)`` (platform frame) reaches, if any.

    Body contact: the hip or the torso's head (``Lv`` above the hip) below the platform's top, ``L1``
    below the ankle axis, in the platform's frame (the foot is welded to the platform).
    """
    for name, q, (lo, hi) in (("ankle", th2, ranges[0]), ("hip", th3, ranges[1])):
        if q <= lo or q >= hi:
            span = f"range {math.degrees(lo):g} to {math.degrees(hi):g}"
            return f"{name} stop at {math.degrees(q):.2f} deg ({span})"
    z_hip = params.L2 * math.cos(th2)
    z_head = z_hip + params.Lv * math.cos(th2 + th3)
    if z_hip <= -params.L1 or z_head <= -params.L1:
        return "body contact with the platform"
    return None


def _rk4_step(qdd, law, x, tau, ff, pl0, plm, pl1, fe, h):
    """One classical Runge-Kutta step of the state (theta2, theta3, theta2_dot, theta3_dot).

    With a continuous ``law`` the torque is re-evaluated at every stage and ``ff`` added; otherwise
    ``tau`` is held.
    """

    def stage(xs, pl):
        if law is None:
            t = tau
        else:
            t_law = law(xs, pl[3])
            t = (t_law[0] + ff[0], t_law[1] + ff[1])
        a = qdd(xs, t, pl, fe)
        return xs[2], xs[3], float(a[0]), float(a[1])

    k1 = stage(x, pl0)
    k2 = stage(tuple(xi + 0.5 * h * ki for xi, ki in zip(x, k1)), plm)
    k3 = stage(tuple(xi + 0.5 * h * ki for xi, ki in zip(x, k2)), plm)
    k4 = stage(tuple(xi + h * ki for xi, ki in zip(x, k3)), pl1)
    return [xi + h / 6.0 * (a + 2.0 * b + 2.0 * c + d) for xi, a, b, c, d in zip(x, k1, k2, k3, k4)]


def _u(tau, pl, fe):
    return np.array([tau[0], tau[1], pl[2], pl[3], pl[4], pl[5], fe])


def _record_meta(dt, variant, meta) -> dict:
    return {"engine": "analytic", "foot_mode": "rigid", "dt": dt, "variant": variant, **(meta or {})}


def _record(params, t, X, U, Y, plat, command, dt, variant, meta) -> Trajectory:
    com = analytic.centre_of_mass(params, X[:, :2], plat[:, 3], plat[:, 0])
    contact, foot = rigid_foot(len(t))
    return Trajectory(
        time=t,
        state=X,
        inputs=U,
        outputs=Y,
        platform=plat,
        platform_command=command,
        com=com,
        cop=analytic.centre_of_pressure(params, Y[:, 8], Y[:, 9]),
        contact=contact,
        foot=foot,
        params=params,
        meta=_record_meta(dt, variant, meta),
    )


def rk4_batch(
    params: Parameters,
    platform: Callable,
    law: Callable,
    x0,
    *,
    dt: float,
    n: int,
    push: Callable | None = None,
) -> np.ndarray:
    """Integrate a batch of trials at once with a continuous state-feedback law.

    Parameters
    ----------
    params : Parameters
    platform : callable
        ``t -> (B, 6)`` platform motion of each trial at time ``t`` (a float).
    law : callable
        ``(x (B, 4), theta1 (B,)) -> (B, 2)`` torques.
    x0 : array_like, shape (B, 4)
    dt : float
    n : int
        Number of steps.
    push : callable, optional
        ``t -> (B,)`` push Fe [N], held over each step at its midpoint value.

    Returns
    -------
    ndarray, shape (n + 1, B, 4)
    """
    c = analytic.coefficients(params)
    x = np.array(x0, dtype=float)
    out = np.empty((n + 1,) + x.shape)
    out[0] = x

    def f(x, pl, fe):
        tau = law(x, pl[:, 3])
        a0, a1 = analytic.joint_accelerations(
            c,
            x[:, 0],
            x[:, 1],
            x[:, 2],
            x[:, 3],
            tau[:, 0],
            tau[:, 1],
            pl[:, 2],
            pl[:, 3],
            pl[:, 4],
            pl[:, 5],
            fe,
        )
        return np.stack([x[:, 2], x[:, 3], a0, a1], 1)

    for k in range(n):
        t0 = k * dt
        p0, pm, p1 = platform(t0), platform(t0 + 0.5 * dt), platform(t0 + dt)
        fe = 0.0 if push is None else push(t0 + 0.5 * dt)
        k1 = f(x, p0, fe)
        k2 = f(x + 0.5 * dt * k1, pm, fe)
        k3 = f(x + 0.5 * dt * k2, pm, fe)
        k4 = f(x + dt * k3, p1, fe)
        x = x + dt / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)
        out[k + 1] = x
    return out


def platform_from_samples(time, platform, command: Callable, *, release: Callable | None = None) -> Callable:
    """A continuous platform motion through recorded samples, for replaying a MuJoCo run.

    The realized motion is the commanded one plus the drive's tracking error. The command is a known
    function; the error is taken with constant acceleration within each step, chosen so that the
    reconstruction starts each step on the recorded position and velocity and ends it on the next
    recorded velocity: it carries the step's mean acceleration, which is what the robot integrates.
    (Interpolating the recorded velocities smoothly instead would turn the drive's per-step ripple into
    large spurious accelerations.) The command's velocity at a step's end is its left limit, so that a
    command whose velocity jumps on a sample (a sine switched on without a fade) jumps there, and the
    step before it keeps the acceleration the drive realized in it; a time ``LEFT_LIMIT_STEPS`` before a
    sample (the analytic engine's last stage) belongs to the step that ends there. Each evaluation reads
    only the samples of the steps it falls in.

    Parameters
    ----------
    time : ndarray, shape (n,)
        Uniform sample times [s].
    platform : ndarray, shape (n, 6)
        Recorded ``[x, x_dot, x_ddot, theta1, theta1_dot, theta1_ddot]``.
    command : callable
        ``t -> (..., 6)``, the commanded motion (``Disturbance.platform``).
    release : callable, optional
        Called after each evaluation has read its samples: ``Trajectory.release`` of a record on disk,
        so that replaying a long run keeps the memory of one piece of it.
    """
    time = np.asarray(time, dtype=float)
    platform = np.asarray(platform, dtype=float)
    dt = float(time[1] - time[0])
    t0, last = float(time[0]), len(time) - 1

    def fn(t):
        t = np.asarray(t, dtype=float)
        # Half the left limit's offset: a sample time's rounding (~2e-16 k steps at sample k) stays below
        # it for runs of up to a million steps.
        k = np.clip(np.floor((t - t0) / dt + 0.5 * LEFT_LIMIT_STEPS).astype(int), 0, last)
        after = np.minimum(k + 1, last)
        time_k, plat_k, plat_after, time_after = time[k], platform[k], platform[after], time[after]
        if release is not None:
            release()
        E = plat_k - np.asarray(command(time_k), dtype=float)  # the tracking error at sample k
        # the step's constant acceleration of the error (none after the last sample)
        v_end = np.asarray(command(time_after - dt * LEFT_LIMIT_STEPS), dtype=float)[..., [1, 4]]
        acc = np.where((k < last)[..., None], (plat_after[..., [1, 4]] - v_end - E[..., [1, 4]]) / dt, 0.0)
        tau = t - time_k
        out = np.array(command(t), dtype=float)
        for j, ip in enumerate((0, 3)):
            a = acc[..., j]
            out[..., ip] += E[..., ip] + E[..., ip + 1] * tau + 0.5 * a * tau**2
            out[..., ip + 1] += E[..., ip + 1] + a * tau
            out[..., ip + 2] += a
        return out

    return fn
