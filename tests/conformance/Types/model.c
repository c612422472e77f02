/* Types: y_T = u_T (direct feedthrough) and q_T = p_T for T in Real, Integer, Boolean, String,
 * Enumeration (Mode: Off = 1, Slow = 2, Fast = 3). No state: a step changes nothing. */
#include <string.h>

#include "framework.h"

void model_start(Instance *inst) { (void)inst; }

void model_outputs(Instance *inst) {
    R(y_real) = R(u_real);
    I(y_int) = I(u_int);
    B(y_bool) = B(u_bool);
    strcpy(S(y_string), S(u_string));
    I(y_enum) = I(u_enum);
    R(q_real) = R(p_real);
    I(q_int) = I(p_int);
    B(q_bool) = B(p_bool);
    strcpy(S(q_string), S(p_string));
    I(q_enum) = I(p_enum);
}

StepResult model_step(Instance *inst, fmi2Real t_end) {
    (void)inst;
    (void)t_end;
    return STEP_OK;
}
