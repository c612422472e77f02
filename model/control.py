"""Control laws of the paper (Eq. 6-10 and Eq. 14), as a sampled-data controller.

At a communication point with measured screw angle ``theta`` [rad] and reference ``theta_d``,
``theta_d'``, ``theta_d''`` (Eq. 9 with ``v_c``)::

    e   = theta_d - theta                                        [rad]
    u   = Kc*e + (1/tau)*I + u_f,   I = integral of e dt         (Eq. 6, as written)
    u_f = w0*theta_d + w1*theta_d' + w2*theta_d'' + w3*v_c       (Eq. 7)
    dpsi/dt = Gamma*phi*e,  psi = [w0..w3],  phi = [theta_d, theta_d', theta_d'', v_c]   (Eq. 8-10)

Eq. 6 puts ``1/tau`` on the integral, so ``tau`` has the unit rad.s/(N.m); with the paper's
``tau = 0.05`` the integral gain is 20 N.m/(rad.s). ``Gamma`` is diagonal (per-component gains); the
paper's scalar ``gamma`` is the special case of equal entries.

Modes: PI (``u_f = 0``), PI+FF (``Gamma = 0``, ``psi`` fixed from Eq. 14) and PI+AFF (``psi`` adapted).
Eq. 14 takes ``w0 = c, w1 = b, w2 = a`` of Eq. 11 from the micro mode (Eq. 4: ``a = J``,
``b = B + Br``, ``c = Kr*(1+A)``) or the macro mode (``a = J``, ``b = B``, ``c = Kr``); the disturbance
``d`` is unknown to the design, so ``w3 = -d/v_c = 0``.

Integration rule: over a communication step of length ``h`` the measured angle is held (zero-order
hold), and the integral and the adaptation are advanced by the backward rectangle rule on the sample
at the end of the step, ``I += h*e(t+h)``, ``psi += h*Gamma*phi(t+h)*e(t+h)``, with the held angle.
With the default Gauss-Seidel ordering the held angle is the plant's angle at ``t+h``, so ``e(t+h)``
is the exact error at the new communication point and the controller is the standard discrete PI
whose output at ``t_k`` uses ``e_k`` and ``I_k``; the update is explicit in the data and unconditionally
stable for the integrator. A higher-order rule would buy nothing: the zero-order hold of the coupling
limits the co-simulation to first order in ``h`` either way (see the convergence test).
"""
from __future__ import annotations

from dataclasses import dataclass, field
from enum import IntEnum
from typing import NamedTuple, cast

from . import checks
from .params import PlantParams


class ControllerMode(IntEnum):
    """The control law (the controller FMU's ``mode``).

    Attributes
    ----------
    PI : int
        0: PI, Eq. 6 with ``u_f = 0``.
    PI_FF : int
        1: PI + feedforward, ``psi`` fixed from Eq. 14 (``Gamma = 0``).
    PI_AFF : int
        2: PI + adaptive feedforward, ``psi`` adapted by Eq. 8-10.
    """

    PI = 0
    PI_FF = 1
    PI_AFF = 2


class FFCoefficients(IntEnum):
    MICRO = 0  # Eq. 4
    MACRO = 1  # Eq. 5


def model_coefficients(model: PlantParams, which: FFCoefficients) -> tuple[float, float, float, float]:
    """``psi`` of Eq. 14, ``(w0, w1, w2, w3) = (c, b, a, -d/v_c)`` with ``d = 0``, from the design model."""
    if which == FFCoefficients.MICRO:
        return model.K, model.B + model.Br, model.J, 0.0
    return model.Kr, model.B, model.J, 0.0


class Reference(NamedTuple):
    """``theta_d`` [rad], ``theta_d'`` [rad/s], ``theta_d''`` [rad/s2]."""

    theta: float
    dtheta: float
    ddtheta: float


@dataclass(frozen=True)
class ControllerParams:
    """Gains of Eq. 6-10 (SI units; ``tau`` in rad.s/(N.m) as Eq. 6 is written); validated on construction.

    Parameters
    ----------
    mode : ControllerMode or int, optional
        The control law, 0 to 2 (PI, PI+FF, PI+AFF).
    Kc : float, optional
        Proportional gain [N.m/rad] of Eq. 6, >= 0.
    tau : float, optional
        Integral time [rad.s/(N.m)] of Eq. 6, the integral's gain being ``1/tau``, > 0.
    gamma : tuple[float, float, float, float], optional
        diag(Gamma) of Eq. 10, the adaptation gains of ``w0..w3``, each >= 0, in N.m/(rad3.s),
        N.m.s/rad3, N.m.s3/rad3 and N.m/(rad.s) (``dw_i/dt = gamma_i*phi_i*e``); used in PI+AFF only.
    v_c : float, optional
        Constant of the disturbance compensator [1] (``phi_3`` of Eq. 9), >= 0.

    Raises
    ------
    ValueError
        For a gain that is not a finite number within its limit, or an unknown mode (one line).
    """

    mode: ControllerMode = ControllerMode.PI_AFF
    Kc: float = 125.0  # [N.m/rad]
    tau: float = 0.05  # [rad.s/(N.m)]
    gamma: tuple[float, float, float, float] = (0.0, 0.0, 0.0, 0.0)  # diag(Gamma), units per component
    v_c: float = 1.0  # constant of the disturbance compensator [1]

    def __post_init__(self) -> None:
        checks.nonnegative("Kc", self.Kc)
        checks.nonnegative("v_c", self.v_c)
        checks.positive("tau", self.tau)
        for i, g in enumerate(self.gamma):
            checks.nonnegative(f"gamma{i}", g)
        object.__setattr__(self, "mode", ControllerMode(self.mode))


class ControllerState(NamedTuple):
    """``I`` = integral of e dt [rad.s] and ``psi = (w0, w1, w2, w3)``."""

    integral: float
    psi: tuple[float, float, float, float]


@dataclass
class Controller:
    """Eq. 6-10 as a sampled-data law; ``psi0`` is the initial (PI+AFF) or fixed (PI+FF) ``psi``."""

    params: ControllerParams
    psi0: tuple[float, float, float, float] = (0.0, 0.0, 0.0, 0.0)
    state: ControllerState = field(init=False)

    def __post_init__(self) -> None:
        for i, w in enumerate(self.psi0):
            checks.finite(f"w{i} start", w)
        if self.params.mode == ControllerMode.PI:
            self.psi0 = (0.0, 0.0, 0.0, 0.0)
        self.state = ControllerState(0.0, cast("tuple[float, float, float, float]", tuple(self.psi0)))

    def torque(self, ref: Reference, theta: float) -> float:
        """``u`` [N.m] of Eq. 6 and Eq. 7 for the current state and measured ``theta`` [rad]."""
        e = ref.theta - theta
        P, (w0, w1, w2, w3) = self.params, self.state.psi
        return (P.Kc * e + self.state.integral / P.tau
                + w0 * ref.theta + w1 * ref.dtheta + w2 * ref.ddtheta + w3 * P.v_c)

    def advance(self, ref_end: Reference, theta_held: float, h: float) -> None:
        """Advance ``I`` and (PI+AFF) ``psi`` over a step ``h`` [s], backward rectangle rule (see above)."""
        e = ref_end.theta - theta_held
        integral, psi = self.state
        if self.params.mode == ControllerMode.PI_AFF:
            g0, g1, g2, g3 = self.params.gamma
            he = h * e
            psi = (psi[0] + g0 * ref_end.theta * he, psi[1] + g1 * ref_end.dtheta * he,
                   psi[2] + g2 * ref_end.ddtheta * he, psi[3] + g3 * self.params.v_c * he)
        self.state = ControllerState(integral + h * e, psi)
