/* Stair (after the Modelica Reference FMU Stair): counter = 1 at the start and +1 at every whole
 * second after it (time events, internal[0] = the next one); when counter reaches 10 the step stops
 * at that event and asks to terminate (fmi2Discard, fmi2Terminated, fmi2LastSuccessfulTime = the
 * event time: 9 s from t0 = 0); with the parameter terminates = false it stops there without asking
 * to terminate (fmi2Discard, fmi2Terminated false: a failure to the master). */
#include <math.h>

#include "framework.h"

#define NEXT_TICK (inst->d.internal[0])

void model_start(Instance *inst) {
    I(counter) = 1;
    NEXT_TICK = floor(inst->d.time) + 1.0;
}

void model_outputs(Instance *inst) { R(y) = I(counter); }

StepResult model_step(Instance *inst, fmi2Real t_end) {
    while (event_due(NEXT_TICK, t_end)) {
        I(counter) += 1;
        log_message(inst, fmi2OK, "logEvents", "counter = %d at t = %.17g", (int)I(counter), NEXT_TICK);
        if (I(counter) >= 10) {
            inst->d.time = NEXT_TICK;
            NEXT_TICK += 1.0;
            return B(terminates) ? STEP_TERMINATE : STEP_DISCARD;
        }
        NEXT_TICK += 1.0;
    }
    return STEP_OK;
}
