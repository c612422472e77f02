/*
 * fmi2_host: a minimal FMI 2.0 Co-Simulation importer in C, for checking that the plant FMU runs in a
 * host that is not Python.
 *
 * It loads binaries/linux64/<model>.so of an extracted FMU with dlopen, resolves the fmi2 functions
 * with dlsym, instantiates the FMU with the file:// URI of its resources/ folder and a logger that
 * prints to stderr, sets parameters by value reference, steps with one torque per step (held over
 * the step) read from a file, prints CSV (time, theta, x, sticking) on stdout, and then calls
 * fmi2Terminate, fmi2FreeInstance and dlclose and exits 0. Any status above fmi2Warning ends the
 * run with exit status 1 and a message on stderr; bad arguments exit 2.
 *
 * Usage:
 *   fmi2_host --fmu DIR --model MODEL_IDENTIFIER --guid GUID --step H --torque FILE
 *             --vr-torque VR --vr-theta VR --vr-x VR --vr-sticking VR [--set VR=VALUE ...]
 *
 * FILE holds one torque [N.m] per line, one line per communication step (blank lines skipped; a line
 * that is not one number ends the run with exit status 2). Values are printed with 17 significant
 * digits, so they read back exactly.
 *
 * Build with the FMI 2.0 headers (for example those shipped in fmpy/c-code):
 *   cc -std=c99 -Wall -Wextra -Werror -O2 -I<fmpy>/c-code -o fmi2_host fmi2_host.c -ldl
 * A pythonfmu FMU needs libpython in the process: run with LD_PRELOAD=<LIBDIR>/<LDLIBRARY> and,
 * unless that interpreter is the system one, PYTHONHOME (and PYTHONPATH) set.
 */
#define _XOPEN_SOURCE 700 /* realpath, getline, ssize_t, dlopen */
#include <dlfcn.h>
#include <limits.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2FunctionTypes.h"

#define MAX_SET 64

static const char *STATUS[] = {"ok", "warning", "discard", "error", "fatal", "pending"};

static const char *status_name(fmi2Status s)
{
    return (s >= 0 && s <= fmi2Pending) ? STATUS[s] : "unknown";
}

/* fmi2CallbackLogger: the message is a printf format with the variadic arguments. */
static void logger(fmi2ComponentEnvironment env, fmi2String instance, fmi2Status status,
                   fmi2String category, fmi2String message, ...)
{
    va_list args;
    (void)env;
    fprintf(stderr, "[%s] %s (%s): ", instance ? instance : "?", status_name(status),
            category ? category : "");
    va_start(args, message);
    vfprintf(stderr, message ? message : "", args);
    va_end(args);
    fputc('\n', stderr);
}

static void usage(const char *prog)
{
    fprintf(stderr,
            "usage: %s --fmu DIR --model MODEL_IDENTIFIER --guid GUID --step H --torque FILE\n"
            "          --vr-torque VR --vr-theta VR --vr-x VR --vr-sticking VR [--set VR=VALUE ...]\n",
            prog);
}

static int parse_vr(const char *text, fmi2ValueReference *vr)
{
    char *end;
    unsigned long value = strtoul(text, &end, 10);
    if (*text == '\0' || *end != '\0' || value > 0xFFFFFFFFul) return 0;
    *vr = (fmi2ValueReference)value;
    return 1;
}

static int parse_real(const char *text, double *value)
{
    char *end;
    *value = strtod(text, &end);
    return *text != '\0' && *end == '\0';
}

/* Read one double per line (of any length; blank lines skipped); returns the count, or -1 on error
   (message printed: the file unreadable, a line that is not one number, an embedded NUL byte). */
static long read_torques(const char *path, double **out)
{
    FILE *f = fopen(path, "r");
    size_t n = 0, cap = 1024, size = 0;
    unsigned long number = 0;
    double *values;
    char *line = NULL;
    ssize_t len;
    long result = -1;
    if (!f) {
        perror(path);
        return -1;
    }
    values = malloc(cap * sizeof(double));
    if (!values) {
        fprintf(stderr, "%s: out of memory\n", path);
        fclose(f);
        return -1;
    }
    while ((len = getline(&line, &size, f)) != -1) {
        char *end;
        double v;
        number++;
        if (strlen(line) != (size_t)len) {
            fprintf(stderr, "%s: line %lu: a NUL byte\n", path, number);
            goto fail;
        }
        line[strcspn(line, "\r\n")] = '\0';
        if (line[0] == '\0') continue;
        v = strtod(line, &end);
        if (end == line || *end != '\0') {
            fprintf(stderr, "%s: line %lu: not a number: %.80s%s\n", path, number, line,
                    strlen(line) > 80 ? "..." : "");
            goto fail;
        }
        if (n == cap) {
            double *grown = (cap > ((size_t)-1) / (4 * sizeof(double))) ? NULL
                                                                        : realloc(values, 2 * cap * sizeof(double));
            if (!grown) {
                fprintf(stderr, "%s: out of memory at line %lu\n", path, number);
                goto fail;
            }
            values = grown;
            cap *= 2;
        }
        values[n++] = v;
    }
    if (ferror(f)) {
        perror(path);
        goto fail;
    }
    *out = values;
    values = NULL;
    result = (long)n;
fail:
    free(line);
    free(values);
    fclose(f);
    return result;
}

/* file:// URI of an absolute path; a space becomes %20 (the only escape pythonfmu's binary decodes,
   so no other character is escaped). */
static char *file_uri(const char *path)
{
    size_t len = strlen(path), i, j = 0;
    char *uri = malloc(7 + 3 * len + 1);
    if (!uri) return NULL;
    memcpy(uri, "file://", 7);
    j = 7;
    for (i = 0; i < len; i++) {
        if (path[i] == ' ') {
            memcpy(uri + j, "%20", 3);
            j += 3;
        } else {
            uri[j++] = path[i];
        }
    }
    uri[j] = '\0';
    return uri;
}

#define RESOLVE(name)                                                                    \
    name##TYPE *name = (name##TYPE *)dlsym(lib, #name);                                  \
    if (!name) {                                                                         \
        fprintf(stderr, "fmi2_host: %s not found in %s: %s\n", #name, so_path, dlerror()); \
        dlclose(lib);                                                                    \
        free(torques);                                                                   \
        return 1;                                                                        \
    }

#define CHECK(call, what)                                                                 \
    do {                                                                                  \
        fmi2Status s_ = (call);                                                           \
        if (s_ > fmi2Warning) {                                                           \
            fprintf(stderr, "fmi2_host: %s failed at t = %.17g (status %s)\n", what, t, \
                    status_name(s_));                                                     \
            rc = 1;                                                                       \
            goto done;                                                                    \
        }                                                                                 \
    } while (0)

int main(int argc, char **argv)
{
    const char *fmu_dir = NULL, *model = NULL, *guid = NULL, *torque_file = NULL;
    double h = 0.0, t = 0.0, *torques = NULL;
    fmi2ValueReference vr_torque = 0, vr_out[2] = {0, 0}, vr_sticking = 0;
    int have_vr = 0, n_set = 0, rc = 0, i;
    fmi2ValueReference set_vr[MAX_SET];
    fmi2Real set_value[MAX_SET];
    char so_path[PATH_MAX + 64], dir_abs[PATH_MAX], resources[PATH_MAX + 16];
    char *uri;
    long n_steps, k;
    void *lib;
    fmi2Component c = NULL;
    fmi2CallbackFunctions callbacks = {logger, calloc, free, NULL, NULL};

    for (i = 1; i < argc; i++) {
        const char *opt = argv[i], *arg = (i + 1 < argc) ? argv[i + 1] : NULL;
        if (!arg) {
            usage(argv[0]);
            return 2;
        }
        i++;
        if (!strcmp(opt, "--fmu")) fmu_dir = arg;
        else if (!strcmp(opt, "--model")) model = arg;
        else if (!strcmp(opt, "--guid")) guid = arg;
        else if (!strcmp(opt, "--torque")) torque_file = arg;
        else if (!strcmp(opt, "--step")) {
            if (!parse_real(arg, &h) || !(h > 0.0)) {
                fprintf(stderr, "fmi2_host: --step %s: must be a number > 0\n", arg);
                return 2;
            }
        } else if (!strcmp(opt, "--vr-torque") && parse_vr(arg, &vr_torque)) have_vr |= 1;
        else if (!strcmp(opt, "--vr-theta") && parse_vr(arg, &vr_out[0])) have_vr |= 2;
        else if (!strcmp(opt, "--vr-x") && parse_vr(arg, &vr_out[1])) have_vr |= 4;
        else if (!strcmp(opt, "--vr-sticking") && parse_vr(arg, &vr_sticking)) have_vr |= 8;
        else if (!strcmp(opt, "--set")) {
            char buf[128], *eq;
            if (n_set == MAX_SET || strlen(arg) >= sizeof buf) {
                fprintf(stderr, "fmi2_host: too many or too long --set options\n");
                return 2;
            }
            strcpy(buf, arg);
            eq = strchr(buf, '=');
            if (!eq) {
                fprintf(stderr, "fmi2_host: --set %s: expected VR=VALUE\n", arg);
                return 2;
            }
            *eq = '\0';
            if (!parse_vr(buf, &set_vr[n_set]) || !parse_real(eq + 1, &set_value[n_set])) {
                fprintf(stderr, "fmi2_host: --set %s: expected VR=VALUE\n", arg);
                return 2;
            }
            n_set++;
        } else {
            fprintf(stderr, "fmi2_host: unknown or invalid option %s %s\n", opt, arg);
            usage(argv[0]);
            return 2;
        }
    }
    if (!fmu_dir || !model || !guid || !torque_file || h <= 0.0 || have_vr != 15) {
        usage(argv[0]);
        return 2;
    }
    if (!realpath(fmu_dir, dir_abs)) {
        perror(fmu_dir);
        return 2;
    }
    n_steps = read_torques(torque_file, &torques);
    if (n_steps < 0) return 2;

    snprintf(so_path, sizeof so_path, "%s/binaries/linux64/%s.so", dir_abs, model);
    lib = dlopen(so_path, RTLD_NOW | RTLD_LOCAL);
    if (!lib) {
        fprintf(stderr, "fmi2_host: dlopen %s: %s\n", so_path, dlerror());
        free(torques);
        return 1;
    }
    {
        RESOLVE(fmi2Instantiate)
        RESOLVE(fmi2SetupExperiment)
        RESOLVE(fmi2EnterInitializationMode)
        RESOLVE(fmi2ExitInitializationMode)
        RESOLVE(fmi2SetReal)
        RESOLVE(fmi2GetReal)
        RESOLVE(fmi2GetBoolean)
        RESOLVE(fmi2DoStep)
        RESOLVE(fmi2Terminate)
        RESOLVE(fmi2FreeInstance)

        snprintf(resources, sizeof resources, "%s/resources", dir_abs);
        uri = file_uri(resources);
        c = fmi2Instantiate("plant", fmi2CoSimulation, guid, uri, &callbacks, fmi2False, fmi2True);
        free(uri);
        if (!c) {
            fprintf(stderr, "fmi2_host: fmi2Instantiate failed\n");
            rc = 1;
            goto unload;
        }
        CHECK(fmi2SetupExperiment(c, fmi2False, 0.0, 0.0, fmi2False, 0.0), "fmi2SetupExperiment");
        CHECK(fmi2EnterInitializationMode(c), "fmi2EnterInitializationMode");
        if (n_set > 0) CHECK(fmi2SetReal(c, set_vr, (size_t)n_set, set_value), "fmi2SetReal (parameters)");
        CHECK(fmi2ExitInitializationMode(c), "fmi2ExitInitializationMode");

        printf("time,theta,x,sticking\n");
        for (k = 0; k <= n_steps; k++) {
            fmi2Real out[2];
            fmi2Boolean sticking;
            t = (double)k * h; /* the communication points k*h, as the Python reference steps */
            CHECK(fmi2GetReal(c, vr_out, 2, out), "fmi2GetReal");
            CHECK(fmi2GetBoolean(c, &vr_sticking, 1, &sticking), "fmi2GetBoolean");
            printf("%.17g,%.17g,%.17g,%d\n", t, out[0], out[1], sticking ? 1 : 0);
            if (k == n_steps) break;
            CHECK(fmi2SetReal(c, &vr_torque, 1, &torques[k]), "fmi2SetReal (torque)");
            CHECK(fmi2DoStep(c, t, h, fmi2True), "fmi2DoStep");
        }
    done:
        if (c) {
            fmi2Status s = fmi2Terminate(c);
            if (s > fmi2Warning) {
                fprintf(stderr, "fmi2_host: fmi2Terminate failed (status %s)\n", status_name(s));
                rc = 1;
            }
            fmi2FreeInstance(c);
        }
    unload:
        fflush(stdout);
        if (dlclose(lib) != 0) {
            fprintf(stderr, "fmi2_host: dlclose: %s\n", dlerror());
            rc = 1;
        }
    }
    free(torques);
    return rc;
}
