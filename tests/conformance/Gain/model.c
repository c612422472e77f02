/* Gain: y = k*u + b (direct feedthrough), no state. */
#include "framework.h"

void model_start(Instance *inst) { (void)inst; }

void model_outputs(Instance *inst) { R(y) = R(k) * R(u) + R(b); }

StepResult model_step(Instance *inst, fmi2Real t_end) {
    (void)inst;
    (void)t_end;
    return STEP_OK;
}
