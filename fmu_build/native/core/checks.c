/* model/checks.py and the parameter limits of model/params.py in C, with the same messages: the
 * variable, its value as Python's repr prints it, and the limit. */
#include <float.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "core.h"

const char *bs_repr(double x, char buffer[32]) {
    if (isnan(x)) return strcpy(buffer, "nan");
    if (isinf(x)) return strcpy(buffer, x > 0 ? "inf" : "-inf");
    char e[40];
    int precision = 0;
    for (; precision < 17; ++precision) {   /* the shortest %.*e that reads back as x */
        snprintf(e, sizeof e, "%.*e", precision, x);
        if (strtod(e, NULL) == x) break;
    }
    /* e is [-]d[.ddd]e(+|-)XX: its digits and the position of the decimal point */
    char digits[20];
    int nd = 0, negative = e[0] == '-';
    const char *c = e + negative;
    for (; *c != 'e'; ++c)
        if (*c != '.') digits[nd++] = *c;
    while (nd > 1 && digits[nd - 1] == '0') --nd;
    digits[nd] = '\0';
    int exponent = atoi(c + 1), decpt = exponent + 1;
    char *out = buffer;
    if (negative) *out++ = '-';
    if (decpt <= -4 || decpt > 16) {   /* Python's repr: exponent form, at least two exponent digits */
        *out++ = digits[0];
        if (nd > 1) {
            *out++ = '.';
            memcpy(out, digits + 1, (size_t)(nd - 1));
            out += nd - 1;
        }
        snprintf(out, 8, "e%c%02d", exponent < 0 ? '-' : '+', abs(exponent) % 1000);   /* |exponent| <= 324 */
    } else if (decpt <= 0) {
        *out++ = '0';
        *out++ = '.';
        for (int i = 0; i < -decpt; ++i) *out++ = '0';
        strcpy(out, digits);
    } else if (decpt >= nd) {
        memcpy(out, digits, (size_t)nd);
        out += nd;
        for (int i = nd; i < decpt; ++i) *out++ = '0';
        strcpy(out, ".0");
    } else {
        memcpy(out, digits, (size_t)decpt);
        out += decpt;
        *out++ = '.';
        strcpy(out, digits + decpt);
    }
    return buffer;
}

static int bounded(const char *name, double x, int strict, char *why, unsigned long n) {
    const char *limit = strict ? "> 0" : ">= 0";
    char r[32];
    if (!isfinite(x)) {
        snprintf(why, n, "%s = %s is not finite (must be a finite number %s)", name, bs_repr(x, r), limit);
        return 1;
    }
    if (x < 0.0 || (strict && x == 0.0)) {
        snprintf(why, n, "%s = %s is out of range (must be %s)", name, bs_repr(x, r), limit);
        return 1;
    }
    return 0;
}

int bs_check_finite(const char *name, double x, char *why, unsigned long n) {
    char r[32];
    if (isfinite(x)) return 0;
    snprintf(why, n, "%s = %s is not finite (must be a finite number)", name, bs_repr(x, r));
    return 1;
}

int bs_check_nonnegative(const char *name, double x, char *why, unsigned long n) { return bounded(name, x, 0, why, n); }

int bs_check_positive(const char *name, double x, char *why, unsigned long n) { return bounded(name, x, 1, why, n); }

static int limited(const char *name, double x, double limit, const char *unit, int lower, char *why, unsigned long n) {
    char r[32];
    if (lower ? x < limit : x > limit) {
        snprintf(why, n, "%s = %s is out of range (must be %s %g%s%s)", name, bs_repr(x, r), lower ? ">=" : "<=",
                 limit, unit[0] ? " " : "", unit);
        return 1;
    }
    return bs_check_finite(name, x, why, n);
}

int bs_check_at_most(const char *name, double x, double limit, const char *unit, char *why, unsigned long n) {
    return limited(name, x, limit, unit, 0, why, n);
}

int bs_check_at_least(const char *name, double x, double limit, const char *unit, char *why, unsigned long n) {
    return limited(name, x, limit, unit, 1, why, n);
}

/* model.params.check_value: J, theta0, lead > 0, the rest >= 0; J >= J_MIN, theta0 >= THETA0_MIN. The rule
 * is the parameter's (the name up to an optional "_model" suffix, which the controller's design model adds). */
int bs_check_plant_value(const char *name, double x, char *why, unsigned long n) {
    size_t length = strcspn(name, "_");
    int strict = (length == 1 && name[0] == 'J') || (length == 6 && strncmp(name, "theta0", 6) == 0) ||
                 (length == 4 && strncmp(name, "lead", 4) == 0);
    if (bounded(name, x, strict, why, n)) return 1;
    if (length == 1 && name[0] == 'J') return bs_check_at_least(name, x, nextafter(1.0 / DBL_MAX, INFINITY), "kg.m2", why, n);
    if (length == 6 && strncmp(name, "theta0", 6) == 0) return bs_check_at_least(name, x, DBL_MIN, "rad", why, n);
    return 0;
}

int bs_check_plant_model(const bs_plant_params *P, char *why, unsigned long n) {
    double K = P->Kr * (1.0 + P->A);
    return bs_check_at_most("stick-mode rate (B+Br)/J + sqrt(Kr*(1+A)/J)", (P->B + P->Br) / P->J + sqrt(K / P->J),
                            bs_max_rate(), "1/s", why, n) ||
           bs_check_at_most("breakaway torque Kr*(1+A)*theta0", K * P->theta0, DBL_MAX, "N.m", why, n) ||
           bs_check_at_most("breakaway travel lead*theta0", P->lead * P->theta0, DBL_MAX, "m", why, n);
}
