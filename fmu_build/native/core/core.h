/* The C core of the ball-screw model: the same equations, branches and order of floating-point
 * operations as the Python reference model/linear.py, model/plant.py, model/control.py and
 * model/trajectories.py (equation numbers as there), so that compiled without contraction of
 * multiply-adds (-ffp-contract=off, no fast-math) against the same libm it gives the same bits.
 *
 * C99, no globals, no allocation: every object is a plain struct the caller owns. SI units. */
#ifndef BALLSCREW_CORE_H
#define BALLSCREW_CORE_H

/* ---- model/linear.py: J*x'' + c*x' + k*x = f with constant f ---------------------------------- */
typedef struct { double xx, xv, vx, vv, xf, vf; } bs_response;   /* transition coefficients over t */

typedef struct {
    double J, c, k, a, w2, s, disc, q, lam1, lam2, rate, period;
} bs_linear_mode;

#define BS_MAX_ZEROS 8   /* velocity zeros in a search window: at most 5 within two periods */

void bs_linear_init(bs_linear_mode *m, double J, double c, double k);
bs_response bs_linear_response(const bs_linear_mode *m, double t);
/* Times in (0, t_end) where the velocity changes sign, ascending; returns their number. */
int bs_linear_velocity_zeros(const bs_linear_mode *m, double x0, double v0, double f, double t_end,
                             double zeros[BS_MAX_ZEROS]);
double bs_max_rate(void);   /* DBL_MAX**(1/34) [1/s], model.linear.MAX_RATE */
double bs_ulp(double x);    /* math.ulp */

/* ---- model/params.py ------------------------------------------------------------------------------- */
typedef struct { double J, B, Br, Kr, theta0, A, lead; } bs_plant_params;

/* ---- model/plant.py: the exact stepper with event location ------------------------------------------ */
enum { BS_SLIP_NEG = -1, BS_STICK = 0, BS_SLIP_POS = 1 };
typedef struct { double theta, omega, p; int mode; } bs_plant_state;

typedef struct {
    bs_plant_params params;
    double K, breakaway_torque, coulomb_torque;   /* Kr*(1+A), K*theta0, Kr*theta0 */
    bs_linear_mode stick, slip;
    double cache_h;                               /* step of the cached responses (NaN: none) */
    bs_response cache_stick, cache_slip;
} bs_plant;

typedef enum { BS_STEP_DONE = 0, BS_STEP_TOO_MANY_EVENTS = 1 } bs_step_result;
#define BS_MAX_EVENTS_PER_STEP 10000

void bs_plant_init(bs_plant *plant, const bs_plant_params *params);
double bs_plant_friction_torque(const bs_plant *plant, const bs_plant_state *state);
bs_plant_state bs_plant_settle(const bs_plant *plant, bs_plant_state state, double torque);
/* The state after h > 0 under the constant torque; BS_STEP_TOO_MANY_EVENTS leaves *state unchanged. */
bs_step_result bs_plant_advance(bs_plant *plant, bs_plant_state *state, double torque, double h);

/* ---- model/control.py: Eq. 6-10 ----------------------------------------------------------------------- */
enum { BS_PI = 0, BS_PI_FF = 1, BS_PI_AFF = 2 };
typedef struct { double theta, dtheta, ddtheta; } bs_reference;
typedef struct { int mode; double Kc, tau, gamma[4], v_c; } bs_controller_params;
typedef struct { double integral, psi[4]; } bs_controller_state;

double bs_controller_torque(const bs_controller_params *p, const bs_controller_state *s, bs_reference ref,
                            double theta);
void bs_controller_advance(const bs_controller_params *p, bs_controller_state *s, bs_reference ref_end,
                           double theta_held, double h);

/* ---- model/trajectories.py ----------------------------------------------------------------------------- */
enum { BS_RISE_RETURN = 0, BS_QUINTIC = 1, BS_SINE = 2, BS_RISE_HOLD_RETURN = 3 };
#define BS_MAX_PIECES 7
#define BS_HOLD 5.0   /* s, model.trajectories.HOLD */
typedef struct {
    int kind;
    double amplitude, t_start, move_time, frequency;   /* quintic: move_time; sine: frequency */
    int n;                                             /* piecewise moves: the pieces */
    double starts[BS_MAX_PIECES], x0[BS_MAX_PIECES], v0[BS_MAX_PIECES], accel[BS_MAX_PIECES];
    double t_end, x_end, v_end;
} bs_profile;

/* The profile of make_profile(); 0, or the problem in why (a check of the move's values). */
int bs_make_profile(bs_profile *out, int kind, double amplitude, double time_scale, double blend, double t_start,
                    char *why, unsigned long why_size);
void bs_profile_evaluate(const bs_profile *profile, double t, double *x, double *v, double *a);

/* ---- model/checks.py: the value checks and their wording ------------------------------------------ */
/* Each returns 0 if the value passes, else 1 with the message in why (the Python one, to the byte). */
int bs_check_finite(const char *name, double value, char *why, unsigned long n);
int bs_check_nonnegative(const char *name, double value, char *why, unsigned long n);
int bs_check_positive(const char *name, double value, char *why, unsigned long n);
int bs_check_at_most(const char *name, double value, double limit, const char *unit, char *why, unsigned long n);
int bs_check_at_least(const char *name, double value, double limit, const char *unit, char *why, unsigned long n);
/* model.params.check_value(name, value) and check_model(P). */
int bs_check_plant_value(const char *name, double value, char *why, unsigned long n);
int bs_check_plant_model(const bs_plant_params *P, char *why, unsigned long n);
/* repr(x) of a Python float: the shortest digits that read back as x, Python's layout. */
const char *bs_repr(double x, char buffer[32]);

#endif
