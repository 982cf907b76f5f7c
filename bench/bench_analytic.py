"""Benchmark: the analytic model's simulator against a naive port of the document's S-function.

The trial: 60 s closed loop (joint PD with gravity compensation), platform tilt sine of 1 deg at 0.2 Hz.

* naive: the S-function ported line by line (``a``, ``b`` as numpy arrays, ``inv(a)*b``; with the
  sign of its hip-row centrifugal term corrected, erratum E2, so that both integrate the same physics),
  integrated by ``scipy.integrate.solve_ivp`` (RK45, ``max_step`` 1 ms), the controller inside the
  right-hand side;
* ours, single: :func:`posturob_mj.simulation.analytic_engine.simulate` (fixed-step RK4 on Python floats);
* ours, batch: :func:`posturob_mj.simulation.analytic_engine.rk4_batch` on 256 trials at once (amplitudes 0.5
  to 2 deg,
  frequencies 0.1 to 0.5 Hz), vectorized over trials.

Accuracy: each run's state against a tight reference (DOP853, rtol = atol = 1e-12); the target is
<= 1e-6 rad. Speed: ratios measured in this one run. Targets: single >= 5x faster than
naive, batch >= 100x naive throughput (simulated seconds per wall second).

Run: ``python bench/bench_analytic.py [--duration 60]``.
"""

from __future__ import annotations

import argparse
import math
import time

import numpy as np
from scipy.integrate import solve_ivp

from posturob_mj.control.controllers import JointPD
from posturob_mj.physics import analytic
from posturob_mj.physics.parameters import Parameters
from posturob_mj.physics.seed import mfile_derived
from posturob_mj.simulation.analytic_engine import rk4_batch, simulate
from posturob_mj.stimuli.disturbance import Disturbance
from posturob_mj.stimuli.waveforms import Sine


def naive_sfunction_rhs(p: Parameters, controller: JointPD, tilt: Sine):
    """The S-function's mdlDerivatives, ported as a MATLAB user would (E2 corrected)."""
    d = mfile_derived(p)
    d["l1"] = p.l1

    def rhs(t, x):
        m2, m3, I2, I3, L2, Le = p.m2, p.m3, p.I2, p.I3, p.L2, p.Le
        l2, l3, phi2, phi3, M2, M3 = d["l2"], d["l3"], d["phi2"], d["phi3"], d["M2"], d["M3"]
        m = tilt(np.array([t]))
        Th1, Th1d, Th1dd, Xdd, Fe = m.pos[0], m.vel[0], m.acc[0], 0.0, 0.0
        Th2, Th3, Th2d, Th3d = x
        Tl, Tt = controller.continuous_torques(np.array(x), Th1)
        a = np.array(
            [
                [
                    I2 + I3 + m2 * l2**2 + m3 * (L2**2 + l3**2 + 2 * L2 * l3 * np.cos(Th3 + phi3)),
                    I3 + m3 * l3**2 + m3 * L2 * l3 * np.cos(Th3 + phi3),
                ],
                [I3 + m3 * l3**2 + m3 * L2 * l3 * np.cos(Th3 + phi3), I3 + m3 * l3**2],
            ]
        )
        b = np.array(
            [
                m3 * L2 * l3 * np.sin(Th3 + phi3) * (Th3d**2 + 2 * Th1d * Th3d + 2 * Th2d * Th3d)
                + M2 * l2 * np.sin(Th1 + Th2 + phi2)
                + M3 * (L2 * np.sin(Th1 + Th2) + l3 * np.sin(Th1 + Th2 + Th3 + phi3))
                + Tl
                - (
                    m2 * l2 * np.cos(Th1 + Th2 + phi2)
                    + m3 * L2 * np.cos(Th1 + Th2)
                    + m3 * l3 * np.cos(Th1 + Th2 + Th3 + phi3)
                )
                * Xdd
                - (I2 + I3 + m2 * l2**2 + m3 * (L2**2 + l3**2 + 2 * L2 * l3 * np.cos(Th3 + phi3))) * Th1dd
                + (L2 * np.cos(Th1 + Th2) + Le * np.cos(Th1 + Th2 + Th3)) * Fe,
                -m3 * L2 * l3 * np.sin(Th3 + phi3) * (Th1d + Th2d) ** 2
                + M3 * l3 * np.sin(Th1 + Th2 + Th3 + phi3)
                + Tt
                - m3 * l3 * np.cos(Th1 + Th2 + Th3 + phi3) * Xdd
                - (m3 * L2 * l3 * np.cos(Th3 + phi3) + I3 + m3 * l3**2) * Th1dd
                + Le * np.cos(Th1 + Th2 + Th3) * Fe,
            ]
        )
        c = np.linalg.inv(a) @ b
        return [Th2d, Th3d, c[0], c[1]]

    return rhs


def reference(p, controller, tilt, duration, t_eval):
    """Tight-tolerance reference: DOP853 on the package's own derivatives."""

    def rhs(t, x):
        m = tilt(np.array([t]))
        th1, th1d, th1dd = m.pos[0], m.vel[0], m.acc[0]
        tau = controller.continuous_torques(np.array(x), th1)
        u = [tau[0], tau[1], 0.0, th1, th1d, th1dd, 0.0]
        return analytic.derivatives(p, x, u)

    sol = solve_ivp(rhs, (0, duration), [0, 0, 0, 0], method="DOP853", rtol=1e-12, atol=1e-12, t_eval=t_eval)
    return sol.y.T


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=60.0, help="trial length [s] (default 60)")
    ap.add_argument("--batch", type=int, default=256, help="trials in the batch (default 256)")
    ap.add_argument("--dt", type=float, default=1e-3, help="RK4 step of ours [s] (default 1 ms)")
    args = ap.parse_args(argv)
    p = Parameters()
    controller = JointPD()
    ctrl = controller.law(p, args.dt)  # the law of one run: its continuous_torques
    tilt = Sine(amplitude=math.radians(1.0), freq_hz=0.2)
    T = args.duration
    t_eval = np.arange(0, T + 1e-9, 0.1)

    print(f"trial: {T:g} s closed loop, PD + gravity compensation, tilt sine 1 deg 0.2 Hz")
    ref = reference(p, ctrl, tilt, T, t_eval)

    t0 = time.perf_counter()
    sol = solve_ivp(
        naive_sfunction_rhs(p, ctrl, tilt), (0, T), [0, 0, 0, 0], method="RK45", max_step=1e-3, t_eval=t_eval
    )
    wall_naive = time.perf_counter() - t0
    err_naive = np.abs(sol.y.T[:, :2] - ref[:, :2]).max()

    t0 = time.perf_counter()
    tr = simulate(p, Disturbance(tilt=tilt), controller, duration_s=T, dt=args.dt)
    wall_single = time.perf_counter() - t0
    stride = round(0.1 / args.dt)
    err_single = np.abs(tr.state[::stride, :2] - ref[:, :2]).max()

    B = args.batch
    rng = np.random.default_rng(0)
    amps = np.radians(rng.uniform(0.5, 2.0, B))
    amps[0] = math.radians(1.0)
    freqs = rng.uniform(0.1, 0.5, B)
    freqs[0] = 0.2
    w = 2 * np.pi * freqs

    def platform(t):
        out = np.zeros((B, 6))
        s, c = np.sin(w * t), np.cos(w * t)
        out[:, 3], out[:, 4], out[:, 5] = amps * s, amps * w * c, -amps * w**2 * s
        return out

    n = round(T / args.dt)
    t0 = time.perf_counter()
    X = rk4_batch(p, platform, ctrl.continuous_torques, np.zeros((B, 4)), dt=args.dt, n=n)
    wall_batch = time.perf_counter() - t0
    err_batch = np.abs(X[::stride, 0, :2] - ref[:, :2]).max()

    thr_naive = T / wall_naive
    thr_single = T / wall_single
    thr_batch = B * T / wall_batch
    print(f"{'run':<22}{'wall [s]':>10}{'sim-s/wall-s':>14}{'max err [rad]':>15}")
    print(f"{'naive S-function RK45':<22}{wall_naive:>10.2f}{thr_naive:>14.1f}{err_naive:>15.2e}")
    print(f"{'ours, single RK4':<22}{wall_single:>10.2f}{thr_single:>14.1f}{err_single:>15.2e}")
    print(f"{f'ours, batch of {B}':<22}{wall_batch:>10.2f}{thr_batch:>14.1f}{err_batch:>15.2e}")
    r1, r2 = wall_naive / wall_single, thr_batch / thr_naive
    ok_acc = max(err_naive, err_single, err_batch) <= 1e-6
    print(f"single speed-up: {r1:.1f}x (target >= 5x) {'PASS' if r1 >= 5 else 'FAIL'}")
    print(f"batch throughput: {r2:.1f}x naive (target >= 100x) {'PASS' if r2 >= 100 else 'FAIL'}")
    print(f"accuracy <= 1e-6 rad for all: {'PASS' if ok_acc else 'FAIL'}")
    return 0 if (r1 >= 5 and r2 >= 100 and ok_acc) else 1


if __name__ == "__main__":
    raise SystemExit(main())
