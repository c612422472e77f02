"""Plant parameters (Table 1 of the paper) with validation and named presets.

Symbols follow the paper: ``J`` [kg.m2] rotational inertia of armature and screw, ``B`` [N.m.s/rad]
viscous damping of motor and bearings, ``Br`` [N.m.s/rad] microdynamic damping, ``Kr`` [N.m/rad]
microdynamic spring rate, ``theta0`` [rad] maximum rotation while sticking (the reset-integrator
limit ``p0`` of Eq. 1), ``A`` [1] stiction gradient, ``lead`` [m/rad] nut travel per screw radian.
"""
from __future__ import annotations

import math
import sys
from dataclasses import dataclass, fields, replace

from . import checks
from .linear import MAX_RATE

# The limits of Section "System model": J, theta0, lead > 0; the rest >= 0.
_STRICTLY_POSITIVE = frozenset({"J", "theta0", "lead"})
_DBL_MAX = sys.float_info.max
#: Smallest ``J`` [kg.m2] whose reciprocal is a finite float (``1/J`` scales every force into an
#: acceleration, Eq. 3-4): ``1/DBL_MAX`` rounds to a float whose reciprocal overflows, so the next float up.
J_MIN = math.nextafter(1.0 / _DBL_MAX, math.inf)
#: Smallest ``theta0`` [rad]: the smallest normal float. The stepper locates the stick boundary
#: ``|p| = theta0`` to ``4*ulp(theta0)`` and clamps ``p`` onto it; a subnormal ``theta0`` has fewer
#: significant bits (5e-324 is one ulp, and ``4*ulp`` exceeds it), so that tolerance is no longer small
#: against the stick region (measured: a slip at 5e-324 rad ended at rest instead of its terminal velocity).
THETA0_MIN = sys.float_info.min


def check_value(name: str, value: float) -> float:
    """The plant parameter ``name`` checked against its limit (``ValueError`` naming value and limit)."""
    if name not in PARAMETER_NAMES:
        raise ValueError(f"{name!r} is not a plant parameter (known: {', '.join(PARAMETER_NAMES)})")
    x = (checks.positive if name in _STRICTLY_POSITIVE else checks.nonnegative)(name, value)
    if name == "J":
        return checks.at_least(name, x, J_MIN, "kg.m2")
    if name == "theta0":
        return checks.at_least(name, x, THETA0_MIN, "rad")
    return x


def check_model(P: PlantParams) -> None:
    """The limits on combinations of parameters beyond which the model is meaningless in floats
    (``ValueError`` naming the quantity, its value and the limit). Each is derived, not chosen:

    * stick-mode rate ``(B+Br)/J + sqrt(Kr*(1+A)/J) <= DBL_MAX**(1/34)`` = 1.16e9 1/s
      (:data:`model.linear.MAX_RATE`): beyond it the exact solution of Eq. 4 overflows to NaN for the
      short times that its power series covers. It also bounds the slip rate ``B/J``, and keeps every
      product of the stepper finite: ``(c/J)**2`` and ``k/J`` are below 1.4e18. This refuses
      ``Kr = 1e300`` or ``A = 1e300`` (unbounded work per step before the limit existed), ``J <= 1e-200``
      and ``B`` or ``Br >= 1e200`` with the other parameters of Table 1 (NaN outputs before).
    * breakaway torque ``Kr*(1+A)*theta0 <= DBL_MAX`` N.m: the stick/slip decision compares the
      torque with it, and the slip mode subtracts the Coulomb torque ``Kr*theta0`` (not larger) from
      the input; an infinite one makes every slip step NaN.
    * breakaway travel ``lead*theta0 <= DBL_MAX`` m: the nut displacement at the first breakaway.
    """
    checks.at_most("stick-mode rate (B+Br)/J + sqrt(Kr*(1+A)/J)",
                   (P.B + P.Br) / P.J + math.sqrt(P.K / P.J), MAX_RATE, "1/s")
    checks.at_most("breakaway torque Kr*(1+A)*theta0", P.breakaway_torque, _DBL_MAX, "N.m")
    checks.at_most("breakaway travel lead*theta0", P.breakaway_travel, _DBL_MAX, "m")


@dataclass(frozen=True, slots=True)
class PlantParams:
    """Ball-screw plant parameters (Table 1 of the paper), SI units; validated on construction.

    The plant is ``J*theta'' + B*theta' + F_f = u`` with the reset-integrator friction ``F_f`` of
    Eq. 1-3 (:mod:`model.plant`): ``Kr*(1+A)*p + Br*p'`` in stick (Eq. 2), ``Kr*theta0*sgn(p)`` in
    slip (Eq. 3). The defaults are Table 1 as printed (the ``table1`` preset).

    Parameters
    ----------
    J : float, optional
        Rotational inertia of armature and screw [kg.m2], at least :data:`J_MIN` (its reciprocal finite).
    B : float, optional
        Viscous damping of motor and bearings [N.m.s/rad], >= 0.
    Br : float, optional
        Microdynamic damping [N.m.s/rad] (Eq. 2), >= 0.
    Kr : float, optional
        Microdynamic spring rate [N.m/rad] (Eq. 2-3), >= 0.
    theta0 : float, optional
        Maximum rotation while sticking [rad], the reset-integrator limit ``p0`` of Eq. 1, at least
        :data:`THETA0_MIN` (the smallest normal float).
    A : float, optional
        Stiction gradient [1] (Eq. 2: the breakaway torque is ``1 + A`` times the Coulomb torque), >= 0.
    lead : float, optional
        Nut travel per screw radian [m/rad], > 0.

    Raises
    ------
    ValueError
        For a parameter that is not a finite number within its limit, or a combination beyond which
        the model is meaningless in floats (:func:`check_model`: stick-mode rate, breakaway torque and
        travel), one line naming the value and the limit.
    """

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
        check_model(self)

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

    def scaled(self, **factors: float) -> PlantParams:
        """Copy with some parameters multiplied by factors (the paper's poor-model runs).

        Parameters
        ----------
        **factors : float
            Factor [1] by parameter name, e.g. ``scaled(Kr=0.7)``.

        Returns
        -------
        PlantParams
            The copy, validated as any.

        Raises
        ------
        ValueError
            For a product out of its limit; an ``AttributeError`` for a name that is no parameter.
        """
        return replace(self, **{name: getattr(self, name) * f for name, f in factors.items()})

    def as_dict(self) -> dict[str, float]:
        """The parameters by name, in field order (the plant FMU's parameters of the same names)."""
        return {f.name: getattr(self, f.name) for f in fields(self)}


PARAMETER_NAMES: tuple[str, ...] = tuple(f.name for f in fields(PlantParams))

#: Named presets (:func:`preset`): ``table1``, Table 1 as printed (``Kr`` = 1.6 N.m/rad, ``theta0`` =
#: 0.1 urad), and ``dual-mode`` (``Kr`` = 160 N.m/rad, ``theta0`` = 0.1 mrad: 25 nm stays in
#: microdynamics, 400 nm breaks away); the reading of Table 1: the guide's model page (docs/model.md).
PRESETS: dict[str, PlantParams] = {
    # Table 1 exactly as printed (Kr = 1.6 N.m/rad, theta0 = 0.1 urad).
    "table1": PlantParams(),
    # Kr = 1.6e2 N.m/rad and theta0 = 0.1 mrad: 25 nm stays in microdynamics, 400 nm breaks away.
    "dual-mode": PlantParams(Kr=160.0, theta0=1e-4),
}


def preset(name: str) -> PlantParams:
    """The plant parameters of the preset ``name``.

    Parameters
    ----------
    name : str
        A key of :data:`PRESETS` (``table1``, ``dual-mode``).

    Returns
    -------
    PlantParams
        The preset.

    Raises
    ------
    ValueError
        For an unknown name, naming the known ones (a refused value, never a ``KeyError``, which stays
        an internal error).
    """
    if name not in PRESETS:
        raise ValueError(f"preset {name!r} is unknown (known: {', '.join(PRESETS)})")
    return PRESETS[name]
