/* model/linear.py in C: the exact solution of one friction mode and its velocity zeros. */
#include <float.h>
#include <math.h>

#include "core.h"

#define SERIES_LIMIT 2.0   /* the power series when t*rate <= this */
#define SERIES_TERMS 34    /* 2**34/34! < 1e-28 */
#define NEAR_CRITICAL 0.5  /* below this q*t the hyperbolic form replaces the eigenvalue differences */

static const double PI = 3.141592653589793;   /* math.pi */

double bs_max_rate(void) { return pow(DBL_MAX, 1.0 / SERIES_TERMS); }

double bs_ulp(double x) {
    x = fabs(x);
    if (isnan(x) || isinf(x)) return x;
    if (x == DBL_MAX) return x - nextafter(x, 0.0);
    return nextafter(x, INFINITY) - x;
}

void bs_linear_init(bs_linear_mode *m, double J, double c, double k) {
    m->J = J;
    m->c = c;
    m->k = k;
    m->a = c / J;
    m->w2 = k / J;
    m->s = -0.5 * m->a;
    m->disc = m->s * m->s - m->w2;
    m->q = sqrt(fabs(m->disc));
    if (m->disc > 0.0) {
        m->lam2 = m->s - m->q;
        m->lam1 = m->w2 / m->lam2;
    } else {
        m->lam1 = m->lam2 = m->s;
    }
    m->rate = m->a + sqrt(m->w2);
    m->period = m->disc < 0.0 ? 2.0 * PI / m->q : INFINITY;
}

static double phi1(double lam, double t) { return lam == 0.0 ? t : expm1(lam * t) / lam; }

static void series(const bs_linear_mode *m, double t, double *y1, double *dy1, double *Y) {
    double a = m->a, w2 = m->w2, d_prev = 0.0, d_cur = 1.0, term = 1.0;
    *y1 = *dy1 = *Y = 0.0;
    for (int n = 0; n < SERIES_TERMS; ++n) {
        *Y += d_prev * term * t / (n + 1);
        *y1 += d_prev * term;
        *dy1 += d_cur * term;
        double next = -a * d_cur - w2 * d_prev;
        d_prev = d_cur;
        d_cur = next;
        term *= t / (n + 1);
    }
}

static void basis(const bs_linear_mode *m, double t, double *y1, double *dy1, double *Y) {
    if (t * m->rate <= SERIES_LIMIT) {
        series(m, t, y1, dy1, Y);
        return;
    }
    double a = m->a, w2 = m->w2, s = m->s, q = m->q;
    if (m->disc > 0.0 && q * t >= NEAR_CRITICAL) {
        double l1 = m->lam1, l2 = m->lam2, d = l1 - l2;
        double e1 = exp(l1 * t), e2 = exp(l2 * t);
        *y1 = (e1 - e2) / d;
        *dy1 = (l1 * e1 - l2 * e2) / d;
        *Y = (phi1(l1, t) - phi1(l2, t)) / d;
        return;
    }
    double e = exp(s * t), sh, ch;
    if (m->disc > 0.0) {
        sh = sinh(q * t) / q;
        ch = cosh(q * t);
    } else if (m->disc < 0.0) {
        sh = sin(q * t) / q;
        ch = cos(q * t);
    } else {
        sh = t;
        ch = 1.0;
    }
    *y1 = e * sh;
    *dy1 = e * (ch + s * sh);
    *Y = (1.0 - *dy1 - a * *y1) / w2;
}

bs_response bs_linear_response(const bs_linear_mode *m, double t) {
    double y1, dy1, Y;
    basis(m, t, &y1, &dy1, &Y);
    bs_response r = {dy1 + m->a * y1, y1, -m->w2 * y1, dy1, Y / m->J, y1 / m->J};
    return r;
}

int bs_linear_velocity_zeros(const bs_linear_mode *m, double x0, double v0, double f, double t_end,
                             double zeros[BS_MAX_ZEROS]) {
    double s = m->s, q = m->q;
    if (m->disc > 0.0 && q * t_end > 1e-6) {
        double l1 = m->lam1, l2 = m->lam2;
        double alpha = (f / m->J + l1 * (v0 - l2 * x0)) / (l1 - l2);
        if (alpha == 0.0 || -v0 / alpha <= 0.0) return 0;
        double t = log1p(-v0 / alpha) / (l1 - l2);
        if (0.0 < t && t < t_end) {
            zeros[0] = t;
            return 1;
        }
        return 0;
    }
    double dv0 = (f - m->c * v0 - m->k * x0) / m->J;
    if (m->disc >= 0.0 || q * t_end <= 1e-6) {
        double beta = dv0 - s * v0;
        if (beta == 0.0) return 0;
        double t = -v0 / beta;
        if (0.0 < t && t < t_end) {
            zeros[0] = t;
            return 1;
        }
        return 0;
    }
    double phase = atan2((dv0 - s * v0) / q, v0);
    double first = (phase + 0.5 * PI) / q;
    first -= floor(first * q / PI) * PI / q;
    int n = 0;
    /* The callers search at most two periods: at most 5 zeros (BS_MAX_ZEROS is a margin). */
    for (double t = first; t < t_end && n < BS_MAX_ZEROS; t += PI / q)
        if (t > 0.0) zeros[n++] = t;
    return n;
}
