/* Clock: time events at every multiple of PERIOD after the start time (internal[0] = the next one),
 * handled inside the communication step: count += 1, tick toggles, quarter = count mod 4 + 1. */
#include <math.h>

#include "framework.h"

#define PERIOD 0.25   /* s */
#define NEXT_TICK (inst->d.internal[0])

void model_start(Instance *inst) {
    B(tick) = fmi2False;
    I(count) = 0;
    NEXT_TICK = (floor(inst->d.time / PERIOD) + 1.0) * PERIOD;
}

void model_outputs(Instance *inst) { I(quarter) = I(count) % 4 + 1; }

StepResult model_step(Instance *inst, fmi2Real t_end) {
    while (event_due(NEXT_TICK, t_end)) {
        I(count) += 1;
        B(tick) = !B(tick);
        log_message(inst, fmi2OK, "logEvents", "tick %d at t = %.17g", (int)I(count), NEXT_TICK);
        NEXT_TICK += PERIOD;
    }
    return STEP_OK;
}
