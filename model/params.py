"""Plant parameters (Table 1 of the paper) with validation and named presets.

Symbols follow the paper: ``J`` [kg.m2] rotational inertia of armature and screw, ``B`` [N.m.s/rad]
viscous damping of motor and bearings, ``Br`` [N.m.s/rad] microdynamic damping, ``Kr`` [N.m/rad]
microdynamic spring rate, ``theta0`` [rad] maximum rotation while sticking (the reset-integrator
limit ``p0`` of Eq. 1), ``A`` [1] stiction gradient, ``lead`` [m/rad] nut travel per screw radian.
"""
from __future__ import annotations

from dataclasses import dataclass, fields, replace

from . import checks

# The limits of Section "System model": J, theta0, lead > 0; the rest >= 0.
_STRICTLY_POSITIVE = frozenset({"J", "theta0", "lead"})


def check_value(name: str, value: float) -> float:
    """The plant parameter ``name`` checked against its limit (``ValueError`` naming value and limit)."""
    if name not in PARAMETER_NAMES:
        raise ValueError(f"{name!r} is not a plant parameter (known: {', '.join(PARAMETER_NAMES)})")
    return (checks.positive if name in _STRICTLY_POSITIVE else checks.nonnegative)(name, value)


@dataclass(frozen=True, slots=True)
class PlantParams:
    """Ball-screw plant parameters, SI units; validated on construction."""

    J: float = 2.5e-4
    B: float = 0.1
    Br: float = 14.5
    Kr: float = 1.6
    theta0: float = 1e-7
    A: float = 0.05
    lead: float = 1e-3

    def __post_init__(self) -> None:
        for f in fields(self):
            check_value(f.name, getattr(self, f.name))

    @property
    def K(self) -> float:
        """Stick-mode spring rate ``Kr*(1+A)`` [N.m/rad] (Eq. 2 and Eq. 4)."""
        return self.Kr * (1.0 + self.A)

    @property
    def breakaway_torque(self) -> float:
        """Static torque at which sticking ends, ``Kr*(1+A)*theta0`` [N.m]."""
        return self.K * self.theta0

    @property
    def coulomb_torque(self) -> float:
        """Friction torque magnitude while slipping, ``Kr*theta0`` [N.m] (Eq. 3)."""
        return self.Kr * self.theta0

    @property
    def breakaway_travel(self) -> float:
        """Nut travel before breakaway, ``lead*theta0`` [m]."""
        return self.lead * self.theta0

    def scaled(self, **factors: float) -> "PlantParams":
        """Copy with some parameters multiplied by factors, e.g. ``scaled(Kr=0.7)`` (poor-model runs)."""
        return replace(self, **{name: getattr(self, name) * f for name, f in factors.items()})

    def as_dict(self) -> dict[str, float]:
        return {f.name: getattr(self, f.name) for f in fields(self)}


PARAMETER_NAMES: tuple[str, ...] = tuple(f.name for f in fields(PlantParams))

#: Named presets; see NOTES.md and the README for the Table 1 reading.
PRESETS: dict[str, PlantParams] = {
    # Table 1 exactly as printed (Kr = 1.6 N.m/rad, theta0 = 0.1 urad).
    "table1": PlantParams(),
    # Kr = 1.6e2 N.m/rad and theta0 = 0.1 mrad: 25 nm stays in microdynamics, 400 nm breaks away.
    "dual-mode": PlantParams(Kr=160.0, theta0=1e-4),
}


def preset(name: str) -> PlantParams:
    """Return the preset ``name``; ``KeyError`` lists the known names."""
    try:
        return PRESETS[name]
    except KeyError:
        raise KeyError(f"unknown preset {name!r} (known: {', '.join(PRESETS)})") from None
