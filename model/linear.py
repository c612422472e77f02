"""Exact solution of the linear second-order system of one friction mode (Eq. 4 and Eq. 3 with Eq. 5's
mass), driven by a constant force, and the location of its velocity zeros.

Both modes of the plant are instances of ``J*x'' + c*x' + k*x = f`` with constant ``f`` over a
communication step (zero-order hold):

* stick (Eq. 4): ``x = p``, ``c = B + Br``, ``k = Kr*(1+A)``, ``f = u``;
* slip (Eq. 1-3 in the macrodynamic mode): ``x = theta``, ``c = B``, ``k = 0``, ``f = u -/+ Kr*theta0``.

With ``y1`` the solution of the free system from ``x(0) = 0, x'(0) = 1`` and ``Y`` its integral,

    x(t) = (y1' + (c/J)*y1)*x0 + y1*v0 + (Y/J)*f
    v(t) = -(k/J)*y1*x0      + y1'*v0 + (y1/J)*f

which is the exact matrix exponential of the 2x2 system and its integral. ``y1``, ``y1'`` and ``Y`` are
evaluated by the formula that is well conditioned in each regime (a power series for short times,
exponentials of the eigenvalues for well separated real ones, hyperbolic or trigonometric forms near
critical damping and for complex ones), so the result is accurate for stiff modes (the stick mode of
Table 1 has eigenvalues near -58,000 1/s) and for any step length.
"""
from __future__ import annotations

import math
import sys
from typing import NamedTuple

_SERIES_LIMIT = 2.0  # use the power series when t*(|c/J| + sqrt(k/J)) <= this
_SERIES_TERMS = 34  # 2**34/34! < 1e-28: the truncated series is exact to rounding

#: Largest ``rate = c/J + sqrt(k/J)`` [1/s] for which :meth:`LinearMode._series` stays finite,
#: ``DBL_MAX**(1/34)`` = 1.16e9 1/s. The series carries the derivatives ``y1^(n)(0)`` for ``n <= 34``,
#: which follow ``d(n+2) = -a*d(n+1) - w2*d(n)`` from ``d(0) = 0, d(1) = 1``; by induction
#: ``|d(n)| <= r**(n-1)`` for ``r >= 1`` the positive root of ``r**2 = a*r + w2``, and ``r <= a + sqrt(w2)
#: = rate``. So ``rate**34 <= DBL_MAX`` keeps every carried derivative finite; beyond it they overflow and
#: the coefficients come out NaN (measured: NaN from rate ~ 3e9 1/s on).
MAX_RATE = sys.float_info.max ** (1.0 / _SERIES_TERMS)
_NEAR_CRITICAL = 0.5  # below this q*t the hyperbolic form replaces the eigenvalue differences


class Response(NamedTuple):
    """Transition coefficients over a time ``t`` (see the module docstring)."""

    xx: float  # dx(t)/dx0
    xv: float  # dx(t)/dv0 [s]
    vx: float  # dv(t)/dx0 [1/s]
    vv: float  # dv(t)/dv0
    xf: float  # dx(t)/df [1/(kg.m2) * s2], i.e. Y/J
    vf: float  # dv(t)/df, i.e. y1/J


def _phi1(lam: float, t: float) -> float:
    """``(exp(lam*t) - 1)/lam``, with its limit ``t`` at ``lam = 0``."""
    return t if lam == 0.0 else math.expm1(lam * t) / lam


class LinearMode:
    """``J*x'' + c*x' + k*x = f`` with ``J > 0``, ``c >= 0``, ``k >= 0`` (SI units of the mode)."""

    __slots__ = ("J", "c", "k", "a", "w2", "s", "disc", "q", "lam1", "lam2", "rate", "period")

    def __init__(self, J: float, c: float, k: float) -> None:
        self.J, self.c, self.k = J, c, k
        self.a = c / J  # [1/s]
        self.w2 = k / J  # squared undamped natural frequency [1/s2]
        self.s = -0.5 * self.a  # real part of the eigenvalues [1/s]
        self.disc = self.s * self.s - self.w2
        self.q = math.sqrt(abs(self.disc))  # half the eigenvalue gap, or the damped frequency [1/s]
        if self.disc > 0.0:
            self.lam2 = self.s - self.q  # most negative eigenvalue, computed without cancellation
            self.lam1 = self.w2 / self.lam2  # product of the eigenvalues is w2
        else:
            self.lam1 = self.lam2 = self.s
        self.rate = self.a + math.sqrt(self.w2)  # scale of the fastest dynamics [1/s]
        # Oscillatory modes: x(t + period) - x_eq = exp(s*period)*(x(t) - x_eq), with x_eq = f/k the
        # equilibrium, so every later period repeats the first one shrunk toward x_eq. [s]
        self.period = 2.0 * math.pi / self.q if self.disc < 0.0 else math.inf

    # -- transition over a time t ---------------------------------------------------------------
    def response(self, t: float) -> Response:
        """Exact transition coefficients over ``t >= 0`` [s]."""
        y1, dy1, Y = self._basis(t)
        return Response(dy1 + self.a * y1, y1, -self.w2 * y1, dy1, Y / self.J, y1 / self.J)

    def _basis(self, t: float) -> tuple[float, float, float]:
        """``(y1(t), y1'(t), Y(t))`` by the formula that is well conditioned for this ``t``."""
        if t * self.rate <= _SERIES_LIMIT:
            return self._series(t)
        a, w2, s, q = self.a, self.w2, self.s, self.q
        if self.disc > 0.0 and q * t >= _NEAR_CRITICAL:
            l1, l2 = self.lam1, self.lam2
            d = l1 - l2
            e1, e2 = math.exp(l1 * t), math.exp(l2 * t)
            return (e1 - e2) / d, (l1 * e1 - l2 * e2) / d, (_phi1(l1, t) - _phi1(l2, t)) / d
        e = math.exp(s * t)
        if self.disc > 0.0:
            sh, ch = math.sinh(q * t) / q, math.cosh(q * t)
        elif self.disc < 0.0:
            sh, ch = math.sin(q * t) / q, math.cos(q * t)
        else:
            sh, ch = t, 1.0
        y1 = e * sh
        dy1 = e * (ch + s * sh)
        # Here w2*t**2 is of order one (t*rate > 2 with q*t < 0.5), so 1 - xx has no cancellation.
        return y1, dy1, (1.0 - dy1 - a * y1) / w2

    def _series(self, t: float) -> tuple[float, float, float]:
        """Taylor series of ``y1``, ``y1'`` and ``Y`` from the recurrence ``y'' = -a*y' - w2*y``."""
        a, w2 = self.a, self.w2
        d_prev, d_cur = 0.0, 1.0  # derivatives y1^(n), y1^(n+1) at 0, starting at n = 0
        term = 1.0  # t**n / n!
        y1 = dy1 = Y = 0.0
        for n in range(_SERIES_TERMS):
            Y += d_prev * term * t / (n + 1)
            y1 += d_prev * term
            dy1 += d_cur * term
            d_prev, d_cur = d_cur, -a * d_cur - w2 * d_prev
            term *= t / (n + 1)
        return y1, dy1, Y

    # -- where the velocity vanishes ------------------------------------------------------------
    def velocity_zeros(self, x0: float, v0: float, f: float, t_end: float) -> list[float]:
        """Times in ``(0, t_end)`` [s] where the velocity from ``(x0, v0)`` under ``f`` changes sign.

        The velocity of every mode is ``alpha*exp(lam1*t) + beta*exp(lam2*t)`` (real eigenvalues: at
        most one zero), ``(alpha + beta*t)*exp(s*t)`` (critical) or
        ``exp(s*t)*(alpha*cos(q*t) + beta*sin(q*t))`` (complex: zeros every ``pi/q``). With real
        eigenvalues ``alpha = (f/J + lam1*(v0 - lam2*x0))/(lam1 - lam2)``, which has no cancellation
        between the large terms ``dv0`` and ``lam2*v0`` of the stiff stick mode, and the zero is
        ``log1p(-v0/alpha)/(lam1 - lam2)``, accurate however close it is to the start.
        """
        s, q = self.s, self.q
        if self.disc > 0.0 and q * t_end > 1e-6:
            l1, l2 = self.lam1, self.lam2
            alpha = (f / self.J + l1 * (v0 - l2 * x0)) / (l1 - l2)
            if alpha == 0.0 or -v0 / alpha <= 0.0:  # -beta/alpha = 1 - v0/alpha must exceed 1
                return []
            t = math.log1p(-v0 / alpha) / (l1 - l2)
            return [t] if 0.0 < t < t_end else []
        dv0 = (f - self.c * v0 - self.k * x0) / self.J
        if self.disc >= 0.0 or q * t_end <= 1e-6:
            beta = dv0 - s * v0
            if beta == 0.0:
                return []
            t = -v0 / beta
            return [t] if 0.0 < t < t_end else []
        phase = math.atan2((dv0 - s * v0) / q, v0)  # alpha*cos + beta*sin = R*cos(q*t - phase)
        first = (phase + 0.5 * math.pi) / q
        first -= math.floor(first * q / math.pi) * math.pi / q  # earliest zero >= 0
        zeros = []
        t = first
        while t < t_end:
            if t > 0.0:
                zeros.append(t)
            t += math.pi / q
        return zeros
