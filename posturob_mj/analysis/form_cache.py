r"""Linear forms of many controllers that differ only in their gains, from one affine model per structure.

A fit evaluates the closed loop of thousands of controllers that differ in a few gains. A controller's
:meth:`~posturob_mj.control.controllers.Controller.linear_form` can be slow to compute (the DEC's is
central differences through its Python law: about 10 ms), while for the gains of a law the form is
affine: the DEC's and the independent channel's torques are sums of gain times signal, so
:math:`A, B` do not depend on :math:`K_P, K_D, K_I` or the gravity compensation (the gains :math:`g`),
and :math:`C, D` are affine in them. The DEC's tilt gain :math:`t` scales one signal, the tilt
estimate's rate, which the gains then multiply: the form is affine in :math:`g` for each :math:`t` and
in :math:`t` for each :math:`g`, i.e. bilinear,

.. math::

    F(g, t) = F_0 + (t - t_0)\,F_t + \sum_i (g_i - g_{0,i})\,\bigl(S_i + (t - t_0)\,T_i\bigr),
    \qquad F = (A, B, C, D, D_p),

with :math:`F_0 = F(g_0, t_0)` and the slopes from the forms at :math:`g_0 + \delta_i e_i` and at
:math:`t_1 \ne t_0`. :class:`FormCache` builds this model once per *structure* (the controller with
its gains and tilt gain set aside, and which of them are exactly zero: a zero gain can drop a state
from the form) from a controller once that structure has been asked for a few times, checks it
against the form computed directly at a second set of gains of the same structure, and
answers from it. Where the check fails (a law that is not affine in the fields named, a structure
whose state dimension changes) it answers with the direct form, so that the cache changes how fast a
form comes, never what it is. The model's entries agree with the direct form's to the direct form's
own rounding (central differences with a step of 1e-6: about 1e-8 of the gains;
``tests/test_form_cache.py``).
"""

from __future__ import annotations

import dataclasses

import numpy as np

from posturob_mj.control.controllers import Controller
from posturob_mj.control.linear_form import LinearForm
from posturob_mj.physics.parameters import Parameters

__all__ = ["GAIN_FIELDS", "SCALE_FIELD", "FormCache"]

#: Fields a law's torques are affine in, where a controller has them (:math:`g`).
GAIN_FIELDS = ("kp", "kd", "ki", "gravity_compensation")
#: A scalar field that scales a signal the gains multiply (:math:`t`), where a controller has it.
SCALE_FIELD = "tilt_gain"

#: Relative tolerance of the check of a model against the direct form: 1e-6 of each matrix's largest
#: entry, a hundred times the direct form's own rounding (module docstring) and far below any gain's
#: effect (a change of 1e-6 in a gain moves a fitted FRF by less than 1e-6 of itself).
_CHECK_RTOL = 1e-6

#: A structure's model is built when it is asked for the third time: building takes about 2p + 3
#: direct forms (p gains), worth it for a structure that a search keeps (a fit of gains alone) and
#: not for one it leaves at once (a search over delays or filters: every step a new structure).
_BUILD_AFTER = 3
#: Models kept before the cache starts again [1].
_MAX_MODELS = 64
#: The least size a slope's step takes a gain as, in the gain's own units (N m/rad, N m s/rad, a share):
#: each slope is taken over a step of half the gain or of half this, the larger. A direct form's rounding
#: (about 1e-8 of its entries) divided by the step is the slope's error, so a gain that a search passes
#: near 0 (a damping of 2e-8 N m s/rad) must not set its own step: the model built there would be off by
#: that rounding times the ratio of the gains where it is later asked, percents.
_LEAST_STEP_SIZE = 1.0

_MATRICES = ("A", "B", "C", "D", "D_passive")


def _flat(value) -> np.ndarray:
    return np.asarray(value, dtype=float).ravel()


def _with(ctrl: Controller, field: str, flat: np.ndarray) -> Controller:
    """``ctrl`` with field ``field`` set from its flattened entries ``flat``."""
    shape = np.shape(getattr(ctrl, field))
    if not shape:
        return dataclasses.replace(ctrl, **{field: float(flat[0])})
    new = np.reshape(np.asarray(flat, dtype=float), shape).tolist()
    new = tuple(tuple(r) for r in new) if len(shape) == 2 else tuple(new)
    return dataclasses.replace(ctrl, **{field: new})


def _zero(value):
    """``value`` (a number, a pair, a 2x2) with every entry 0."""
    if isinstance(value, (tuple, list)):
        return tuple(_zero(v) for v in value)
    return 0.0


def _check_value(x: float, share: float) -> float:
    """Where a model's check takes a gain ``x``: 0 stays 0, a gain of at least :data:`_LEAST_STEP_SIZE`
    moves down by ``share`` of itself, a smaller one up by ``share`` of that size."""
    if x == 0.0:
        return 0.0
    if abs(x) >= _LEAST_STEP_SIZE:
        return x * (1.0 - share)
    return x + share * _LEAST_STEP_SIZE


def _mats(form: LinearForm) -> list[np.ndarray]:
    return [getattr(form, m) for m in _MATRICES]


@dataclasses.dataclass(frozen=True)
class _Model:
    """A bilinear model of one structure's forms (module docstring); ``slopes`` ``None``: none holds.

    ``slopes`` are ``(i, S_i, T_i)`` per non-zero gain entry, ``Ft`` the tilt gain's (``None``: no
    tilt gain, or 0)."""

    g0: np.ndarray
    t0: float
    form0: LinearForm
    Ft: list | None = None
    slopes: tuple | None = None

    def form(self, g: np.ndarray, t: float) -> LinearForm:
        dt = t - self.t0
        mats = [m.copy() for m in _mats(self.form0)]
        for k in range(len(mats)):
            if self.Ft is not None:
                mats[k] += dt * self.Ft[k]
            for i, S, T in self.slopes:
                mats[k] += (g[i] - self.g0[i]) * (S[k] + dt * T[k] if T is not None else S[k])
        f0 = self.form0
        return LinearForm(*mats[:4], f0.sensory_delay_s, f0.motor_delay_s, mats[4])


class FormCache:
    """Linear forms of controllers on one robot, from bilinear models per structure (module docstring).

    Parameters
    ----------
    params : Parameters
        The robot the forms are taken on.

    Attributes
    ----------
    n_direct : int
        Forms computed directly so far (to build and check models, and where none holds).
    """

    def __init__(self, params: Parameters = Parameters()):
        self.params = params
        self._models: dict = {}
        self._seen: dict = {}
        self.n_direct = 0

    def _direct(self, ctrl: Controller) -> LinearForm:
        self.n_direct += 1
        return ctrl.linear_form(self.params)

    def _split(self, ctrl: Controller):
        """``ctrl``'s gain fields, its gains (g,), its tilt gain (0 if none) and its structure's key."""
        fields = tuple(f for f in GAIN_FIELDS if hasattr(ctrl, f))
        g = np.concatenate([_flat(getattr(ctrl, f)) for f in fields]) if fields else np.zeros(0)
        t = float(getattr(ctrl, SCALE_FIELD, 0.0))
        zeros = {f: _zero(getattr(ctrl, f)) for f in fields}
        if hasattr(ctrl, SCALE_FIELD):
            zeros[SCALE_FIELD] = 0.0
        rest = dataclasses.replace(ctrl, **zeros)  # one replace: each checks every field
        return fields, g, t, (rest, tuple(bool(v == 0.0) for v in g), t == 0.0)

    def _at(self, ctrl: Controller, fields: tuple, g: np.ndarray, t: float) -> Controller:
        c, k = ctrl, 0
        for f in fields:
            n = _flat(getattr(ctrl, f)).size
            c, k = _with(c, f, g[k : k + n]), k + n
        return dataclasses.replace(c, **{SCALE_FIELD: t}) if hasattr(ctrl, SCALE_FIELD) else c

    def _step(self, ctrl, fields, g, t, form0, i=None, t1=None) -> tuple[LinearForm | None, float]:
        """The form with gain ``i`` (or the tilt gain, ``t1``) moved by half itself or half
        :data:`_LEAST_STEP_SIZE`, the larger, and the move; ``None`` where that form has another shape
        (the step stays inside the field's bounds: down if up fails)."""
        for sign in (1.0, -1.0):
            gi, ti = g.copy(), t if t1 is None else t1
            if i is not None:
                gi[i] += sign * 0.5 * max(abs(g[i]), _LEAST_STEP_SIZE)
            else:
                ti = t + sign * 0.5 * max(abs(t), _LEAST_STEP_SIZE)
            try:
                f = self._direct(self._at(ctrl, fields, gi, ti))
            except ValueError:
                continue
            if not self._same_shape(f, form0):
                return None, 0.0
            return f, (gi[i] - g[i]) if i is not None else ti - t
        return None, 0.0

    def _build(self, ctrl: Controller, fields: tuple, g: np.ndarray, t: float) -> _Model:
        form0 = self._direct(ctrl)
        none = _Model(g, t, form0)
        Ft, t1 = None, None
        if t != 0.0:
            ft, d = self._step(ctrl, fields, g, t, form0)
            if ft is None:
                return none
            Ft, t1 = [(a - b) / d for a, b in zip(_mats(ft), _mats(form0))], t + d
        slopes = []
        for i in np.nonzero(g != 0.0)[0]:
            f, d = self._step(ctrl, fields, g, t, form0, i=int(i))
            if f is None:
                return none
            S = [(a - b) / d for a, b in zip(_mats(f), _mats(form0))]
            T = None
            if Ft is not None:  # the same step of gain i at t1
                gi = g.copy()
                gi[i] += d
                try:
                    f1 = self._direct(self._at(ctrl, fields, gi, t1))
                except ValueError:
                    return none
                if not self._same_shape(f1, form0):
                    return none
                base1 = [m0 + (t1 - t) * ft_ for m0, ft_ in zip(_mats(form0), Ft)]
                T = [((a - b) / d - s) / (t1 - t) for a, b, s in zip(_mats(f1), base1, S)]
            slopes.append((int(i), S, T))
        model = dataclasses.replace(none, Ft=Ft, slopes=tuple(slopes))
        # The check moves every gain but a zero one (a zero is part of the structure) as far as a slope's
        # step, so that a slope taken over too small a step would fail it too.
        g_check = np.array([_check_value(x, 0.2 if k % 2 == 0 else 0.4) for k, x in enumerate(g)])
        t_check = _check_value(t, 0.3)
        try:
            direct = self._direct(self._at(ctrl, fields, g_check, t_check))
        except ValueError:
            return none
        if not (self._same_shape(direct, form0) and self._agree(model.form(g_check, t_check), direct)):
            return none
        return model

    @staticmethod
    def _same_shape(a: LinearForm, b: LinearForm) -> bool:
        return (
            a.A.shape == b.A.shape
            and a.sensory_delay_s == b.sensory_delay_s
            and a.motor_delay_s == b.motor_delay_s
        )

    @staticmethod
    def _agree(a: LinearForm, b: LinearForm) -> bool:
        for x, y in zip(_mats(a), _mats(b)):
            scale = max(float(np.max(np.abs(y), initial=0.0)), 1e-12)
            if np.max(np.abs(x - y), initial=0.0) > _CHECK_RTOL * scale:
                return False
        return True

    def form(self, ctrl: Controller) -> LinearForm:
        """``ctrl.linear_form(params)``, from its structure's model where one holds."""
        fields, g, t, key = self._split(ctrl)
        try:
            model = self._models.get(key)
        except TypeError:  # a controller that cannot be a key (unhashable fields)
            return self._direct(ctrl)
        if model is None:
            if len(self._seen) >= 64 * _MAX_MODELS:
                self._seen.clear()
            seen = self._seen[key] = self._seen.get(key, 0) + 1
            if seen < _BUILD_AFTER:
                return self._direct(ctrl)
            if len(self._models) >= _MAX_MODELS:
                self._models.clear()
                self._seen.clear()
            model = self._models[key] = self._build(ctrl, fields, g, t)
            if np.array_equal(g, model.g0) and t == model.t0:
                return model.form0
        if model.slopes is None:
            return self._direct(ctrl)
        return model.form(g, t)
