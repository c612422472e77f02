/* model/plant.py in C: the plant of Eq. 1-4 stepped exactly, every stick/slip switch located. */
#include <math.h>
#include <stdint.h>
#include <string.h>

#include "core.h"

#define ARITHMETIC_ITERATIONS 40   /* of bracketed_root before it may bisect the floats */

void bs_plant_init(bs_plant *plant, const bs_plant_params *P) {
    plant->params = *P;
    plant->K = P->Kr * (1.0 + P->A);
    plant->breakaway_torque = plant->K * P->theta0;
    plant->coulomb_torque = P->Kr * P->theta0;
    bs_linear_init(&plant->stick, P->J, P->B + P->Br, plant->K);
    bs_linear_init(&plant->slip, P->J, P->B, 0.0);
    plant->cache_h = NAN;
}

double bs_plant_friction_torque(const bs_plant *plant, const bs_plant_state *state) {
    if (state->mode == BS_STICK) return plant->K * state->p + plant->params.Br * state->omega;
    return state->mode * plant->coulomb_torque;
}

static bs_plant_state make_state(double theta, double omega, double p, int mode) {
    bs_plant_state s = {theta, omega, p, mode};
    return s;
}

bs_plant_state bs_plant_settle(const bs_plant *plant, bs_plant_state state, double torque) {
    double theta0 = plant->params.theta0;
    if (state.mode == BS_STICK) {
        if (-theta0 < state.p && state.p < theta0) return state;
        for (int k = 0; k < 2; ++k) {
            double sign = k == 0 ? 1.0 : -1.0;
            int slip_mode = k == 0 ? BS_SLIP_POS : BS_SLIP_NEG;
            if (sign * state.p >= theta0) {
                double outward = sign * state.omega;
                if (outward > 0.0 || (outward == 0.0 && sign * torque > plant->breakaway_torque))
                    return make_state(state.theta, state.omega, sign * theta0, slip_mode);
                return make_state(state.theta, state.omega, sign * theta0, state.mode);
            }
        }
        return state;
    }
    double outward = state.mode * state.omega;
    if (outward < 0.0 || (outward == 0.0 && state.mode * torque < plant->coulomb_torque))
        return make_state(state.theta, state.omega, state.mode * theta0, BS_STICK);
    return state;
}

static void responses(bs_plant *plant, double h) {
    if (h != plant->cache_h) {
        plant->cache_stick = bs_linear_response(&plant->stick, h);
        plant->cache_slip = bs_linear_response(&plant->slip, h);
        plant->cache_h = h;
    }
}

/* The end state if provably no switch happens within h (1), else 0. */
static int step_without_event(bs_plant *plant, const bs_plant_state *state, double torque, double h,
                              bs_plant_state *out) {
    double theta = state->theta, omega = state->omega, p = state->p;
    int mode = state->mode;
    responses(plant, h);
    const bs_response *rk = &plant->cache_stick, *rs = &plant->cache_slip;
    if (mode == BS_STICK) {
        if (plant->stick.disc <= 0.0) return 0;
        double p1 = rk->xx * p + rk->xv * omega + rk->xf * torque;
        double w1 = rk->vx * p + rk->vv * omega + rk->vf * torque;
        if (fabs(p1) >= plant->params.theta0 || omega * w1 < 0.0) return 0;
        *out = make_state(theta + (p1 - p), w1, p1, mode);
        return 1;
    }
    double f = torque - mode * plant->coulomb_torque;
    double w1 = rs->vv * omega + rs->vf * f;
    if (mode * w1 <= 0.0) return 0;
    *out = make_state(theta + rs->xv * omega + rs->xf * f, w1, p, mode);
    return 1;
}

/* How far p(t) is past bound (> 0 outside), in coordinates centred on the bound. */
static double beyond(const bs_linear_mode *lin, double x0, double v0, double f, double bound, double t) {
    bs_response r = bs_linear_response(lin, t);
    double d = r.xx * (x0 - bound) + r.xv * v0 + r.xf * (f - lin->k * bound);
    return bound > 0.0 ? d : -d;
}

static double velocity(const bs_linear_mode *lin, double x0, double v0, double f, double t) {
    bs_response r = bs_linear_response(lin, t);
    return r.vx * x0 + r.vv * v0 + r.vf * f;
}

static double float_midpoint(double ta, double tb) {
    uint64_t a, b, m;
    double out;
    memcpy(&a, &ta, sizeof a);
    memcpy(&b, &tb, sizeof b);
    m = a / 2 + b / 2 + (a & b & 1u);   /* (a + b) // 2 without overflow */
    memcpy(&out, &m, sizeof out);
    return out;
}

/* Root of beyond(.., bound, t) in [ta, tb] (model.plant._bracketed_root with g = beyond and
 * dg = velocity with the sign of the bound). */
static double bracketed_root(const bs_linear_mode *lin, double x0, double v0, double f, double bound, double ta,
                             double tb) {
    double ga = beyond(lin, x0, v0, f, bound, ta);
    double t = tb;
    for (int i = 0; i < 200; ++i) {
        double gt = beyond(lin, x0, v0, f, bound, t);
        if (gt == 0.0) return t;
        if ((gt > 0.0) == (ga > 0.0)) {
            ta = t;
            ga = gt;
        } else {
            tb = t;
        }
        if (tb - ta <= 4.0 * bs_ulp(tb)) return tb;
        if (i >= ARITHMETIC_ITERATIONS && tb > 2.0 * ta) {
            t = float_midpoint(ta, tb);
            continue;
        }
        double slope = copysign(velocity(lin, x0, v0, f, t), bound);
        double t_new = slope != 0.0 ? t - gt / slope : NAN;
        t = (ta < t_new && t_new < tb) ? t_new : 0.5 * (ta + tb);
    }
    return tb;
}

/* Time of the first switch in (0, h] (1 and *t_event), or none (0). */
static int first_event(const bs_plant *plant, const bs_plant_state *state, const bs_linear_mode *lin, double x0,
                       double v0, double f, double h, double *t_event) {
    double zeros[BS_MAX_ZEROS];
    if (state->mode != BS_STICK) {
        int n = bs_linear_velocity_zeros(lin, x0, v0, f, h, zeros);
        if (n > 0) {
            *t_event = zeros[0];
            return 1;
        }
        bs_response r = bs_linear_response(lin, h);
        double v1 = r.vv * v0 + r.vf * f;
        if (state->mode * v1 < 0.0) {
            *t_event = h;
            return 1;
        }
        return 0;
    }
    double theta0 = plant->params.theta0;
    double edges[BS_MAX_ZEROS + 2];
    int nz, ne;
    if (h <= 2.0 * lin->period) {
        nz = bs_linear_velocity_zeros(lin, x0, v0, f, h, zeros);
        edges[0] = 0.0;
        for (int i = 0; i < nz; ++i) edges[i + 1] = zeros[i];
        edges[nz + 1] = h;
        ne = nz + 2;
    } else {
        nz = bs_linear_velocity_zeros(lin, x0, v0, f, 2.0 * lin->period, zeros);
        edges[0] = 0.0;
        for (int i = 0; i < nz; ++i) edges[i + 1] = zeros[i];
        ne = nz + 1;
    }
    double touch = 4.0 * bs_ulp(theta0);
    for (int i = 0; i + 1 < ne; ++i) {
        double ta = edges[i], tb = edges[i + 1];
        for (int k = 0; k < 2; ++k) {
            double bound = k == 0 ? theta0 : -theta0;
            double da = beyond(lin, x0, v0, f, bound, ta), db = beyond(lin, x0, v0, f, bound, tb);
            if (da < 0.0 && 0.0 <= db) {
                if (i < nz && db <= touch) continue;
                *t_event = bracketed_root(lin, x0, v0, f, bound, ta, tb);
                return 1;
            }
            if (0.0 <= da && da <= touch && touch < db && f * copysign(1.0, bound) > plant->breakaway_torque) {
                *t_event = ta;
                return 1;
            }
        }
    }
    return 0;
}

/* Advance in the current mode to the first switch within h (returns 1, *t_event) or to h (0). */
static int advance_to_event(const bs_plant *plant, bs_plant_state *state, double torque, double h,
                            double *t_event) {
    const bs_linear_mode *lin;
    double x0, f;
    if (state->mode == BS_STICK) {
        lin = &plant->stick;
        x0 = state->p;
        f = torque;
    } else {
        lin = &plant->slip;
        x0 = state->theta;
        f = torque - state->mode * plant->coulomb_torque;
    }
    double v0 = state->omega;
    int event = first_event(plant, state, lin, x0, v0, f, h, t_event);
    double t = event ? *t_event : h;
    bs_response r = bs_linear_response(lin, t);
    double x1 = r.xx * x0 + r.xv * v0 + r.xf * f;
    double v1 = r.vx * x0 + r.vv * v0 + r.vf * f;
    double theta0 = plant->params.theta0;
    bs_plant_state next;
    if (state->mode == BS_STICK) {
        double p1 = x1;
        if (event) {
            p1 = copysign(theta0, x1);
            if (v1 * p1 < 0.0) v1 = 0.0;
        } else if (fabs(x1) >= theta0) {
            p1 = copysign(theta0, x1);
            if (v1 * p1 > 0.0) v1 = 0.0;
        }
        next = make_state(state->theta + (p1 - x0), v1, p1, state->mode);
    } else {
        if (event) v1 = 0.0;
        next = make_state(x1, v1, state->p, state->mode);
    }
    *state = event ? bs_plant_settle(plant, next, torque) : next;
    return event;
}

bs_step_result bs_plant_advance(bs_plant *plant, bs_plant_state *state, double torque, double h) {
    bs_plant_state s = *state;
    double theta0 = plant->params.theta0;
    if (s.mode != BS_STICK || !(-theta0 < s.p && s.p < theta0)) s = bs_plant_settle(plant, s, torque);
    bs_plant_state fast;
    if (step_without_event(plant, &s, torque, h, &fast)) {
        *state = fast;
        return BS_STEP_DONE;
    }
    double remaining = h;
    for (int k = 0; k < BS_MAX_EVENTS_PER_STEP; ++k) {
        double t_event;
        if (!advance_to_event(plant, &s, torque, remaining, &t_event)) break;
        remaining -= t_event;
        if (remaining <= 0.0) break;
        if (k == BS_MAX_EVENTS_PER_STEP - 1) return BS_STEP_TOO_MANY_EVENTS;
    }
    *state = s;
    return BS_STEP_DONE;
}
