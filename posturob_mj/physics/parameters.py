"""Physical parameters of PostuRob II, with the document's m-file names and SI units.

The field names are those of ``PostuRob_II_Parameters.m`` (Section 2.1.2 of the model document in
``../shared/seeds/``); ``Parameters()`` gives that file's values. Derived quantities (``l1 l2 l3 phi1
phi2 phi3 M1 M2 M3``) are properties, computed from one geometry:

* the ankle axis J1 (which is also the platform's tilt axis) is the origin of the foot;
* ``L1`` is the height of the ankle axis above the sole (the document calls it "foot length", but uses it
  as the lever arm of the shear force, :math:`F_S L_1` in Eq. 28, i.e. a height);
* ``h1`` is the height of the foot's centre of mass above the sole and ``w1`` its forward offset, so the
  foot's centre of mass lies :math:`L_1 - h_1` below and :math:`w_1` in front of the ankle:
  :math:`l_1 = \\sqrt{(L_1-h_1)^2 + w_1^2}`, :math:`\\phi_1 = \\arctan(w_1 / (L_1-h_1))`;
* ``h2`` (``h3``) is the height of the leg's (torso's) centre of mass along the leg (torso) above the
  ankle (hip), ``w2`` (``w3``) its forward offset perpendicular to the segment:
  :math:`l_i = \\sqrt{h_i^2 + w_i^2}`, :math:`\\phi_i = \\arctan(w_i / h_i)`.

The document is not self-consistent about the foot: its Figure 1 and the m-file's ``phi1`` line use
:math:`L_1 - h_1`, but the m-file's ``l1`` line reads ``l1=sqrt(w1^2+h1^2)``. We follow the two statements
that agree (Figure 1 for both, and the m-file's own ``phi1``); ``docs/ERRATA.md`` (entry E1) records the
difference, ``l1`` = 0.1118 m here against 0.0447 m in the m-file. The seed-literal variant of the analytic
model (``variant="seed"``) uses the m-file's numbers.

Angles use ``atan2`` so that a centre of mass behind or below its joint keeps its true direction; for the
document's values this equals the document's ``atan``.
"""

from __future__ import annotations

import dataclasses
import math
import os
import tomllib
from pathlib import Path

from posturob_mj.io.atomic import write_file

__all__ = ["Parameters", "FIELD_UNITS"]

#: Unit of every field, for docs, file headers and error messages.
FIELD_UNITS: dict[str, str] = {
    "m1": "kg",
    "m2": "kg",
    "m3": "kg",
    "I1": "kg m^2",
    "I2": "kg m^2",
    "I3": "kg m^2",
    "L1": "m",
    "L2": "m",
    "Lv": "m",
    "Le": "m",
    "w1": "m",
    "h1": "m",
    "w2": "m",
    "h2": "m",
    "w3": "m",
    "h3": "m",
    "g": "m/s^2",
    "Dla": "m",
    "Dta": "m",
    "Df": "m",
    "Db": "m",
}

# Fields that must be strictly positive, and those that must not be negative.
_POSITIVE = ("m1", "m2", "m3", "I1", "I2", "I3", "L1", "L2", "Df", "Db")
_NON_NEGATIVE = ("Lv", "Le", "g", "Dla", "Dta")


@dataclasses.dataclass(frozen=True)
class Parameters:
    """Masses, inertias and geometry of PostuRob II (SI units; the document's m-file names).

    Parameters
    ----------
    m1, m2, m3 : float
        Mass of the foot, leg and torso [kg].
    I1, I2, I3 : float
        Moment of inertia of the foot, leg and torso about its own centre of mass, about the
        sagittal-plane normal (the hinge axis) [kg m^2].
    L1 : float
        Height of the ankle (and platform-tilt) axis above the sole [m].
    L2 : float
        Leg length, ankle axis to hip axis [m].
    Lv : float
        Distance from the hip along the torso to the accelerometer and gyro (the ``imu``) [m].
    Le : float
        Distance from the hip along the torso to where the external force Fe acts [m].
    w1, h1 : float
        Foot centre of mass: forward offset from the ankle, height above the sole [m].
    w2, h2 : float
        Leg centre of mass: forward offset from the leg axis, height above the ankle [m].
    w3, h3 : float
        Torso centre of mass: forward offset from the torso axis, height above the hip [m].
    g : float
        Gravitational acceleration [m/s^2].
    Dla, Dta : float
        Lever arms of the ankle and hip actuator pairs [m] (they only turn actuator forces into the
        torques Tl, Tt; the models take torques).
    Df, Db : float
        Distance in front of (Df) and behind (Db) the ankle of the front and rear normal-force sensors
        under the sole [m].

    Raises
    ------
    ValueError
        If a field is not a finite real number, if a mass, inertia or length that must be positive is
        not, or if the foot's centre of mass is not between the sole and the ankle (0 <= h1 < L1).
    """

    m1: float = 8.5
    m2: float = 20.0
    m3: float = 40.0
    I1: float = 0.35 / 4
    I2: float = 7.0 / 4
    I3: float = 4.8 / 4
    L1: float = 0.15
    L2: float = 0.95
    Lv: float = 0.55
    Le: float = 0.20
    w1: float = 0.02
    h1: float = 0.04
    w2: float = -0.02
    h2: float = 0.6
    w3: float = 0.05
    h3: float = 0.3
    g: float = 9.81
    Dla: float = 0.1
    Dta: float = 0.1
    Df: float = 0.15
    Db: float = 0.1

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):
            value = getattr(self, f.name)
            if isinstance(value, bool) or not isinstance(value, (int, float)):
                raise ValueError(f"{f.name}: expected a real number [{FIELD_UNITS[f.name]}], got {value!r}")
            try:
                value = float(value)
            except OverflowError:
                raise ValueError(
                    f"{f.name}: expected a finite number, got an integer too large for a float"
                ) from None
            if not math.isfinite(value):
                raise ValueError(f"{f.name}: expected a finite number, got {value!r}")
            object.__setattr__(self, f.name, value)
        for name in _POSITIVE:
            if getattr(self, name) <= 0.0:
                raise ValueError(f"{name}: expected > 0 [{FIELD_UNITS[name]}], got {getattr(self, name)!r}")
        for name in _NON_NEGATIVE:
            if getattr(self, name) < 0.0:
                raise ValueError(f"{name}: expected >= 0 [{FIELD_UNITS[name]}], got {getattr(self, name)!r}")
        if not 0.0 <= self.h1 < self.L1:
            raise ValueError(
                f"h1: expected 0 <= h1 < L1 = {self.L1!r} m (foot centre of mass between sole and "
                f"ankle), got {self.h1!r}"
            )

    # ---- derived quantities -------------------------------------------------------------------
    @property
    def l1(self) -> float:
        """Distance from the ankle axis to the foot's centre of mass [m]."""
        return math.hypot(self.L1 - self.h1, self.w1)

    @property
    def l2(self) -> float:
        """Distance from the ankle axis to the leg's centre of mass [m]."""
        return math.hypot(self.h2, self.w2)

    @property
    def l3(self) -> float:
        """Distance from the hip axis to the torso's centre of mass [m]."""
        return math.hypot(self.h3, self.w3)

    @property
    def phi1(self) -> float:
        """Angle of the ankle-to-foot-COM line from the downward foot axis, forward positive [rad]."""
        return math.atan2(self.w1, self.L1 - self.h1)

    @property
    def phi2(self) -> float:
        """Angle of the ankle-to-leg-COM line from the leg axis, forward positive [rad]."""
        return math.atan2(self.w2, self.h2)

    @property
    def phi3(self) -> float:
        """Angle of the hip-to-torso-COM line from the torso axis, forward positive [rad]."""
        return math.atan2(self.w3, self.h3)

    @property
    def M1(self) -> float:
        """Weight of the foot, m1 g [N]."""
        return self.m1 * self.g

    @property
    def M2(self) -> float:
        """Weight of the leg, m2 g [N]."""
        return self.m2 * self.g

    @property
    def M3(self) -> float:
        """Weight of the torso, m3 g [N]."""
        return self.m3 * self.g

    @property
    def mass_total(self) -> float:
        """Mass of the whole robot, m1 + m2 + m3 [kg]."""
        return self.m1 + self.m2 + self.m3

    # ---- files ----------------------------------------------------------------------------------
    @classmethod
    def from_dict(cls, values: dict, *, where: str = "") -> Parameters:
        """Build from a mapping of field names to values; unknown keys raise ``ValueError``.

        Keys not given take the document's values. ``where`` prefixes error messages (a file name or
        a key path such as ``parameters.``).
        """
        names = {f.name for f in dataclasses.fields(cls)}
        for key in values:
            if key not in names:
                raise ValueError(
                    f"{where}{key}: unknown parameter; expected one of {', '.join(sorted(names))}"
                )
        try:
            return cls(**values)
        except ValueError as err:
            raise ValueError(f"{where}{err}") from None

    @classmethod
    def from_toml(cls, path: str | os.PathLike) -> Parameters:
        """Load from a TOML file of ``name = value`` lines (a ``[parameters]`` table is also accepted)."""
        path = Path(path)
        try:
            with path.open("rb") as fh:
                data = tomllib.load(fh)
        except FileNotFoundError:
            raise ValueError(f"{path}: no such parameter file") from None
        except tomllib.TOMLDecodeError as err:
            raise ValueError(f"{path}: not valid TOML ({err})") from None
        if set(data) == {"parameters"} and isinstance(data["parameters"], dict):
            data = data["parameters"]
        return cls.from_dict(data, where=f"{path}: ")

    def to_dict(self) -> dict[str, float]:
        """The fields as a plain ``dict`` (derived quantities excluded)."""
        return dataclasses.asdict(self)

    def to_toml_string(self) -> str:
        """TOML text with one ``name = value  # unit`` line per field; ``repr`` keeps every bit."""
        lines = ["# PostuRob II parameters (SI units)"]
        for name, value in self.to_dict().items():
            lines.append(f"{name} = {value!r}  # {FIELD_UNITS[name]}")
        return "\n".join(lines) + "\n"

    def save_toml(self, path: str | os.PathLike, *, overwrite: bool = False) -> Path:
        """Write to ``path`` atomically; an existing file is kept unless ``overwrite=True``."""
        return write_file(path, self.to_toml_string(), overwrite=overwrite)
