"""Independent event-driven reference integrator for the stick/slip (reset-integrator) plant.

This module deliberately imports nothing from the project packages (``model``, ``fmu_build``,
``cosim``): it re-implements the hybrid plant from its equations so that tests can check the
project's closed-form stepper against it.

Plant (SI units: rad, rad/s, N.m, kg.m^2, N.m.s/rad, N.m/rad, J)::

    K = Kr * (1 + A)                                   stick stiffness [N.m/rad]

    stick : p' = omega,   F = K*p + Br*omega,          valid while |p| <= theta0
    slip+ : p  = +theta0, F = +Kr*theta0
    slip- : p  = -theta0, F = -Kr*theta0
    all   : theta' = omega,   J*omega' = u - B*omega - F

Switches:

* stick -> slip+ when p reaches +theta0 with omega > 0, stick -> slip- when p reaches -theta0
  with omega < 0;
* slip+ -> stick when omega crosses zero downwards, slip- -> stick when it crosses upwards
  (omega is then set to exactly 0).

Integration is done mode by mode with ``scipy.integrate.solve_ivp(method='Radau')`` and terminal
event functions, separately within every zero-order-hold interval of the torque input, restarting
after each located event in the new mode.  Two extra states integrate the dissipated energy and the
input work, so energy balance can be checked independently.
"""

import numpy as np
from scipy.integrate import solve_ivp

STICK, SLIP_POS, SLIP_NEG = 0, 1, -1
"""Discrete modes: stick (microdynamics), slip in the positive / negative direction."""

MAX_SWITCHES_PER_INTERVAL = 10_000
"""Safety cap on mode switches within one zero-order-hold interval (guards against chattering)."""

# State vector indices: theta [rad], omega [rad/s], p [rad], dissipated energy [J], input work [J].
_THETA, _OMEGA, _P, _DISS, _WORK = range(5)


def breakaway_torque(params):
    """Static breakaway torque ``Kr*(1+A)*theta0`` [N.m] (stick friction at ``|p| = theta0``)."""
    return params["Kr"] * (1.0 + params["A"]) * params["theta0"]


def _decide_mode(mode, omega, p, u, K, Kr, theta0):
    """Mode to use from a (possibly boundary) state onwards, for a constant torque ``u`` [N.m].

    One decision step only; :func:`_settle_mode` iterates it.  ``omega`` [rad/s], ``p`` [rad].
    """
    if mode == STICK:
        if p >= theta0 and (omega > 0.0 or (omega == 0.0 and u - K * theta0 > 0.0)):
            return SLIP_POS
        if p <= -theta0 and (omega < 0.0 or (omega == 0.0 and u + K * theta0 < 0.0)):
            return SLIP_NEG
        return STICK
    if omega * mode < 0.0 or (omega == 0.0 and (u - mode * Kr * theta0) * mode < 0.0):
        return STICK
    return mode


def _enter_mode(mode, y, theta0):
    """Make the state consistent with entering ``mode``: clamp ``p`` to ``±theta0`` in slip."""
    if mode != STICK:
        y[_P] = mode * theta0


def _settle_mode(mode, y, u, K, Kr, theta0):
    """Apply the boundary mode decision until it is stable; return ``(mode, number_of_switches)``.

    ``y`` is modified in place (``p`` clamped when a slip mode is entered).  At most two switches
    can chain (e.g. slip+ -> stick -> slip-), the loop bound only protects against a logic error.
    """
    switches = 0
    for _ in range(3):
        new = _decide_mode(mode, y[_OMEGA], y[_P], u, K, Kr, theta0)
        if new == mode:
            return mode, switches
        mode = new
        switches += 1
        _enter_mode(mode, y, theta0)
    raise RuntimeError("mode decision does not settle")


def _friction(mode, omega, p, K, Br, Kr, theta0):
    """Friction torque [N.m] in ``mode`` for velocity ``omega`` [rad/s] and ``p`` [rad]."""
    if mode == STICK:
        return K * p + Br * omega
    return mode * Kr * theta0


def _mode_system(mode, u, J, B, Br, K, Kr, theta0):
    """Right-hand side, its Jacobian and the terminal events of ``mode`` for constant torque u."""
    if mode == STICK:

        def rhs(t, y):
            w = y[_OMEGA]
            return [w, (u - (B + Br) * w - K * y[_P]) / J, w, (B + Br) * w * w, u * w]

        def jac(t, y):
            w = y[_OMEGA]
            m = np.zeros((5, 5))
            m[_THETA, _OMEGA] = 1.0
            m[_OMEGA, _OMEGA] = -(B + Br) / J
            m[_OMEGA, _P] = -K / J
            m[_P, _OMEGA] = 1.0
            m[_DISS, _OMEGA] = 2.0 * (B + Br) * w
            m[_WORK, _OMEGA] = u
            return m

        def hit_pos(t, y):
            return y[_P] - theta0

        def hit_neg(t, y):
            return y[_P] + theta0

        hit_pos.terminal, hit_pos.direction = True, 1.0
        hit_neg.terminal, hit_neg.direction = True, -1.0
        return rhs, jac, [(hit_pos, SLIP_POS), (hit_neg, SLIP_NEG)]

    f_slip = mode * Kr * theta0

    def rhs(t, y):
        w = y[_OMEGA]
        return [w, (u - B * w - f_slip) / J, 0.0, B * w * w + Kr * theta0 * abs(w), u * w]

    def jac(t, y):
        w = y[_OMEGA]
        m = np.zeros((5, 5))
        m[_THETA, _OMEGA] = 1.0
        m[_OMEGA, _OMEGA] = -B / J
        m[_DISS, _OMEGA] = 2.0 * B * w + Kr * theta0 * np.sign(w)
        m[_WORK, _OMEGA] = u
        return m

    def stop(t, y):
        return y[_OMEGA]

    # slip+ ends when omega goes negative, slip- when it goes positive.
    stop.terminal, stop.direction = True, -float(mode)
    return rhs, jac, [(stop, STICK)]


def simulate(params, torque, h, rtol=1e-11, atol_scale=1e-13, theta_start=0.0, omega_start=0.0, p_start=0.0):
    """Simulate the hybrid plant for a zero-order-hold torque sequence.

    Parameters
    ----------
    params : dict
        ``J`` [kg.m^2] (> 0), ``B`` [N.m.s/rad], ``Br`` [N.m.s/rad], ``Kr`` [N.m/rad],
        ``theta0`` [rad] (> 0), ``A`` [-]; ``lead`` [m/rad] is accepted and ignored.
    torque : array_like, shape (n,)
        Input torque ``u[k]`` [N.m], held constant over ``[k*h, (k+1)*h]``.
    h : float
        Hold interval / sample step [s].
    rtol : float
        Relative tolerance of Radau.
    atol_scale : float
        Absolute tolerances are ``atol_scale`` times a per-state scale:
        ``theta0`` for theta and p [rad], ``1e3/s * theta0`` for omega [rad/s] (one theta0 per
        millisecond), ``K*theta0**2`` for the two energies [J].  All scales follow ``theta0``,
        which can be as small as 1e-7 rad, so the tolerances stay meaningful for p ~ theta0.
    theta_start, omega_start, p_start : float
        Initial angle [rad], velocity [rad/s] and reset-integrator state [rad], ``|p_start| <=
        theta0``; the start is in stick, subject to the boundary mode decision when ``|p_start| =
        theta0``.

    Returns
    -------
    dict of numpy.ndarray, each of length ``n + 1`` (samples at ``t = k*h``, k = 0..n):
        ``time`` [s], ``theta`` [rad], ``omega`` [rad/s], ``p`` [rad], ``friction_torque`` [N.m],
        ``sticking`` (1.0 stick, 0.0 slip), ``dissipated`` [J] (integral of ``B*omega**2`` plus
        ``Br*omega**2`` in stick or ``Kr*theta0*|omega|`` in slip), ``work`` [J] (integral of
        ``u*omega``), ``switches`` (int, cumulative number of mode switches).

        ``friction_torque``, ``sticking`` and ``switches`` at sample k refer to the mode in effect
        just after ``t = k*h``, i.e. after the boundary mode decision with the torque of the
        following interval ``u[k]`` (the last torque for the final sample).

    Raises
    ------
    RuntimeError
        If the integrator fails or more than ``MAX_SWITCHES_PER_INTERVAL`` switches occur in one
        interval.
    """
    J, B, Br, Kr = (float(params[k]) for k in ("J", "B", "Br", "Kr"))
    theta0, A = float(params["theta0"]), float(params["A"])
    K = Kr * (1.0 + A)
    u_seq = np.asarray(torque, dtype=float)
    n = u_seq.size
    if n == 0:
        raise ValueError("torque sequence is empty")
    atol = atol_scale * np.array([theta0, 1e3 * theta0, theta0, K * theta0**2, K * theta0**2])

    out = {key: np.zeros(n + 1) for key in
           ("time", "theta", "omega", "p", "friction_torque", "sticking", "dissipated", "work")}
    out["switches"] = np.zeros(n + 1, dtype=int)

    y = np.array([theta_start, omega_start, p_start, 0.0, 0.0])
    mode = STICK
    switches = 0

    def record(k, u_next):
        nonlocal mode, switches
        mode, extra = _settle_mode(mode, y, u_next, K, Kr, theta0)
        switches += extra
        out["time"][k] = k * h
        out["theta"][k], out["omega"][k], out["p"][k] = y[_THETA], y[_OMEGA], y[_P]
        out["friction_torque"][k] = _friction(mode, y[_OMEGA], y[_P], K, Br, Kr, theta0)
        out["sticking"][k] = 1.0 if mode == STICK else 0.0
        out["dissipated"][k], out["work"][k] = y[_DISS], y[_WORK]
        out["switches"][k] = switches

    for k, u in enumerate(u_seq):
        record(k, u)
        t, t_end = k * h, (k + 1) * h
        interval_switches = 0
        while True:
            rhs, jac, events = _mode_system(mode, u, J, B, Br, K, Kr, theta0)
            sol = solve_ivp(rhs, (t, t_end), y, method="Radau", rtol=rtol, atol=atol, jac=jac,
                            events=[ev for ev, _ in events])
            if sol.status == -1:
                raise RuntimeError(f"Radau failed in interval {k}: {sol.message}")
            y = sol.y[:, -1].copy()
            if sol.status == 0:
                break
            # Terminal event: switch to its target mode, make the state exact on the boundary,
            # then let the boundary decision chain further switches if the state requires them.
            fired = next(i for i, te in enumerate(sol.t_events) if te.size)
            t = sol.t[-1]
            mode = events[fired][1]
            if mode == STICK:
                y[_OMEGA] = 0.0
            else:
                # p crosses +/-theta0 outward here, so p' = omega is outward or zero (Eq. 1); an
                # inward value is the integrator's rounding of a turn on the boundary (a start there
                # with a tiny inward velocity), and keeping it would chatter between the modes.
                y[_OMEGA] = mode * max(mode * y[_OMEGA], 0.0)
            _enter_mode(mode, y, theta0)
            mode, extra = _settle_mode(mode, y, u, K, Kr, theta0)
            interval_switches += 1 + extra
            switches += 1 + extra
            if interval_switches > MAX_SWITCHES_PER_INTERVAL:
                raise RuntimeError(f"more than {MAX_SWITCHES_PER_INTERVAL} switches in interval {k}")
            if t >= t_end:
                break
    record(n, u_seq[-1])
    return out
