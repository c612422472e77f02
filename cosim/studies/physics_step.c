/* The C physics step alone (ballscrew bench): the native plant's stepper (the core/ sources that the
 * native plant FMU ships in sources/) over a torque sequence, no FMI. Reads the preset's parameters
 * J B Br Kr theta0 A lead, the step h [s] and one torque [N.m] a line from stdin; prints the wall time
 * per step [us] (best of the repeats) and the final angle [rad] with 17 digits (which the bench checks
 * against the native FMU's run of the same torques). Usage: physics_step REPEATS < input */
#define _POSIX_C_SOURCE 199309L
#include <stdio.h>
#include <stdlib.h>
#include <time.h>

#include "core.h"

int main(int argc, char **argv) {
    int repeats = argc > 1 ? atoi(argv[1]) : 1;
    bs_plant_params P;
    double h;
    if (scanf("%lf %lf %lf %lf %lf %lf %lf %lf", &P.J, &P.B, &P.Br, &P.Kr, &P.theta0, &P.A, &P.lead, &h) != 8)
        return 2;
    size_t n = 0, size = 1024;
    double *torque = malloc(size * sizeof *torque);
    while (torque != NULL && scanf("%lf", &torque[n]) == 1) {
        if (++n < size) continue;
        double *more = realloc(torque, (size *= 2) * sizeof *torque);
        if (more == NULL) free(torque);
        torque = more;
    }
    if (torque == NULL || n == 0 || repeats < 1) {
        free(torque);
        return 2;
    }
    double best = 1e300, theta = 0.0;
    for (int r = 0; r < repeats; ++r) {
        bs_plant plant;
        bs_plant_init(&plant, &P);
        bs_plant_state state = {0.0, 0.0, 0.0, BS_STICK};
        state = bs_plant_settle(&plant, state, torque[0]);
        struct timespec t0, t1;
        clock_gettime(CLOCK_MONOTONIC, &t0);
        for (size_t k = 0; k < n; ++k)
            if (bs_plant_advance(&plant, &state, torque[k], h) != BS_STEP_DONE) return 3;
        clock_gettime(CLOCK_MONOTONIC, &t1);
        double us = ((double)(t1.tv_sec - t0.tv_sec) * 1e9 + (double)(t1.tv_nsec - t0.tv_nsec)) / 1e3 / (double)n;
        if (us < best) best = us;
        theta = state.theta;
    }
    printf("%.17g %.17g\n", best, theta);
    free(torque);
    return 0;
}
