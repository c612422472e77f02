/* model/control.py and model/trajectories.py in C: the control law of Eq. 6-10 and the reference moves. */
#include <math.h>
#include <stdio.h>

#include "core.h"

static const double PI = 3.141592653589793;   /* math.pi */

double bs_controller_torque(const bs_controller_params *P, const bs_controller_state *s, bs_reference ref,
                            double theta) {
    double e = ref.theta - theta;
    return P->Kc * e + s->integral / P->tau + s->psi[0] * ref.theta + s->psi[1] * ref.dtheta +
           s->psi[2] * ref.ddtheta + s->psi[3] * P->v_c;
}

void bs_controller_advance(const bs_controller_params *P, bs_controller_state *s, bs_reference ref_end,
                           double theta_held, double h) {
    double e = ref_end.theta - theta_held;
    if (P->mode == BS_PI_AFF) {
        double he = h * e;
        s->psi[0] = s->psi[0] + P->gamma[0] * ref_end.theta * he;
        s->psi[1] = s->psi[1] + P->gamma[1] * ref_end.dtheta * he;
        s->psi[2] = s->psi[2] + P->gamma[2] * ref_end.ddtheta * he;
        s->psi[3] = s->psi[3] + P->gamma[3] * P->v_c * he;
    }
    s->integral = s->integral + h * e;
}

/* PiecewiseAcceleration: constant-acceleration pieces (duration, acceleration) from rest at 0. */
static void pieces(bs_profile *out, double t_start, int n, const double duration[], const double accel[]) {
    double t = t_start, x = 0.0, v = 0.0;
    out->n = n;
    for (int i = 0; i < n; ++i) {
        double d = duration[i], a = accel[i];
        out->starts[i] = t;
        out->x0[i] = x;
        out->v0[i] = v;
        out->accel[i] = a;
        double x_next = x + v * d + 0.5 * a * d * d, v_next = v + a * d;
        x = x_next;
        v = v_next;
        t = t + d;
    }
    out->t_start = t_start;
    out->t_end = t;
    out->x_end = x;
    out->v_end = v;
}

static int blended_checks(double amplitude, double rise_time, double blend, double t_start, char *why,
                          unsigned long n) {
    char r1[32], r2[32];
    if (bs_check_finite("amplitude", amplitude, why, n) || bs_check_positive("rise_time", rise_time, why, n) ||
        bs_check_positive("blend", blend, why, n) || bs_check_finite("t_start", t_start, why, n))
        return 1;
    if (!(blend < 0.5 * rise_time)) {
        snprintf(why, n, "blend = %s is out of range (must be < rise_time/2 = %s)", bs_repr(blend, r1),
                 bs_repr(0.5 * rise_time, r2));
        return 1;
    }
    return 0;
}

int bs_make_profile(bs_profile *out, int kind, double amplitude, double time_scale, double blend, double t_start,
                    char *why, unsigned long n) {
    out->kind = kind;
    out->amplitude = amplitude;
    out->t_start = t_start;
    out->n = 0;
    if (kind == BS_RISE_RETURN) {
        double T = time_scale, tb = blend;
        if (blended_checks(amplitude, T, tb, t_start, why, n)) return 1;
        double V = amplitude / (T - tb);
        double a = V / tb;
        double d[5] = {tb, T - 2 * tb, 2 * tb, T - 2 * tb, tb}, acc[5] = {a, 0.0, -a, 0.0, a};
        pieces(out, t_start, 5, d, acc);
        return 0;
    }
    if (kind == BS_RISE_HOLD_RETURN) {
        double T = time_scale, tb = blend;
        if (blended_checks(amplitude, T, tb, t_start, why, n) || bs_check_nonnegative("hold", BS_HOLD, why, n))
            return 1;
        double a = amplitude / (T - tb) / tb;
        double d[7] = {tb, T - 2 * tb, tb, BS_HOLD, tb, T - 2 * tb, tb};
        double acc[7] = {a, 0.0, -a, 0.0, -a, -0.0, -(-a)};
        pieces(out, t_start, 7, d, acc);
        return 0;
    }
    if (kind == BS_QUINTIC) {
        if (bs_check_finite("amplitude", amplitude, why, n) || bs_check_positive("move_time", time_scale, why, n) ||
            bs_check_finite("t_start", t_start, why, n))
            return 1;
        out->move_time = time_scale;
        return 0;
    }
    if (kind == BS_SINE) {
        double frequency = 1.0 / time_scale;
        if (bs_check_finite("amplitude", amplitude, why, n) || bs_check_positive("frequency", frequency, why, n) ||
            bs_check_finite("t_start", t_start, why, n))
            return 1;
        out->frequency = frequency;
        return 0;
    }
    snprintf(why, n, "trajectory %d is unknown", kind);
    return 1;
}

/* Python's min(max(x, 0.0), 1.0): the first argument unless the second is strictly beyond it. */
static double clamp01(double x) {
    double m = 0.0 > x ? 0.0 : x;
    return 1.0 < m ? 1.0 : m;
}

void bs_profile_evaluate(const bs_profile *P, double t, double *x, double *v, double *a) {
    if (P->kind == BS_QUINTIC) {
        double T = P->move_time, s = clamp01((t - P->t_start) / T), A = P->amplitude;
        *x = A * pow(s, 3.0) * (10.0 - 15.0 * s + 6.0 * s * s);
        *v = A * 30.0 * s * s * pow(1.0 - s, 2.0) / T;
        *a = A * 60.0 * s * (1.0 - s) * (1.0 - 2.0 * s) / T / T;
        return;
    }
    if (P->kind == BS_SINE) {
        if (t < P->t_start) {
            *x = *v = *a = 0.0;
            return;
        }
        double w = 2.0 * PI * P->frequency, phase = w * (t - P->t_start), A = P->amplitude;
        *x = A * sin(phase);
        *v = A * w * cos(phase);
        *a = -A * w * w * sin(phase);
        return;
    }
    if (t <= P->t_start) {
        *x = *v = *a = 0.0;
        return;
    }
    if (t >= P->t_end) {
        *x = P->x_end + P->v_end * (t - P->t_end);
        *v = P->v_end;
        *a = 0.0;
        return;
    }
    int i = 0;   /* bisect_right(starts, t) - 1: the last piece starting at or before t */
    while (i + 1 < P->n && P->starts[i + 1] <= t) ++i;
    double dt = t - P->starts[i];
    *x = P->x0[i] + P->v0[i] * dt + 0.5 * P->accel[i] * dt * dt;
    *v = P->v0[i] + P->accel[i] * dt;
    *a = P->accel[i];
}
