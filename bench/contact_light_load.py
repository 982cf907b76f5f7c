"""The contact foot at light load: its normal forces against the rigid model's, per contact setting.

The numbers of ``docs/robot.md`` ("Contact at light load"). Five runs, contact foot, default joint PD,
each against the rigid (analytic) model driven by the platform motion MuJoCo realized:

* ``2deg_3s``: a 2 deg 0.5 Hz tilt sine switched on at t = 0 without a fade, 3 s (the run whose rigid
  model, for the commanded motion, has 2.3 N at least under the heel and 18 N under the toe);
* ``2deg_on_at_1s``: the same sine switched on after the robot stood for 1 s, 4 s;
* ``1.98deg_steady``: 1.98 deg, faded in over 2 s from t = 1 s and held for 10 s, whose steady state
  brings the rigid model's heel force down to 2.5 N;
* ``2deg_steady``: the 2 deg sine faded in over 2 s from t = 1 s and held for 10 s, to its steady state,
  where the rigid model's heel force goes below 0 (the 0.5 Hz sine drives the PD's 0.5 Hz mode);
* ``push_120N``: a 120 N push of 0.3 s, the rigid model's heel force down to 1.2 N.

For each: the samples where a sensor reads 0 while the rigid model has more than 5 N (toe, heel), the share
of samples with the foot flat (both contacts closed, both rigid forces positive), the largest relative
difference of the total normal force while flat, the heel's median offset from the rigid model where the
rigid model has 5 N to 20 N, and the foot's largest pitch on the platform. The contact settings are
written into the compiled model, one at a time (``--variants`` to choose), and the heel's openings of the
default's steady run are described one by one (when it opens and lands, against the rigid model).
Run: ``python bench/contact_light_load.py [--variants default,solimp_0.999]``.
"""

from __future__ import annotations

import argparse
import math

import mujoco
import numpy as np

from posturob_mj.control.controllers import JointPD
from posturob_mj.simulation.analytic_engine import simulate as analytic_simulate
from posturob_mj.simulation.crosscheck import analytic_run_of
from posturob_mj.simulation.mujoco_engine import Engine
from posturob_mj.stimuli.disturbance import Disturbance
from posturob_mj.stimuli.waveforms import PulseTrain, Sine

SINE_2DEG = dict(amplitude=math.radians(2.0), freq_hz=0.5)
CASES = {
    "2deg_3s": (Disturbance(tilt=Sine(**SINE_2DEG)), 3.0),
    "2deg_on_at_1s": (Disturbance(tilt=Sine(**SINE_2DEG, t0=1.0)), 4.0),
    "1.98deg_steady": (
        Disturbance(tilt=Sine(amplitude=math.radians(1.98), freq_hz=0.5, t0=1.0, fade_s=2.0)),
        10.0,
    ),
    "2deg_steady": (Disturbance(tilt=Sine(**SINE_2DEG, t0=1.0, fade_s=2.0)), 10.0),
    "push_120N": (
        Disturbance(push=PulseTrain(amplitude_N=120.0, t0=0.5, period_s=1.0, duration_s=0.3, count=1)),
        3.0,
    ),
}


def _sphere_radius(m: mujoco.MjModel, r: float) -> None:
    """Toe and heel spheres of radius ``r``, their lowest points kept at the sensors' positions."""
    for name in ("toe_contact", "heel_contact"):
        g = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, name)
        bottom = m.geom_pos[g, 2] - m.geom_size[g, 0]
        m.geom_size[g, 0] = r
        m.geom_pos[g, 2] = bottom + r
        m.geom_rbound[g] = r


def _before(m: mujoco.MjModel) -> None:
    """The contact settings of before 2026-12-15 (with RK4): pyramidal cone, noslip 10, impratio 1, the
    model's solver tolerance 1e-10."""
    m.opt.tolerance = 1e-10
    m.opt.cone = mujoco.mjtCone.mjCONE_PYRAMIDAL
    m.opt.noslip_iterations = 10
    m.opt.impratio = 1.0


# Each variant: (integrator or None for the default, function of the compiled model).
VARIANTS = {
    "default": (None, lambda m: None),
    "before_2026-12-15": ("RK4", lambda m: _before(m)),
    "solref_0.002": (None, lambda m: m.pair_solref.__setitem__(slice(None), [0.002, 1.0])),
    "solref_0.01": (None, lambda m: m.pair_solref.__setitem__(slice(None), [0.01, 1.0])),
    "solref_damping_0.7": (None, lambda m: m.pair_solref.__setitem__(slice(None), [0.005, 0.7])),
    "solref_damping_2": (None, lambda m: m.pair_solref.__setitem__(slice(None), [0.005, 2.0])),
    "solimp_0.99": (None, lambda m: m.pair_solimp.__setitem__(slice(None), [0.99, 0.99, 0.001, 0.5, 2])),
    "solimp_0.999": (None, lambda m: m.pair_solimp.__setitem__(slice(None), [0.999, 0.999, 0.001, 0.5, 2])),
    "solimp_width_1e-5": (None, lambda m: m.pair_solimp.__setitem__(slice(None), [0.9, 0.95, 1e-5, 0.5, 2])),
    "margin_1e-4": (None, lambda m: m.pair_margin.__setitem__(slice(None), 1e-4)),
    "sphere_r_5mm": (None, lambda m: _sphere_radius(m, 0.005)),
    "sphere_r_20mm": (None, lambda m: _sphere_radius(m, 0.02)),
    "noslip_10": (None, lambda m: setattr(m.opt, "noslip_iterations", 10)),
    "tolerance_1e-10": (None, lambda m: setattr(m.opt, "tolerance", 1e-10)),
    "impratio_1": (None, lambda m: setattr(m.opt, "impratio", 1.0)),
    "pyramidal": (None, lambda m: setattr(m.opt, "cone", mujoco.mjtCone.mjCONE_PYRAMIDAL)),
    "RK4": ("RK4", lambda m: None),
    "implicitfast": ("implicitfast", lambda m: None),
}


def run_case(variant: str, case: str):
    """The contact-foot run and its rigid reference."""
    integrator, change = VARIANTS[variant]
    disturbance, duration_s = CASES[case]
    engine = Engine(foot="contact", inside=JointPD(), integrator=integrator)
    change(engine.model)
    run = engine.run(disturbance, duration_s=duration_s)
    return run, analytic_run_of(run, disturbance, JointPD())


def light_load_figures(run, ref) -> dict:
    Ff, Fb, rf, rb = run.signal("Ff"), run.signal("Fb"), ref.signal("Ff"), ref.signal("Fb")
    flat = run.contact.all(1) & (rf > 0) & (rb > 0)
    band = (rb > 5.0) & (rb < 20.0) & run.contact.all(1)
    return dict(
        zeros_toe=int(np.sum((Ff == 0) & (rf > 5.0))),
        zeros_heel=int(np.sum((Fb == 0) & (rb > 5.0))),
        flat=float(flat.mean()),
        total_err=float(np.abs((Ff + Fb)[flat] / (rf + rb)[flat] - 1.0).max()),
        rigid_min=float(min(rf.min(), rb.min())),
        heel_offset=float(np.median((Fb - rb)[band])) if band.any() else math.nan,
        pitch_max=float(np.abs(run.foot[:, 2]).max()),
    )


def heel_openings(run, ref) -> list[dict]:
    """Each interval with the heel's contact open: the rigid heel force at opening and landing, the
    rigid model's own time below 0 and above 5 N, the foot's pitch, the total force's jump at landing."""
    Ff, Fb, rf, rb = run.signal("Ff"), run.signal("Fb"), ref.signal("Ff"), ref.signal("Fb")
    open_ = ~run.contact[:, 1]
    idx = np.flatnonzero(open_)
    out = []
    for g in np.split(idx, np.flatnonzero(np.diff(idx) > 1) + 1) if idx.size else []:
        a, b = g[0], g[-1] + 1  # first open sample, first closed one after
        if b >= len(run.time):
            continue
        window = slice(a, b)
        above5 = a + np.flatnonzero(rb[a:b] > 5.0)
        err_after = (Ff + Fb)[b : b + 50] / (rf + rb)[b : b + 50] - 1.0
        beyond = np.flatnonzero(np.abs(err_after) > 0.005)
        out.append(
            dict(
                t_open=run.time[a],
                open_ms=1e3 * (b - a) * run.dt,
                rigid_at_open=rb[a - 1],
                rigid_min=rb[window].min(),
                rigid_below0_ms=1e3 * np.sum(rb[window] < 0) * run.dt,
                rigid_above5_ms=1e3 * len(above5) * run.dt,
                rigid_at_landing=rb[b],
                pitch_before=run.foot[a - 1, 2],
                pitch_max=run.foot[window, 2].max(),
                landing_jump=err_after[0],
                settled_ms=1e3 * (beyond[-1] + 1 if beyond.size else 0) * run.dt,
            )
        )
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument(
        "--variants", default=",".join(VARIANTS), help="comma-separated, of: " + ", ".join(VARIANTS)
    )
    args = ap.parse_args(argv)

    rigid = analytic_simulate(disturbance=CASES["2deg_3s"][0], controller=JointPD(), duration_s=3.0)
    print(
        "2deg_3s, rigid model of the commanded motion (robot and platform moving together at t = 0): "
        f"min Fb {rigid.signal('Fb').min():.2f} N, min Ff {rigid.signal('Ff').min():.2f} N\n"
    )
    print(
        f"{'variant':20s} {'case':12s} zeros toe,heel  flat %  total err %  rigid min N  heel offset N",
        end="",
    )
    print("  pitch urad")
    for variant in args.variants.split(","):
        for case in CASES:
            try:
                f = light_load_figures(*run_case(variant, case))
            except Exception as err:  # a setting MuJoCo cannot run: say so and go on
                print(f"{variant:20s} {case:12s} failed: {str(err).splitlines()[0][:80]}")
                continue
            print(
                f"{variant:20s} {case:12s} {f['zeros_toe']:5d},{f['zeros_heel']:<5d}  "
                f"{100 * f['flat']:7.2f}  "
                f"{100 * f['total_err']:10.3f}  {f['rigid_min']:10.2f}  {f['heel_offset']:+12.2f}  "
                f"{1e6 * f['pitch_max']:9.1f}",
                flush=True,
            )

    print("\nThe heel's openings, default settings, 2deg_steady:")
    for o in heel_openings(*run_case("default", "2deg_steady")):
        print(
            f"  at {o['t_open']:.3f} s for {o['open_ms']:.0f} ms: rigid Fb {o['rigid_at_open']:.2f} N at "
            f"opening, "
            f"min {o['rigid_min']:.2f} N (below 0 for {o['rigid_below0_ms']:.0f} ms, above 5 N for "
            f"{o['rigid_above5_ms']:.0f} ms of it), {o['rigid_at_landing']:.1f} N at landing; foot pitch "
            f"{1e6 * o['pitch_before']:.0f} -> {1e6 * o['pitch_max']:.0f} urad; total normal force "
            f"{100 * o['landing_jump']:+.1f} % at landing, within 0.5 % after {o['settled_ms']:.0f} ms"
        )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
