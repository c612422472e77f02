/* FixedStep: canHandleVariableCommunicationStepSize = false, so every step must have the length of
 * the first one (internal[0], 0 before it; relative 1e-9 for the rounding of t0 + k*h): another one is
 * a model error. y = u (direct feedthrough), steps counts the steps. */
#include <math.h>

#include "framework.h"

#define FIRST_STEP (inst->d.internal[0])

void model_start(Instance *inst) {
    I(steps) = 0;
    FIRST_STEP = 0.0;
}

void model_outputs(Instance *inst) { R(y) = R(u); }

StepResult model_step(Instance *inst, fmi2Real t_end) {
    fmi2Real h = t_end - inst->d.time;
    if (FIRST_STEP == 0.0) FIRST_STEP = h;
    if (fabs(h - FIRST_STEP) > 1e-9 * FIRST_STEP) {
        log_message(inst, fmi2Error, "logStatusError",
                    "fmi2DoStep: step %.17g differs from the first step %.17g (canHandleVariableCommunicationStepSize "
                    "is false)", h, FIRST_STEP);
        return STEP_ERROR;
    }
    I(steps) += 1;
    return STEP_OK;
}
