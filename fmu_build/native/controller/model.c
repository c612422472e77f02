/* The controller as FMU model (fmu_build/slaves/controller.py BallScrewControllerSlave): PI, PI+FF and
 * PI+AFF of Eq. 6-10 (core/control.c), the outputs computed when read from the state and the inputs. */
#include <math.h>
#include <stdio.h>
#include <string.h>

#include "framework.h"

static int one_of(const char *name, double value, int count, const char *choices, char *why, size_t n) {
    char r[32];
    if (value == floor(value) && value >= 0.0 && value < count) return 0;
    snprintf(why, n, "%s = %s is out of range (must be one of: %s)", name,
             fabs(value) < 1e15 ? (snprintf(r, sizeof r, "%.0f", value), r) : bs_repr(value, r), choices);
    return 1;
}

int model_check_parameter(int vr, double value, char *why, size_t n) {
    const char *name = VARIABLES[vr].name;
    switch (vr) {
        case VR_mode: return one_of(name, value, 3, "0 PI, 1 PI+FF, 2 PI+AFF", why, n);
        case VR_ff_coefficients: return one_of(name, value, 2, "0 micro, 1 macro", why, n);
        case VR_trajectory: return one_of(name, value, 4, "0 rise-return, 1 quintic, 2 sine, 3 rise-hold-return", why, n);
        case VR_Kc: case VR_gamma0: case VR_gamma1: case VR_gamma2: case VR_gamma3: case VR_v_c:
            return bs_check_nonnegative(name, value, why, n);
        case VR_tau: case VR_time_scale: case VR_blend: return bs_check_positive(name, value, why, n);
        case VR_w0_start: case VR_w1_start: case VR_w2_start: case VR_w3_start: case VR_amplitude: case VR_t_start:
            return bs_check_finite(name, value, why, n);
        case VR_J_model: case VR_B_model: case VR_Br_model: case VR_Kr_model: case VR_A_model: case VR_lead:
            return bs_check_plant_value(name, value, why, n);
        default: return 0;
    }
}

static bs_controller_params gains_of(const double *v) {
    bs_controller_params P = {(int)v[VR_mode], v[VR_Kc], v[VR_tau], {v[VR_gamma0], v[VR_gamma1], v[VR_gamma2],
                              v[VR_gamma3]}, v[VR_v_c]};
    return P;
}

static bs_reference reference_at(const bs_profile *profile, double lead, double t) {
    double x, v, a;
    bs_profile_evaluate(profile, t, &x, &v, &a);
    bs_reference ref = {x / lead, v / lead, a / lead};
    return ref;
}

void model_defaults(Instance *inst) {
    static const bs_controller_params gains = {BS_PI_AFF, 125.0, 0.05, {0.0, 0.0, 0.0, 0.0}, 1.0};
    char why[MESSAGE_SIZE];
    inst->derived.params = gains;
    bs_make_profile(&inst->derived.profile, BS_RISE_RETURN, 25e-9, 1.0, 0.02, 0.0, why, sizeof why);
    memset(&inst->derived.ref, 0, sizeof inst->derived.ref);
    memset(inst->d.state, 0, sizeof inst->d.state);
}

/* _built: the profile, the gains and psi0 (Eq. 14 of the design model, or w*_start) from checked values. */
int model_initialize(const Instance *inst, const double *v, double time, ModelDerived *derived,
                     double state[MODEL_STATE_SIZE], char *why, size_t n) {
    (void)inst;
    if (bs_make_profile(&derived->profile, (int)v[VR_trajectory], v[VR_amplitude], v[VR_time_scale], v[VR_blend],
                        v[VR_t_start], why, n))
        return 1;
    bs_plant_params model = {v[VR_J_model], v[VR_B_model], v[VR_Br_model], v[VR_Kr_model], 1e-7, v[VR_A_model],
                             v[VR_lead]};
    if (bs_check_plant_model(&model, why, n)) return 1;
    double psi0[4];
    if (v[VR_w_from_model] != 0.0) {
        if ((int)v[VR_ff_coefficients] == 0) {   /* micro, Eq. 4 */
            psi0[0] = model.Kr * (1.0 + model.A);
            psi0[1] = model.B + model.Br;
        } else {                                  /* macro, Eq. 5 */
            psi0[0] = model.Kr;
            psi0[1] = model.B;
        }
        psi0[2] = model.J;
        psi0[3] = 0.0;
    } else {
        for (int i = 0; i < 4; ++i) psi0[i] = v[VR_w0_start + i];
    }
    static const char *const starts[4] = {"w0 start", "w1 start", "w2 start", "w3 start"};
    for (int i = 0; i < 4; ++i)
        if (bs_check_finite(starts[i], psi0[i], why, n)) return 1;
    derived->params = gains_of(v);
    state[S_INTEGRAL] = 0.0;
    for (int i = 0; i < 4; ++i) state[S_W0 + i] = derived->params.mode == BS_PI ? 0.0 : psi0[i];
    derived->ref = reference_at(&derived->profile, v[VR_lead], time);
    return 0;
}

int model_tuned(const Instance *inst, const double *values, ModelDerived *derived, char *why, size_t n) {
    (void)why, (void)n;
    *derived = inst->derived;   /* the same state, new gains */
    derived->params = gains_of(values);
    return 0;
}

static bs_reference reference(const Instance *inst) {
    const double *v = inst->d.values;
    if (v[VR_external_reference] != 0.0) {
        bs_reference ref = {v[VR_theta_ref_in], v[VR_dtheta_ref_in], v[VR_ddtheta_ref_in]};
        return ref;
    }
    return inst->derived.ref;
}

static void state_of(const double *s, bs_controller_state *c) {
    c->integral = s[S_INTEGRAL];
    for (int i = 0; i < 4; ++i) c->psi[i] = s[S_W0 + i];
}

int model_step(Instance *inst, double t, double h, char *why, size_t n) {
    const double *v = inst->d.values;
    const bs_controller_params *P = &inst->derived.params;
    double end = t + h, theta = v[VR_theta];
    bs_reference ref_end = v[VR_external_reference] != 0.0 ? reference(inst)
                                                            : reference_at(&inst->derived.profile, v[VR_lead], end);
    bs_controller_state c;
    state_of(inst->d.state, &c);
    bs_controller_advance(P, &c, ref_end, theta, h);
    double u = bs_controller_torque(P, &c, ref_end, theta);
    double check = (c.integral - c.integral) + (u - u);
    for (int i = 0; i < 4; ++i) check += c.psi[i] - c.psi[i];
    if (check == 0.0) {
        inst->d.state[S_INTEGRAL] = c.integral;
        for (int i = 0; i < 4; ++i) inst->d.state[S_W0 + i] = c.psi[i];
        inst->derived.ref = ref_end;
        return 0;
    }
    char r[17][32];   /* one buffer per number of the message: the arguments are all evaluated first */
    snprintf(why, n, "step from t = %s with h = %s refused: the controller state or its torque is not finite "
             "(integral = %s, w = [%s, %s, %s, %s], torque = %s) for Kc = %s, tau = %s, gamma0 = %s, gamma1 = %s, "
             "gamma2 = %s, gamma3 = %s, v_c = %s, input theta = %s and reference %s rad; the state is unchanged",
             bs_repr(t, r[0]), bs_repr(h, r[1]), bs_repr(c.integral, r[2]), bs_repr(c.psi[0], r[3]),
             bs_repr(c.psi[1], r[4]), bs_repr(c.psi[2], r[5]), bs_repr(c.psi[3], r[6]), bs_repr(u, r[7]),
             bs_repr(P->Kc, r[8]), bs_repr(P->tau, r[9]), bs_repr(P->gamma[0], r[10]), bs_repr(P->gamma[1], r[11]),
             bs_repr(P->gamma[2], r[12]), bs_repr(P->gamma[3], r[13]), bs_repr(P->v_c, r[14]), bs_repr(theta, r[15]),
             bs_repr(ref_end.theta, r[16]));
    return 1;
}

double model_output(const Instance *inst, int vr) {
    const double *v = inst->d.values, *s = inst->d.state;
    bs_reference ref = reference(inst);
    bs_controller_state c;
    switch (vr) {
        case VR_torque:
            state_of(s, &c);
            return bs_controller_torque(&inst->derived.params, &c, ref, v[VR_theta]);
        case VR_theta_ref: return ref.theta;
        case VR_x_ref: return v[VR_lead] * ref.theta;
        case VR_error: return ref.theta - v[VR_theta];
        case VR_w0: case VR_w1: case VR_w2: case VR_w3: return s[S_W0 + (vr - VR_w0)];
        default: return 0.0;
    }
}

int model_check_state(const Instance *inst, const ModelData *d, int initialized, ModelDerived *derived, char *why,
                      size_t n) {
    static const char *const names[MODEL_STATE_SIZE] = {"integral", "w0", "w1", "w2", "w3"};
    for (int i = 0; i < MODEL_STATE_SIZE; ++i)
        if (bs_check_finite(names[i], d->state[i], why, n)) return 1;
    if (!initialized) return 0;
    double ignored[MODEL_STATE_SIZE];   /* the restored state is the blob's; the rest is built around it */
    return model_initialize(inst, d->values, d->time, derived, ignored, why, n);
}
