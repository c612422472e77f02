/* The ball-screw plant as FMU model (fmu_build/slaves/plant.py BallScrewPlantSlave): the outputs read
 * from the state, the parameter limits of model/params.py, the exact stepper of core/plant.c. */
#include <math.h>
#include <stdio.h>
#include <string.h>

#include "framework.h"

static bs_plant_params params_of(const double *v) {
    bs_plant_params P = {v[VR_J], v[VR_B], v[VR_Br], v[VR_Kr], v[VR_theta0], v[VR_A], v[VR_lead]};
    return P;
}

static int same_params(const bs_plant_params *a, const bs_plant_params *b) {
    return a->J == b->J && a->B == b->B && a->Br == b->Br && a->Kr == b->Kr && a->theta0 == b->theta0 &&
           a->A == b->A && a->lead == b->lead;
}

static bs_plant_state state_of(const double s[MODEL_STATE_SIZE]) {
    bs_plant_state state = {s[S_THETA], s[S_OMEGA], s[S_P], (int)s[S_MODE]};
    return state;
}

static void store_state(double s[MODEL_STATE_SIZE], const bs_plant_state *state) {
    s[S_THETA] = state->theta;
    s[S_OMEGA] = state->omega;
    s[S_P] = state->p;
    s[S_MODE] = state->mode;
}

void model_defaults(Instance *inst) {
    double start[NUMBER_OF_VARIABLES];
    for (int vr = 0; vr < NUMBER_OF_VARIABLES; ++vr) start[vr] = VARIABLES[vr].start;
    bs_plant_params P = params_of(start);   /* Table 1 as printed */
    bs_plant_init(&inst->derived.plant, &P);
    memset(inst->d.state, 0, sizeof inst->d.state);
}

int model_check_parameter(int vr, double value, char *why, size_t n) {
    switch (vr) {
        case VR_J: case VR_B: case VR_Br: case VR_Kr: case VR_theta0: case VR_A: case VR_lead:
            return bs_check_plant_value(VARIABLES[vr].name, value, why, n);
        case VR_theta_start: case VR_omega_start:
            return bs_check_finite(VARIABLES[vr].name, value, why, n);
        default:
            return 0;
    }
}

/* PlantParams(**values): each value is checked already (model_check_parameter), the combinations here. */
static int build(const Instance *inst, const double *values, ModelDerived *derived, char *why, size_t n) {
    bs_plant_params P = params_of(values);
    if (bs_check_plant_model(&P, why, n)) return 1;
    if (inst != NULL && same_params(&P, &inst->derived.plant.params)) *derived = inst->derived;
    else bs_plant_init(&derived->plant, &P);
    return 0;
}

int model_initialize(const Instance *inst, const double *values, double time, ModelDerived *derived,
                     double state[MODEL_STATE_SIZE], char *why, size_t n) {
    (void)time;
    if (build(NULL, values, derived, why, n)) return 1;
    (void)inst;
    bs_plant_state start = {values[VR_theta_start], values[VR_omega_start], 0.0, BS_STICK};
    start = bs_plant_settle(&derived->plant, start, values[VR_torque]);
    store_state(state, &start);
    return 0;
}

int model_tuned(const Instance *inst, const double *values, ModelDerived *derived, char *why, size_t n) {
    return build(inst, values, derived, why, n);   /* a smaller theta0 takes effect at the step: settle clamps p */
}

int model_step(Instance *inst, double t, double h, char *why, size_t n) {
    bs_plant *plant = &inst->derived.plant;
    bs_plant_state state = state_of(inst->d.state);
    double torque = inst->d.values[VR_torque];
    char r[15][32];   /* one buffer per number of the message: the arguments are all evaluated first */
    if (bs_plant_advance(plant, &state, torque, h) != BS_STEP_DONE) {
        snprintf(why, n, "more than %d stick/slip switches in one step of %s s", BS_MAX_EVENTS_PER_STEP,
                 bs_repr(h, r[0]));
        return 2;
    }
    if ((state.theta - state.theta) + (state.omega - state.omega) + (state.p - state.p) == 0.0) {
        store_state(inst->d.state, &state);
        return 0;
    }
    const bs_plant_params *P = &plant->params;
    snprintf(why, n, "step from t = %s with h = %s and torque = %s refused: the result is not finite (theta = %s, "
             "omega = %s, p = %s) for the parameters J = %s, B = %s, Br = %s, Kr = %s, A = %s, theta0 = %s (rates "
             "B/J = %s, (B+Br)/J = %s, Kr*(1+A)/J = %s); the state is unchanged", bs_repr(t, r[0]),
             bs_repr(h, r[1]), bs_repr(torque, r[2]), bs_repr(state.theta, r[3]), bs_repr(state.omega, r[4]),
             bs_repr(state.p, r[5]), bs_repr(P->J, r[6]), bs_repr(P->B, r[7]), bs_repr(P->Br, r[8]),
             bs_repr(P->Kr, r[9]), bs_repr(P->A, r[10]), bs_repr(P->theta0, r[11]),
             bs_repr(P->B / P->J, r[12]), bs_repr((P->B + P->Br) / P->J, r[13]), bs_repr(plant->K / P->J, r[14]));
    return 1;
}

double model_output(const Instance *inst, int vr) {
    const double *s = inst->d.state;
    const bs_plant *plant = &inst->derived.plant;
    bs_plant_state state = state_of(s);
    switch (vr) {
        case VR_theta: return s[S_THETA];
        case VR_omega: return s[S_OMEGA];
        case VR_p: return s[S_P];
        case VR_x: return plant->params.lead * s[S_THETA];
        case VR_friction_torque: return bs_plant_friction_torque(plant, &state);
        case VR_sticking: return s[S_MODE] == BS_STICK ? 1.0 : 0.0;
        default: return 0.0;
    }
}

int model_check_state(const Instance *inst, const ModelData *d, int initialized, ModelDerived *derived, char *why,
                      size_t n) {
    static const char *const names[3] = {"theta", "omega", "p"};
    char r[2][32];
    double mode = d->state[S_MODE];
    if (!(mode == -1.0 || mode == 0.0 || mode == 1.0)) {
        snprintf(why, n, "mode = %s is not one of -1, 0, 1", bs_repr(mode, r[0]));
        return 1;
    }
    for (int i = 0; i < 3; ++i)
        if (bs_check_finite(names[i], d->state[i], why, n)) return 1;
    if (!initialized) return 0;
    if (build(inst, d->values, derived, why, n)) return 1;
    double theta0 = d->values[VR_theta0];
    if (fabs(d->state[S_P]) > theta0) {
        snprintf(why, n, "|p| = %s exceeds theta0 = %s", bs_repr(fabs(d->state[S_P]), r[0]), bs_repr(theta0, r[1]));
        return 1;
    }
    return 0;
}
