"""Independent monolithic reference of the closed loop (plant + controller in continuous time).

This module deliberately imports nothing from the project packages (``model``, ``fmu_build``,
``cosim``): it re-implements the hybrid plant, the rise-and-return trajectory and the control law
from their equations, and integrates them together in ONE ``scipy.integrate.solve_ivp`` (Radau)
integration, so that the fixed-step co-simulation (zero-order hold between the FMUs) can be checked
to converge to it as the communication step goes to zero.

Plant (SI units: rad, rad/s, N.m, kg.m^2, N.m.s/rad, N.m/rad)::

    K = Kr * (1 + A)
    stick : p' = omega,   F = K*p + Br*omega,          valid while |p| <= theta0
    slip+ : p  = +theta0 (p' = 0), F = +Kr*theta0
    slip- : p  = -theta0 (p' = 0), F = -Kr*theta0
    all   : theta' = omega,   J*omega' = u - B*omega - F

Mode (Eq. 1-3 read directly, a function of the state and the current torque, no memory): Eq. 1's
reset integrator holds, ``p' = 0``, while ``(omega > 0 and p >= +theta0)`` or ``(omega < 0 and
p <= -theta0)``; that is slip, with the friction of Eq. 3 (``sgn(p)*Kr*theta0``); otherwise ``p' =
omega`` and the friction is Eq. 2's ``K*p + Br*omega`` (stick).  On the boundary at rest (``|p| =
theta0``, ``omega == 0``) Eq. 1 gives ``p' = omega = 0`` and Eq. 2's friction ``sgn(p)*K*theta0``;
the state moves outward at once (``omega' > 0`` outward, so the integrator holds from the next
instant: slip) exactly when the torque exceeds it, ``sgn(p)*u > K*theta0``, and stays in stick
otherwise (see :func:`friction_mode`).  The integration locates the instants at which the mode can
change: ``p`` reaching ``+-theta0`` outward in stick, ``omega`` crossing zero in slip (set to exactly
0 there); the mode after each of them, at the start and at every trajectory breakpoint is
:func:`friction_mode` of the state, and ``switches`` counts the changes of mode.

Controller (continuous time, Eq. 6-10 as written; its initial feedforward from Eq. 14 by
:func:`eq14_micro`, its adaptation gains by :func:`adaptation_gains`)::

    theta_d = x_d / lead,  e = theta_d - theta
    u   = Kc*e + I/tau + psi . phi          (psi . phi omitted in mode 'pi')
    phi = [theta_d, theta_d', theta_d'', v_c]
    I'  = e
    psi' = Gamma * phi * e                  (mode 'aff'; Gamma = diag(gamma)); psi' = 0 in 'ff'

State vector: ``[theta, omega, p, I, psi0, psi1, psi2, psi3]``.

Trajectory (rise and return, start at t = 0): constant-acceleration pieces
``(tb, a), (T - 2 tb, 0), (2 tb, -a), (T - 2 tb, 0), (tb, a)`` with ``V = amplitude/(T - tb)``,
``a = V/tb``; rest at 0 before 0 and hold at 0 after 2T.  ``theta_d''`` jumps at the breakpoints
0, tb, T - tb, T + tb, 2T - tb, 2T, so the integration is split there and Radau never steps over a
discontinuity of the right-hand side.  The system is linear in the state within a mode and a
piece, so the analytic Jacobian is exact.
"""

import numpy as np
from scipy.integrate import solve_ivp

STICK, SLIP_POS, SLIP_NEG = 0, 1, -1
MODES = ("pi", "ff", "aff")
MAX_SWITCHES_PER_SEGMENT = 10_000

_TH, _OM, _P, _I = range(4)
_PSI = slice(4, 8)
_N = 8


def eq14_micro(params):
    """``psi`` of Eq. 14 from the micro-mode model (Eq. 4: ``J*theta'' + (B + Br)*theta' + Kr*(1+A)*theta``):
    ``(w0, w1, w2, w3) = (c, b, a, 0) = (Kr*(1+A) [N.m/rad], B + Br [N.m.s/rad], J [kg.m2], 0 [N.m])``
    (``w3 = -d/v_c`` with the disturbance ``d`` unknown to the design, taken as 0)."""
    J, B, Br, Kr, A = (float(params[k]) for k in ("J", "B", "Br", "Kr", "A"))
    return Kr * (1.0 + A), B + Br, J, 0.0


def adaptation_gains(params, amplitude, rate):
    """diag(Gamma) of Eq. 10 by the rule documented for ``ballscrew_cosim.model.system.adaptation_gains``,
    re-derived here: with ``psi_i' = gamma_i*phi_i*e``, ``w_i`` moves by ``rate`` [1/s] times its design
    value ``W_i`` per second when the error is ``e_ref`` = 1 % of the amplitude (in rad,
    ``theta_A = amplitude/lead``) and ``phi_i`` has its typical size for the move:
    ``gamma_i = rate*W_i/(phi_i*e_ref)`` with ``W = (Kr*(1+A), B + Br, J, Kr*(1+A)*theta0)`` (the
    Eq. 14 values and, for ``w3``, the breakaway torque) and ``phi = (theta_A, theta_A/(1 s),
    theta_A/(1 s)^2, v_c = 1)``."""
    w0, w1, w2, _ = eq14_micro(params)
    theta_a = abs(float(amplitude)) / float(params["lead"])
    e_ref = 0.01 * theta_a
    scales = (w0, w1, w2, w0 * float(params["theta0"]))
    phis = (theta_a, theta_a, theta_a, 1.0)
    return tuple(float(rate) * w / (phi * e_ref) for w, phi in zip(scales, phis, strict=True))


def friction_mode(p, omega, u, K, theta0):
    """The mode of Eq. 1-3 at ``(p [rad], omega [rad/s])`` under the torque ``u`` [N.m] (``K = Kr*(1+A)``):
    slip(+-) where the reset integrator holds (``+-omega > 0`` with ``+-p >= theta0``, or at rest on the
    bound with Eq. 2's friction ``K*theta0`` exceeded, ``+-u > K*theta0``), stick otherwise."""
    for sign in (1.0, -1.0):
        if sign * p >= theta0:
            outward = sign * omega
            if outward > 0.0 or (outward == 0.0 and sign * u > K * theta0):
                return SLIP_POS if sign > 0.0 else SLIP_NEG
            return STICK
    return STICK


class RiseAndReturnReference:
    """The rise-and-return move, re-implemented: ``evaluate(t, piece)`` -> (x, v, a) [m, m/s, m/s2].

    Pieces are numbered 0..4 over ``[0, 2T]``; piece 5 is the hold after ``2T`` (x = v = a = 0)
    and piece -1 the rest before 0.
    """

    def __init__(self, amplitude, rise_time, blend):
        T, tb = float(rise_time), float(blend)
        if not 0.0 < tb < 0.5 * T:
            raise ValueError("need 0 < blend < rise_time/2")
        V = amplitude / (T - tb)
        a = V / tb
        durations = [tb, T - 2.0 * tb, 2.0 * tb, T - 2.0 * tb, tb]
        self.accels = [a, 0.0, -a, 0.0, a]
        self.starts, self.initial = [], []
        t, x, v = 0.0, 0.0, 0.0
        for d, acc in zip(durations, self.accels, strict=True):
            self.starts.append(t)
            self.initial.append((x, v))
            x, v, t = x + v * d + 0.5 * acc * d * d, v + acc * d, t + d
        self.end = t
        self.breakpoints = self.starts + [self.end]  # 0, tb, T-tb, T+tb, 2T-tb, 2T
        self.V, self.a = V, a

    def evaluate(self, t, piece):
        """Position, velocity, acceleration at ``t`` (scalar or array) using piece ``piece``."""
        if piece < 0 or piece >= 5:
            z = np.zeros_like(np.asarray(t, dtype=float))
            return z, z, z
        x0, v0 = self.initial[piece]
        acc = self.accels[piece]
        dt = np.asarray(t, dtype=float) - self.starts[piece]
        return x0 + v0 * dt + 0.5 * acc * dt * dt, v0 + acc * dt, acc + 0.0 * dt

    def segments(self, t_stop):
        """``[(t_a, t_b, piece)]`` covering ``[0, t_stop]`` split at the breakpoints."""
        out = []
        for i in range(5):
            ta, tb = self.breakpoints[i], self.breakpoints[i + 1]
            if ta >= t_stop:
                break
            out.append((ta, min(tb, t_stop), i))
        if t_stop > self.end:
            out.append((self.end, t_stop, 5))
        return out


def simulate_closed_loop(params, mode, Kc, tau, gamma, v_c, psi0, amplitude, rise_time, blend,
                         t_eval, rtol=1e-10, atol_scale=None):
    """Integrate the closed loop from rest (theta = omega = p = I = 0, psi = psi0, stick) at t = 0.

    Parameters
    ----------
    params : dict with ``J, B, Br, Kr, theta0, A, lead`` (SI units).
    mode : ``'pi'``, ``'ff'`` or ``'aff'``.
    Kc [N.m/rad], tau [rad.s/(N.m)], gamma (4 adaptation gains), v_c [1], psi0 (4 initial w's; zeroed
        in mode 'pi').
    amplitude [m], rise_time [s], blend [s]: the rise-and-return trajectory.
    t_eval : sample times [s], all >= 0, any order (duplicates allowed).
    rtol : Radau relative tolerance (<= 1e-10 for reference use).
    atol_scale : absolute tolerances are ``atol_scale`` times a per-state scale built from
        ``theta_s = min(theta0, |amplitude|/lead)``: theta_s for theta and p, theta_s/rise_time for
        omega, theta_s*rise_time for I, ``max(|psi0_i|, Kc*theta_s/max|phi_i|)`` for psi_i.
        Default: ``rtol`` (so tightening rtol tightens atol too).

    Returns
    -------
    dict of arrays over ``t_eval``: ``time``, ``theta``, ``omega``, ``p``, ``I``, ``psi`` (n, 4),
    ``theta_d``, ``x_ref`` [m], ``error`` (theta_d - theta) [rad], ``nut_error`` (lead*error) [m],
    ``torque`` [N.m], ``sticking`` (1.0 / 0.0), ``switches`` (cumulative count at each sample), and
    scalars ``total_switches``, ``nfev``, ``n_steps``.  At a breakpoint or an event time the sample
    takes the values just after it (new piece, new mode).
    """
    if mode not in MODES:
        raise ValueError(f"mode {mode!r} not in {MODES}")
    J, B, Br, Kr = (float(params[k]) for k in ("J", "B", "Br", "Kr"))
    theta0, A, lead = float(params["theta0"]), float(params["A"]), float(params["lead"])
    K = Kr * (1.0 + A)
    Kc, tau, v_c = float(Kc), float(tau), float(v_c)
    gamma = np.asarray(gamma, dtype=float) if mode == "aff" else np.zeros(4)
    psi_start = np.zeros(4) if mode == "pi" else np.asarray(psi0, dtype=float)
    use_ff = mode != "pi"
    traj = RiseAndReturnReference(amplitude, rise_time, blend)

    t_eval = np.asarray(t_eval, dtype=float)
    if t_eval.size == 0 or np.min(t_eval) < 0.0:
        raise ValueError("t_eval must be non-empty and >= 0")
    t_stop = float(np.max(t_eval))

    if atol_scale is None:
        atol_scale = rtol
    theta_s = min(theta0, abs(amplitude) / lead)
    phi_max = np.array([abs(amplitude) / lead, abs(traj.V) / lead, abs(traj.a) / lead, max(v_c, 1e-300)])
    psi_scale = np.maximum(np.abs(psi_start), Kc * theta_s / phi_max)
    atol = atol_scale * np.concatenate([[theta_s, theta_s / rise_time, theta_s, theta_s * rise_time],
                                        psi_scale])

    def reference(t, piece):
        x, v, a = traj.evaluate(t, piece)
        return x / lead, v / lead, a / lead

    def torque(t, y, piece):
        """u for state ``y`` (shape (8,) or (8, n)) at ``t`` in ``piece``."""
        thd, dthd, ddthd = reference(t, piece)
        u = Kc * (thd - y[_TH]) + y[_I] / tau
        if use_ff:
            u = u + y[4] * thd + y[5] * dthd + y[6] * ddthd + y[7] * v_c
        return u

    def friction(y, m):
        if m == STICK:
            return K * y[_P] + Br * y[_OM]
        return m * Kr * theta0

    def system(m, piece):
        damping = B + (Br if m == STICK else 0.0)

        def rhs(t, y):
            thd, dthd, ddthd = reference(t, piece)
            e = thd - y[_TH]
            u = Kc * e + y[_I] / tau
            phi = np.array([thd, dthd, ddthd, v_c])
            if use_ff:
                u += float(np.dot(y[_PSI], phi))
            dy = np.empty(_N)
            w = y[_OM]
            dy[_TH] = w
            dy[_OM] = (u - B * w - friction(y, m)) / J
            dy[_P] = w if m == STICK else 0.0
            dy[_I] = e
            dy[_PSI] = gamma * phi * e
            return dy

        def jac(t, y):
            thd, dthd, ddthd = reference(t, piece)
            phi = np.array([thd, dthd, ddthd, v_c])
            jm = np.zeros((_N, _N))
            jm[_TH, _OM] = 1.0
            jm[_OM, _TH] = -Kc / J
            jm[_OM, _OM] = -damping / J
            jm[_OM, _I] = 1.0 / (tau * J)
            if use_ff:
                jm[_OM, _PSI] = phi / J
            if m == STICK:
                jm[_OM, _P] = -K / J
                jm[_P, _OM] = 1.0
            jm[_I, _TH] = -1.0
            jm[_PSI, _TH] = -gamma * phi
            return jm

        if m == STICK:
            def hit_pos(t, y):
                return y[_P] - theta0

            def hit_neg(t, y):
                return y[_P] + theta0

            hit_pos.terminal, hit_pos.direction = True, 1.0
            hit_neg.terminal, hit_neg.direction = True, -1.0
            return rhs, jac, [(hit_pos, SLIP_POS), (hit_neg, SLIP_NEG)]

        def stop(t, y):
            return y[_OM]

        stop.terminal, stop.direction = True, -float(m)
        return rhs, jac, [(stop, STICK)]

    def enter(m, t, y, piece):
        """The mode of the state ``y`` at ``t`` (:func:`friction_mode`), ``p`` clamped to the bound in slip;
        returns (mode, 1 if it differs from ``m`` else 0)."""
        new = friction_mode(y[_P], y[_OM], float(torque(t, y, piece)), K, theta0)
        if new != STICK:
            y[_P] = new * theta0
        return new, int(new != m)

    y = np.zeros(_N)
    y[_PSI] = psi_start
    m = STICK
    switches = 0
    pieces = []  # (t_a, t_b, dense solution, mode, piece, cumulative switches)
    nfev = n_steps = 0
    for ta, tb, piece in traj.segments(t_stop):
        t = ta
        m, changed = enter(m, t, y, piece)
        switches += changed
        seg_switches = 0
        while True:
            rhs, jac, events = system(m, piece)
            sol = solve_ivp(rhs, (t, tb), y, method="Radau", rtol=rtol, atol=atol, jac=jac,
                            events=[ev for ev, _ in events], dense_output=True)
            if sol.status == -1:
                raise RuntimeError(f"Radau failed at t = {t}: {sol.message}")
            nfev += sol.nfev
            n_steps += sol.t.size - 1
            t_end = float(sol.t[-1])
            pieces.append((t, t_end, sol.sol, m, piece, switches))
            y = sol.y[:, -1].copy()
            if sol.status == 0:
                break
            fired = next(i for i, te in enumerate(sol.t_events) if te.size)
            if events[fired][1] == STICK:
                y[_OM] = 0.0  # the velocity zero located in slip
            else:
                y[_P] = events[fired][1] * theta0  # the bound located in stick (root to rtol)
            m, changed = enter(m, t_end, y, piece)
            switches += changed
            seg_switches += 1
            if seg_switches > MAX_SWITCHES_PER_SEGMENT:
                raise RuntimeError(f"more than {MAX_SWITCHES_PER_SEGMENT} switches in [{ta}, {tb}]")
            t = t_end
            if t >= tb:
                break

    n = t_eval.size
    Y = np.full((_N, n), np.nan)
    U = np.full(n, np.nan)
    stick = np.full(n, np.nan)
    sw = np.zeros(n, dtype=int)
    thd_out = np.full(n, np.nan)
    assigned = np.zeros(n, dtype=bool)
    for j, (ta, tb, dense, mj, piece, sw_before) in enumerate(pieces):
        last = j == len(pieces) - 1
        mask = ~assigned & (t_eval >= ta) & ((t_eval <= tb) if last else (t_eval < tb))
        if not np.any(mask):
            continue
        tt = t_eval[mask]
        yy = np.atleast_2d(dense(tt)).reshape(_N, -1)
        if mj != STICK:
            yy[_P] = mj * theta0  # held exactly in slip
        Y[:, mask] = yy
        U[mask] = torque(tt, yy, piece)
        stick[mask] = 1.0 if mj == STICK else 0.0
        sw[mask] = sw_before
        thd_out[mask] = reference(tt, piece)[0]
        assigned |= mask
    if not np.all(assigned):
        raise RuntimeError("some sample times were not covered by the integration")

    error = thd_out - Y[_TH]
    return {
        "time": t_eval.copy(), "theta": Y[_TH], "omega": Y[_OM], "p": Y[_P], "I": Y[_I],
        "psi": Y[_PSI].T.copy(), "theta_d": thd_out, "x_ref": lead * thd_out, "error": error,
        "nut_error": lead * error, "torque": U, "sticking": stick, "switches": sw,
        "total_switches": switches, "nfev": nfev, "n_steps": n_steps,
    }
