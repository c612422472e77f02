"""The ball-screw plant ``J*theta'' + B*theta' + F_f = u`` with reset-integrator friction (Eq. 1-3),
stepped exactly over a communication step with every stick/slip switch located inside the step.

Reset integrator (Eq. 1), with ``v = theta'``::

    p' = 0   while (v > 0 and p >= theta0) or (v < 0 and p <= -theta0),   else p' = v

Friction torque: stick (microdynamics, Eq. 2) ``F_f = Kr*(1+A)*p + Br*p'``; slip (macrodynamics,
Eq. 3) ``F_f = Kr*theta0*sgn(p)``. In stick ``p' = v``, so the plant is Eq. 4 in ``p``; in slip ``p``
is held at ``+/-theta0`` and the plant is a damped mass under the constant Coulomb torque.

Switches: stick -> slip(+/-) when ``|p|`` reaches ``theta0`` moving outward; slip -> stick when the
velocity changes sign. The torque is held constant over a step (zero-order hold), so each mode is a
linear system with constant input, solved exactly by :class:`model.linear.LinearMode`; events are
located by safeguarded Newton iteration on the exact position or velocity, and the step restarts in
the new mode from the event.
"""
from __future__ import annotations

import math
import struct
from collections.abc import Callable
from enum import IntEnum
from typing import NamedTuple

from .linear import LinearMode, Response
from .params import PlantParams

_MAX_EVENTS_PER_STEP = 10_000
_ARITHMETIC_ITERATIONS = 40  # of _bracketed_root before it may bisect the floats (see there)
_NO_RESPONSE = Response(*(6 * (math.nan,)))  # the cache's placeholder while its step size is NaN (nothing cached)


class Mode(IntEnum):
    """Discrete friction mode."""

    SLIP_NEG = -1  # macrodynamics, p = -theta0
    STICK = 0  # microdynamics, |p| <= theta0
    SLIP_POS = 1  # macrodynamics, p = +theta0


class PlantState(NamedTuple):
    """Continuous and discrete state: ``theta`` [rad], ``omega`` [rad/s], ``p`` [rad], ``mode``."""

    theta: float = 0.0
    omega: float = 0.0
    p: float = 0.0
    mode: Mode = Mode.STICK


class Plant:
    """Exact stepper of the plant for one parameter set (precomputes both modes' constants)."""

    __slots__ = ("params", "stick", "slip", "_cache_h", "_cache")

    def __init__(self, params: PlantParams) -> None:
        self.params = params
        self.stick = LinearMode(params.J, params.B + params.Br, params.K)  # Eq. 4 in p
        self.slip = LinearMode(params.J, params.B, 0.0)  # J*theta'' + B*theta' = u -/+ Kr*theta0
        self._cache_h = math.nan
        self._cache = (_NO_RESPONSE, _NO_RESPONSE)

    # -- outputs ---------------------------------------------------------------------------------
    def friction_torque(self, state: PlantState) -> float:
        """``F_f`` [N.m]: Eq. 2 in stick (with ``p' = omega``), Eq. 3 in slip."""
        P = self.params
        if state.mode == Mode.STICK:
            return P.K * state.p + P.Br * state.omega
        return state.mode * P.coulomb_torque

    def settle(self, state: PlantState, torque: float) -> PlantState:
        """Decide the mode of a state that sits on a switching boundary (at a start or after an event).

        In stick at ``p = +theta0``: slip(+) if moving outward, or at rest with ``u > Kr*(1+A)*theta0``.
        In slip(+): stick if moving back, or at rest with ``u < Kr*theta0``. Symmetric for (-).
        """
        P = self.params
        theta, omega, p, mode = state
        if mode == Mode.STICK:
            if -P.theta0 < p < P.theta0:  # inside the stick region: nothing to decide
                return state
            for sign, slip_mode in ((1.0, Mode.SLIP_POS), (-1.0, Mode.SLIP_NEG)):
                if sign * p >= P.theta0:
                    outward = sign * omega
                    if outward > 0.0 or (outward == 0.0 and sign * torque > P.breakaway_torque):
                        return PlantState(theta, omega, sign * P.theta0, slip_mode)
                    return PlantState(theta, omega, sign * P.theta0, mode)
            return state
        outward = mode * omega
        if outward < 0.0 or (outward == 0.0 and mode * torque < P.coulomb_torque):
            return PlantState(theta, omega, mode * P.theta0, Mode.STICK)
        return state

    # -- stepping ----------------------------------------------------------------------------------
    def advance(self, state: PlantState, torque: float, h: float) -> PlantState:
        """State after ``h`` [s] under the constant ``torque`` [N.m], with every switch located.

        ``h`` must be > 0 and ``torque`` finite (checked by the callers that take outside input).
        """
        if state.mode != Mode.STICK or not -self.params.theta0 < state.p < self.params.theta0:
            state = self.settle(state, torque)  # (a state inside the stick region needs no decision)
        fast = self._step_without_event(state, torque, h)
        if fast is not None:
            return fast
        remaining = h
        for _ in range(_MAX_EVENTS_PER_STEP):
            state, t_event = self._advance_to_event(state, torque, remaining)
            if t_event is None:
                return state
            remaining -= t_event
            if remaining <= 0.0:
                return state
        raise RuntimeError(f"more than {_MAX_EVENTS_PER_STEP} stick/slip switches in one step of {h} s")

    def _responses(self, h: float) -> tuple[Response, Response]:
        """Transition coefficients of both modes over ``h``, cached for the last step size."""
        if h != self._cache_h:
            self._cache = (self.stick.response(h), self.slip.response(h))
            self._cache_h = h
        return self._cache

    def _mode_inputs(self, state: PlantState, torque: float) -> tuple[LinearMode, float, float]:
        """The mode's linear system, its position coordinate and its constant force."""
        if state.mode == Mode.STICK:
            return self.stick, state.p, torque
        return self.slip, state.theta, torque - state.mode * self.params.coulomb_torque

    def _step_without_event(self, state: PlantState, torque: float, h: float) -> PlantState | None:
        """The end state if provably no switch happens within ``h``; ``None`` otherwise.

        Stick (real eigenvalues): the velocity has at most one zero in ``t > 0``, so if it has the same
        sign (or is zero) at both ends, ``p`` is monotone over the step and staying inside
        ``(-theta0, theta0)`` at the end suffices.
        Slip: the velocity is monotone, so a switch happened iff its sign changed.
        """
        theta, omega, p, mode = state
        r_stick, r_slip = self._cache if h == self._cache_h else self._responses(h)
        if mode == Mode.STICK:
            if self.stick.disc <= 0.0:
                return None
            p1 = r_stick.xx * p + r_stick.xv * omega + r_stick.xf * torque
            w1 = r_stick.vx * p + r_stick.vv * omega + r_stick.vf * torque
            if abs(p1) >= self.params.theta0 or omega * w1 < 0.0:
                return None
            return PlantState(theta + (p1 - p), w1, p1, mode)
        f = torque - mode * self.params.coulomb_torque
        w1 = r_slip.vv * omega + r_slip.vf * f
        if mode * w1 <= 0.0:
            return None
        return PlantState(theta + r_slip.xv * omega + r_slip.xf * f, w1, p, mode)

    def _advance_to_event(self, state: PlantState, torque: float, h: float) -> tuple[PlantState, float | None]:
        """Advance in the current mode to the first switch within ``h`` or to ``h``.

        Returns the new (settled) state and the event time, or ``None`` if no switch occurred.
        """
        lin, x0, f = self._mode_inputs(state, torque)
        v0 = state.omega
        t_event = self._first_event(state, lin, x0, v0, f, h)
        t = h if t_event is None else t_event
        r = lin.response(t)
        x1 = r.xx * x0 + r.xv * v0 + r.xf * f
        v1 = r.vx * x0 + r.vv * v0 + r.vf * f
        theta0 = self.params.theta0
        if state.mode == Mode.STICK:
            p1 = x1
            if t_event is not None:  # the event is |p| = theta0: clamp rounding onto the boundary
                p1 = math.copysign(theta0, x1)
                if v1 * p1 < 0.0:
                    # an inward velocity at an outward crossing is the rounding of the velocity zero
                    # the crossing starts from (see _first_event): the state there is at rest
                    v1 = 0.0
            elif abs(x1) >= theta0:
                # No crossing was found, so p ended on the boundary within rounding (a state that started
                # there and moved inward or stayed): clamp, and drop a rounding-level outward velocity.
                p1 = math.copysign(theta0, x1)
                if v1 * p1 > 0.0:
                    v1 = 0.0
            new = PlantState(state.theta + (p1 - x0), v1, p1, state.mode)
        else:
            if t_event is not None:  # the event is omega = 0
                v1 = 0.0
            new = PlantState(x1, v1, state.p, state.mode)
        if t_event is None:
            return new, None
        return self.settle(new, torque), t_event

    def _first_event(self, state: PlantState, lin: LinearMode, x0: float, v0: float, f: float,
                     h: float) -> float | None:
        """Time of the first switch in ``(0, h]``, or ``None``.

        In stick the search covers at most two periods of an oscillatory mode, which bounds the work
        per step (at most four velocity zeros) whatever ``h`` and the parameters. It ends at the last
        velocity zero in them, at least 1.5 periods: ending at a time where ``p`` may touch the bound
        (two periods after a start at rest on it) would take the touch for a crossing, while a touch
        at a turn is recognised as one. That loses no event: with
        ``p_eq = f/k``, ``p(t + n*period) - p_eq = rho**n*(p(t) - p_eq)``, ``0 < rho = exp(s*period)
        <= 1``. If ``|p_eq| < theta0``, a crossing ``p(t*) >= theta0`` at ``t* = t + n*period`` has
        ``p(t) - p_eq = (p(t*) - p_eq)/rho**n >= theta0 - p_eq > 0``, so ``p`` crossed already in the
        first period (likewise for ``-theta0``). If ``|p_eq| >= theta0``, ``p - p_eq`` takes both
        signs in every period, so ``p`` passes ``p_eq`` and hence the bound within the first period.
        The half period beyond the first is a margin for the rounding of the period. Without this bound an
        underdamped step of 1e5 s enumerated 2.5e7 zeros (54 s, 1.4 GB; issue 11).
        """
        if state.mode != Mode.STICK:
            # slip: the event is the velocity crossing zero against the slip direction
            zeros = lin.velocity_zeros(x0, v0, f, h)
            if zeros:
                return zeros[0]
            r = lin.response(h)
            v1 = r.vv * v0 + r.vf * f
            return h if state.mode * v1 < 0.0 else None
        theta0 = self.params.theta0
        if h <= 2.0 * lin.period:
            zeros = lin.velocity_zeros(x0, v0, f, h)
            edges = [0.0, *zeros, h]
        else:  # an oscillatory mode: stop at the last turn within two periods (see the docstring)
            zeros = lin.velocity_zeros(x0, v0, f, 2.0 * lin.period)
            edges = [0.0, *zeros]
        touch = 4.0 * math.ulp(theta0)
        for i, (ta, tb) in enumerate(zip(edges, edges[1:], strict=False)):
            for bound in (theta0, -theta0):  # p monotone on [ta, tb]: a crossing brackets
                def beyond(t: float, bound: float = bound) -> float:
                    return self._beyond(lin, x0, v0, f, bound, t)
                da, db = beyond(ta), beyond(tb)
                if da < 0.0 <= db:
                    if i < len(zeros) and db <= touch:
                        # p turns at tb, on the boundary within rounding: it touches the limit with
                        # zero velocity and stays in stick (a tangency, not a breakaway)
                        continue
                    def outward(t: float, bound: float = bound) -> float:  # d(beyond)/dt
                        return math.copysign(self._velocity(lin, x0, v0, f, t), bound)
                    return _bracketed_root(beyond, outward, ta, tb)
                if 0.0 <= da <= touch < db and f * math.copysign(1.0, bound) > self.params.breakaway_torque:
                    # p is on the boundary at a turn (a tangency above, or the step's start with an
                    # inward velocity whose reversal is below the time resolution) and the torque
                    # exceeds breakaway: it breaks away there. Clamping it instead (the rounding case
                    # of _advance_to_event) would drop the torque's effect for the whole step.
                    return ta
        return None

    @staticmethod
    def _beyond(lin: LinearMode, x0: float, v0: float, f: float, bound: float, t: float) -> float:
        """How far ``p(t)`` is past ``bound`` (> 0 outside), in coordinates centred on the bound.

        ``p(t) - bound = xx*(x0 - bound) + xv*v0 + xf*(f - k*bound)`` (the bound is the equilibrium
        of the force ``k*bound``), which keeps full relative precision for a start on or near the
        bound: a turn there with a tiny inward velocity is an excursion far below ``ulp(theta0)``.
        """
        r = lin.response(t)
        d = r.xx * (x0 - bound) + r.xv * v0 + r.xf * (f - lin.k * bound)
        return d if bound > 0.0 else -d

    @staticmethod
    def _velocity(lin: LinearMode, x0: float, v0: float, f: float, t: float) -> float:
        r = lin.response(t)
        return r.vx * x0 + r.vv * v0 + r.vf * f


def _bracketed_root(g: Callable[[float], float], dg: Callable[[float], float], ta: float, tb: float) -> float:
    """Root of ``g`` in ``[ta, tb]`` where ``g(ta)`` and ``g(tb)`` differ in sign (or ``g(tb) = 0``).

    Newton steps from the bracket end nearer the root, falling back to bisection whenever a step
    leaves the bracket; stops when the bracket is a few ulps wide or ``g`` is exactly zero. Both
    converge linearly toward a root many decades below the bracket's width (a free mass of tiny ``J``
    crosses ``theta0`` after 1e-158 s of a 1e4 s step: 200 halvings did not reach it, 10 ms); after
    :data:`_ARITHMETIC_ITERATIONS`, while the bracket still spans more than a factor 2, it bisects the
    floats of the bracket instead (the midpoint of their bit patterns): at most 64 such steps reach a
    factor 2 from any bracket in ``[0, inf)``, where the usual steps converge again. A bracket already
    within a factor 2 by then keeps the usual steps, so the results of every ordinary step are unchanged.
    """
    ga = g(ta)
    t = tb
    for i in range(200):
        gt = g(t)
        if gt == 0.0:
            return t
        if (gt > 0.0) == (ga > 0.0):
            ta, ga = t, gt
        else:
            tb = t
        if tb - ta <= 4.0 * math.ulp(tb):
            return tb
        if i >= _ARITHMETIC_ITERATIONS and tb > 2.0 * ta:
            t = _float_midpoint(ta, tb)
            continue
        slope = dg(t)
        t_new = t - gt / slope if slope != 0.0 else math.nan
        t = t_new if ta < t_new < tb else 0.5 * (ta + tb)
    return tb


def _float_midpoint(ta: float, tb: float) -> float:
    """The float halfway between ``0 <= ta < tb`` in the order of the floats (of their bit patterns)."""
    a, b = (struct.unpack("<q", struct.pack("<d", x))[0] for x in (ta, tb))
    midpoint: float = struct.unpack("<d", struct.pack("<q", (a + b) // 2))[0]
    return midpoint
