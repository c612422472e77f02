/* The controller's part of the FMU data (fmu_build/slaves/controller.py): its state and what is built
 * from the parameters (the reference profile, the gains, the reference at the FMU's time). */
#ifndef BALLSCREW_CONTROLLER_MODEL_H
#define BALLSCREW_CONTROLLER_MODEL_H

#define MODEL_STATE_SIZE 5   /* integral of e [rad.s], w0..w3 (units of Eq. 7) */
enum { S_INTEGRAL, S_W0 };

typedef struct {
    bs_profile profile;
    bs_controller_params params;
    bs_reference ref;   /* the trajectory's reference at the FMU's time */
} ModelDerived;

#endif
