/* Warn: the Integrator (der(x) = u, y = x, u held over the step: x(t_end) = x(t) + (t_end - t)*u) with
 * statuses to test the master's handling of them. warn_step: every fmi2DoStep completes with fmi2Warning
 * (a success in FMI 2.0, section 2.1.3) and logs a warning; warn_read: every get call does (framework.c,
 * read_status); warn_write: every set call of an input does (write_status); discard_read, discard_write:
 * every get call, every set call of an input answers fmi2Discard (logged), a failure of the call. no_set_prior: the last fmi2DoStep's
 * noSetFMUStatePriorToCurrentPoint (false before the first step). stop_at: the step that reaches this time stops there and asks to terminate (fmi2Discard,
 * fmi2Terminated true, fmi2LastSuccessfulTime = stop_at); with refuse it logs an error and refuses the
 * step as a pythonfmu FMU does (fmi2Discard with fmi2Terminated true after the error: a failure). */
#include "framework.h"

void model_start(Instance *inst) {
    R(y) = 0.0;
    inst->d.read_status = B(discard_read) ? fmi2Discard : B(warn_read) ? fmi2Warning : fmi2OK;
    inst->d.write_status = B(discard_write) ? fmi2Discard : B(warn_write) ? fmi2Warning : fmi2OK;
}

void model_outputs(Instance *inst) { B(no_set_prior) = inst->d.no_set_prior; }

StepResult model_step(Instance *inst, fmi2Real t_end) {
    if (event_due(R(stop_at), t_end)) {
        R(y) += (R(stop_at) - inst->d.time) * R(u);
        inst->d.time = R(stop_at);
        if (!B(refuse)) return STEP_TERMINATE;
        log_message(inst, fmi2Error, "logStatusError", "the model refuses the step to t = %.17g at %.17g (refuse)",
                    t_end, R(stop_at));
        return STEP_REFUSED;
    }
    R(y) += (t_end - inst->d.time) * R(u);
    if (!B(warn_step)) return STEP_OK;
    log_message(inst, fmi2Warning, "logStatusWarning", "fmi2DoStep: a warning at t = %.17g (warn_step)", t_end);
    return STEP_WARNING;
}
