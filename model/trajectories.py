"""Reference nut trajectories ``x_d(t)`` [m] with exact first and second derivatives.

Every trajectory is ``evaluate(t) -> (x, v, a)`` in m, m/s, m/s2 and starts at ``t_start`` [s] from
rest at 0 (except the sine, which starts moving). The controller divides by the lead to get
``theta_d``, ``theta_d'`` and ``theta_d''`` (Eq. 7, Eq. 9).

* :class:`RiseAndReturn` is the paper's move (Figures 4 and 5): up to the maximum displacement in
  ``rise_time`` and back in the same time, at constant velocity. Its "sharp turn" at the maximum, and
  the start and the stop, are constant-acceleration blends of duration ``2*blend`` (``blend`` on each
  side of the corner, at the start and the end ``blend`` inside the move): velocity is continuous and
  ``x_d''`` is bounded by ``V/blend`` with ``V = amplitude/(rise_time - blend)``.
* :class:`RiseHoldReturn` is the "fast move, hold, return" reading of the paper's command (issue 14):
  up to the maximum in ``rise_time`` (constant velocity between constant-acceleration blends of
  ``blend`` at the start and at the maximum: the "sharp turn" into the hold), a hold of ``hold``
  seconds at the maximum, then back to 0 in ``rise_time`` the same way. ``x_d''`` is bounded by
  ``V/blend`` with ``V = amplitude/(rise_time - blend)``; the controller FMU has no ``hold``
  parameter, so through the FMU the hold is the default :data:`HOLD`.
* :class:`Quintic` is a smooth point-to-point move (minimum-jerk polynomial, zero velocity and
  acceleration at both ends), then a hold.
* :class:`Sine` is ``amplitude*sin(2*pi*frequency*(t - t_start))``.
"""
from __future__ import annotations

import math
from bisect import bisect_right
from dataclasses import dataclass, field

from . import checks


class PiecewiseAcceleration:
    """A motion of constant-acceleration pieces from rest at 0: exact position, velocity, acceleration."""

    def __init__(self, t_start: float, pieces: list[tuple[float, float]]) -> None:
        """``pieces`` are ``(duration [s], acceleration [m/s2])``, played from ``t_start``."""
        self.starts, self.states, self.accels = [], [], []
        t, x, v = t_start, 0.0, 0.0
        for duration, a in pieces:
            self.starts.append(t)
            self.states.append((x, v))
            self.accels.append(a)
            x, v, t = x + v * duration + 0.5 * a * duration * duration, v + a * duration, t + duration
        self.t_start, self.t_end, self.final = t_start, t, (x, v)

    def evaluate(self, t: float) -> tuple[float, float, float]:
        if t <= self.t_start:
            return 0.0, 0.0, 0.0
        if t >= self.t_end:
            x, v = self.final
            return x + v * (t - self.t_end), v, 0.0
        i = bisect_right(self.starts, t) - 1
        (x0, v0), a, dt = self.states[i], self.accels[i], t - self.starts[i]
        return x0 + v0 * dt + 0.5 * a * dt * dt, v0 + a * dt, a


def _check_blended_move(move: RiseAndReturn | RiseHoldReturn) -> None:
    """The checks shared by the blended moves: finite ``amplitude`` and ``t_start``, ``rise_time`` and
    ``blend`` > 0 with ``blend < rise_time/2`` (the two blends of a rise must not overlap)."""
    checks.finite("amplitude", move.amplitude)
    checks.positive("rise_time", move.rise_time)
    checks.positive("blend", move.blend)
    checks.finite("t_start", move.t_start)
    if not move.blend < 0.5 * move.rise_time:
        raise ValueError(f"blend = {move.blend!r} is out of range (must be < rise_time/2 = {0.5 * move.rise_time!r})")


@dataclass(frozen=True)
class RiseAndReturn:
    """The paper's rise-to-maximum-and-return move with blended corners (see the module docstring)."""

    amplitude: float = 25e-9  # maximum nut displacement [m] (may be negative)
    rise_time: float = 1.0  # time from the start to the maximum [s]
    blend: float = 0.02  # half-duration of the constant-acceleration turn [s]
    t_start: float = 0.0  # [s]
    _motion: PiecewiseAcceleration = field(init=False, repr=False, compare=False)  # set by __post_init__

    def __post_init__(self) -> None:
        _check_blended_move(self)
        T, tb = self.rise_time, self.blend
        V = self.amplitude / (T - tb)
        a = V / tb
        motion = PiecewiseAcceleration(self.t_start, [
            (tb, a), (T - 2 * tb, 0.0), (2 * tb, -a), (T - 2 * tb, 0.0), (tb, a)])
        object.__setattr__(self, "_motion", motion)

    @property
    def duration(self) -> float:
        return 2.0 * self.rise_time

    def evaluate(self, t: float) -> tuple[float, float, float]:
        return self._motion.evaluate(t)


#: [s] default hold of :class:`RiseHoldReturn` at the maximum: long enough for a response with the
#: paper's 3 s PI rise time (and half as much again) to reach 90 % of the maximum before the return.
HOLD = 5.0


@dataclass(frozen=True)
class RiseHoldReturn:
    """Rise to the maximum, hold, return (see the module docstring); the blends as in :class:`RiseAndReturn`."""

    amplitude: float = 25e-9  # maximum nut displacement [m] (may be negative)
    rise_time: float = 0.1  # time from the start to the maximum, and of the return [s]
    blend: float = 0.02  # duration of each constant-acceleration blend [s]
    t_start: float = 0.0  # [s]
    hold: float = HOLD  # time at the maximum [s]
    _motion: PiecewiseAcceleration = field(init=False, repr=False, compare=False)  # set by __post_init__

    def __post_init__(self) -> None:
        _check_blended_move(self)
        checks.nonnegative("hold", self.hold)
        T, tb = self.rise_time, self.blend
        a = self.amplitude / (T - tb) / tb
        move = [(tb, a), (T - 2 * tb, 0.0), (tb, -a)]
        motion = PiecewiseAcceleration(self.t_start, [*move, (self.hold, 0.0), *((d, -acc) for d, acc in move)])
        object.__setattr__(self, "_motion", motion)

    @property
    def duration(self) -> float:
        return 2.0 * self.rise_time + self.hold

    def evaluate(self, t: float) -> tuple[float, float, float]:
        return self._motion.evaluate(t)


@dataclass(frozen=True)
class Quintic:
    """Minimum-jerk point-to-point move of ``amplitude`` [m] in ``move_time`` [s], then a hold."""

    amplitude: float = 25e-9
    move_time: float = 1.0
    t_start: float = 0.0

    def __post_init__(self) -> None:
        checks.finite("amplitude", self.amplitude)
        checks.positive("move_time", self.move_time)
        checks.finite("t_start", self.t_start)

    @property
    def duration(self) -> float:
        return self.move_time

    def evaluate(self, t: float) -> tuple[float, float, float]:
        T = self.move_time
        s = min(max((t - self.t_start) / T, 0.0), 1.0)
        A = self.amplitude
        x = A * s ** 3 * (10.0 - 15.0 * s + 6.0 * s * s)
        v = A * 30.0 * s * s * (1.0 - s) ** 2 / T
        a = A * 60.0 * s * (1.0 - s) * (1.0 - 2.0 * s) / T / T  # not / (T*T): 0 for T < 1.6e-162
        return x, v, a


@dataclass(frozen=True)
class Sine:
    """``amplitude*sin(2*pi*frequency*(t - t_start))`` [m] for ``t >= t_start``, 0 before."""

    amplitude: float = 25e-9
    frequency: float = 0.5  # [Hz]
    t_start: float = 0.0

    def __post_init__(self) -> None:
        checks.finite("amplitude", self.amplitude)
        checks.positive("frequency", self.frequency)
        checks.finite("t_start", self.t_start)

    @property
    def duration(self) -> float:
        return 1.0 / self.frequency

    def evaluate(self, t: float) -> tuple[float, float, float]:
        if t < self.t_start:
            return 0.0, 0.0, 0.0
        w = 2.0 * math.pi * self.frequency
        phase = w * (t - self.t_start)
        A = self.amplitude
        return A * math.sin(phase), A * w * math.cos(phase), -A * w * w * math.sin(phase)


#: Any of the reference profiles: each has ``duration`` [s] and ``evaluate(t)`` -> (x, v, a).
Profile = RiseAndReturn | Quintic | Sine | RiseHoldReturn

#: Profiles by name, with the index used by the controller FMU's ``trajectory`` parameter.
PROFILES = {"rise-return": RiseAndReturn, "quintic": Quintic, "sine": Sine, "rise-hold-return": RiseHoldReturn}
PROFILE_INDEX = {name: i for i, name in enumerate(PROFILES)}


def make_profile(name: str, amplitude: float, time_scale: float, blend: float = 0.02,
                 t_start: float = 0.0) -> Profile:
    """Build a profile from the controller FMU's parameters: ``time_scale`` is the rise time, the move
    time or the period [s]; ``blend`` is used by the rise-and-return moves only (the rise-hold-return
    move holds for :data:`HOLD`)."""
    if name == "rise-return":
        return RiseAndReturn(amplitude, time_scale, blend, t_start)
    if name == "rise-hold-return":
        return RiseHoldReturn(amplitude, time_scale, blend, t_start)
    if name == "quintic":
        return Quintic(amplitude, time_scale, t_start)
    if name == "sine":
        return Sine(amplitude, 1.0 / time_scale, t_start)
    raise ValueError(f"trajectory {name!r} is unknown (known: {', '.join(PROFILES)})")
