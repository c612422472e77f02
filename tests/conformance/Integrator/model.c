/* Integrator: der(x) = u, y = x (no direct feedthrough). The input is held over the communication
 * step, so x(t_end) = x(t) + (t_end - t)*u: explicit Euler, and exact for the held input. */
#include "framework.h"

void model_start(Instance *inst) { R(y) = R(x0); }

void model_outputs(Instance *inst) { (void)inst; }

StepResult model_step(Instance *inst, fmi2Real t_end) {
    R(y) += (t_end - inst->d.time) * R(u);
    return STEP_OK;
}
