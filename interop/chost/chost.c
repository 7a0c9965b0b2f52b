/*
 * chost.c -- a minimal non-Python FMI 2.0 co-simulation host (dlopen/dlsym) that behaves like the
 * common importers: load, instantiate, step, terminate, free, dlclose, return from main.  Driven by
 * interop/chost/run.py; chost3.c is its FMI 3.0 twin.
 *
 * usage: chost LIBRARY GUID RESOURCE_URI N_STEPS STEP_SIZE [options]
 *   -p VR=VALUE   Real parameter / start value, set in Initialization Mode (repeatable)
 *   -n VR=VALUE   Integer parameter, set in Initialization Mode (repeatable)
 *   -i VR=VALUE   Real input, set before every step (repeatable; constant over the run)
 *   -o VR[,VR..]  Real outputs to print (required)
 *   -e K          print every K-th step only (default 1; the last step is always printed)
 *   -v            FMU logging on (fmi2Instantiate loggingOn = true)
 *   --no-dlclose  leave the library loaded at the end (default: dlclose it, as most importers do;
 *                 --dlclose, the former opt-in, is accepted and is the default)
 *
 * Output (stdout): one line "step time v1 v2 ..." per printed step (%.17g, step 0 = after
 * initialisation), then "# us_per_step X" (wall time of the set/doStep/get calls of the loop
 * only; printing happens after the loop).  FMU log messages go to stderr.  Exit code 0 on
 * success, 2 on bad usage, 3 when an FMI call fails or the library cannot be loaded.
 *
 * Our PythonFMU FMUs need nothing from this host: their binary is the loader shim, which finds the
 * Python they were built with (docs/design.md, trap F11).  An FMU built without the shim (no C compiler
 * at build time) leaves every Py_* symbol undefined: it loads only with LD_PRELOAD=<libpython3.X.so>
 * (run.py sets it for such an FMU); PythonFMU's binary as it is then aborts this host at exit ("free():
 * corrupted unsorted chunks", trap F12: it releases a freed std::shared_ptr from an ELF destructor), dlclose
 * or not, unless the FMU's Python code fixes the order (plant_fmu/exit_order.py, as ours do).
 * After an fmi2Fatal the instance is not freed (freeing a PythonFMU instance after a Python exception
 * crashes, trap F6).
 */
#define _POSIX_C_SOURCE 200809L

#include <dlfcn.h>
#include <errno.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "fmi2Functions.h"

#define MAX_VARS 256

typedef struct {
    fmi2ValueReference vr[MAX_VARS];
    fmi2Real real[MAX_VARS];
    fmi2Integer integer[MAX_VARS];
    size_t n;
} VarList;

static const char *const STATUS[] = {"ok", "warning", "discard", "error", "fatal", "pending"};

static void logger(fmi2ComponentEnvironment env, fmi2String instanceName, fmi2Status status,
                   fmi2String category, fmi2String message, ...)
{
    va_list ap;
    (void)env;
    fprintf(stderr, "[%s] %s (%s): ", instanceName ? instanceName : "?",
            (status >= 0 && status <= 5) ? STATUS[status] : "?", category ? category : "");
    va_start(ap, message);
    if (message) vfprintf(stderr, message, ap);
    va_end(ap);
    fputc('\n', stderr);
}

static int usage(const char *msg)
{
    fprintf(stderr, "chost: %s\nusage: chost LIBRARY GUID RESOURCE_URI N_STEPS STEP_SIZE "
            "[-p VR=VAL].. [-n VR=INT].. [-i VR=VAL].. -o VR[,VR..] [-e K] [-v] [--no-dlclose]\n", msg);
    return 2;
}

static int parse_assignment(const char *arg, VarList *list, int integer)
{
    char *end;
    unsigned long vr;
    if (list->n >= MAX_VARS) return 0;
    errno = 0;
    vr = strtoul(arg, &end, 10);
    if (end == arg || *end != '=' || errno) return 0;
    arg = end + 1;
    if (integer) {
        long v = strtol(arg, &end, 10);
        if (end == arg || *end != '\0') return 0;
        list->integer[list->n] = (fmi2Integer)v;
    } else {
        double v = strtod(arg, &end);
        if (end == arg || *end != '\0') return 0;
        list->real[list->n] = v;
    }
    list->vr[list->n++] = (fmi2ValueReference)vr;
    return 1;
}

static int parse_refs(const char *arg, VarList *list)
{
    const char *p = arg;
    char *end;
    while (*p) {
        if (list->n >= MAX_VARS) return 0;
        list->vr[list->n++] = (fmi2ValueReference)strtoul(p, &end, 10);
        if (end == p) return 0;
        if (*end == ',') end++;
        else if (*end != '\0') return 0;
        p = end;
    }
    return list->n > 0;
}

static void *load(void *lib, const char *name, int *ok)
{
    void *f = dlsym(lib, name);
    if (f == NULL) {
        fprintf(stderr, "chost: symbol %s not found: %s\n", name, dlerror());
        *ok = 0;
    }
    return f;
}

static double now_us(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return ts.tv_sec * 1e6 + ts.tv_nsec * 1e-3;
}

int main(int argc, char **argv)
{
    static VarList params, iparams, inputs, outputs;
    const char *library, *guid, *resources;
    long n_steps, every = 1, k;
    double h, t0 = 0.0, elapsed = 0.0, tic;
    int logging = 0, do_dlclose = 1, ok = 1, i;
    fmi2Real *rows;
    void *lib;
    fmi2Component c;
    fmi2Status s;
    fmi2CallbackFunctions cb = {logger, calloc, free, NULL, NULL};

    fmi2InstantiateTYPE *Instantiate;
    fmi2FreeInstanceTYPE *FreeInstance;
    fmi2SetupExperimentTYPE *SetupExperiment;
    fmi2EnterInitializationModeTYPE *EnterInit;
    fmi2ExitInitializationModeTYPE *ExitInit;
    fmi2TerminateTYPE *Terminate;
    fmi2SetRealTYPE *SetReal;
    fmi2SetIntegerTYPE *SetInteger;
    fmi2GetRealTYPE *GetReal;
    fmi2DoStepTYPE *DoStep;

    if (argc < 6) return usage("too few arguments");
    library = argv[1];
    guid = argv[2];
    resources = argv[3];
    n_steps = strtol(argv[4], NULL, 10);
    h = strtod(argv[5], NULL);
    if (n_steps < 0 || !(h > 0.0)) return usage("N_STEPS must be >= 0 and STEP_SIZE > 0");
    for (i = 6; i < argc; i++) {
        const char *a = argv[i];
        if (strcmp(a, "-v") == 0) logging = 1;
        else if (strcmp(a, "--dlclose") == 0) do_dlclose = 1;
        else if (strcmp(a, "--no-dlclose") == 0) do_dlclose = 0;
        else if (i + 1 >= argc) return usage("option without value");
        else if (strcmp(a, "-p") == 0) { if (!parse_assignment(argv[++i], &params, 0)) return usage("bad -p"); }
        else if (strcmp(a, "-n") == 0) { if (!parse_assignment(argv[++i], &iparams, 1)) return usage("bad -n"); }
        else if (strcmp(a, "-i") == 0) { if (!parse_assignment(argv[++i], &inputs, 0)) return usage("bad -i"); }
        else if (strcmp(a, "-o") == 0) { if (!parse_refs(argv[++i], &outputs)) return usage("bad -o"); }
        else if (strcmp(a, "-e") == 0) { every = strtol(argv[++i], NULL, 10); if (every < 1) return usage("bad -e"); }
        else return usage("unknown option");
    }
    if (outputs.n == 0) return usage("no outputs (-o)");

    lib = dlopen(library, RTLD_NOW | RTLD_LOCAL);
    if (lib == NULL) {
        const char *err = dlerror();
        fprintf(stderr, "chost: cannot load %s: %s\n", library, err ? err : "?");
        if (err && strstr(err, "undefined symbol: _Py") != NULL)
            fprintf(stderr, "chost: this looks like a PythonFMU binary without its loader shim: it needs libpython "
                    "preloaded, e.g. LD_PRELOAD=/path/to/libpython3.X.so (LD_PRELOAD is %s)\n",
                    getenv("LD_PRELOAD") ? getenv("LD_PRELOAD") : "not set");
        return 3;
    }
    Instantiate = (fmi2InstantiateTYPE *)load(lib, "fmi2Instantiate", &ok);
    FreeInstance = (fmi2FreeInstanceTYPE *)load(lib, "fmi2FreeInstance", &ok);
    SetupExperiment = (fmi2SetupExperimentTYPE *)load(lib, "fmi2SetupExperiment", &ok);
    EnterInit = (fmi2EnterInitializationModeTYPE *)load(lib, "fmi2EnterInitializationMode", &ok);
    ExitInit = (fmi2ExitInitializationModeTYPE *)load(lib, "fmi2ExitInitializationMode", &ok);
    Terminate = (fmi2TerminateTYPE *)load(lib, "fmi2Terminate", &ok);
    SetReal = (fmi2SetRealTYPE *)load(lib, "fmi2SetReal", &ok);
    SetInteger = (fmi2SetIntegerTYPE *)load(lib, "fmi2SetInteger", &ok);
    GetReal = (fmi2GetRealTYPE *)load(lib, "fmi2GetReal", &ok);
    DoStep = (fmi2DoStepTYPE *)load(lib, "fmi2DoStep", &ok);
    if (!ok) return 3;

    rows = (fmi2Real *)calloc((size_t)(n_steps + 1) * outputs.n, sizeof *rows);
    if (rows == NULL) return usage("out of memory");

#define CHECK(call, what)                                                                    \
    do {                                                                                     \
        s = (call);                                                                          \
        if (s > fmi2Warning) {                                                               \
            fprintf(stderr, "chost: %s returned %s\n", what, (s <= 5) ? STATUS[s] : "?");     \
            if (s != fmi2Fatal) FreeInstance(c); /* never free after fmi2Fatal (PythonFMU) */ \
            fflush(stdout);                                                                  \
            return 3;                                                                        \
        }                                                                                    \
    } while (0)

    c = Instantiate("chost", fmi2CoSimulation, guid, resources, &cb, fmi2False, logging ? fmi2True : fmi2False);
    if (c == NULL) {
        fprintf(stderr, "chost: fmi2Instantiate failed\n");
        return 3;
    }
    CHECK(SetupExperiment(c, fmi2False, 0.0, t0, fmi2False, 0.0), "fmi2SetupExperiment");
    CHECK(EnterInit(c), "fmi2EnterInitializationMode");
    if (params.n) CHECK(SetReal(c, params.vr, params.n, params.real), "fmi2SetReal(parameters)");
    if (iparams.n) CHECK(SetInteger(c, iparams.vr, iparams.n, iparams.integer), "fmi2SetInteger(parameters)");
    if (inputs.n) CHECK(SetReal(c, inputs.vr, inputs.n, inputs.real), "fmi2SetReal(inputs)");
    CHECK(ExitInit(c), "fmi2ExitInitializationMode");
    CHECK(GetReal(c, outputs.vr, outputs.n, rows), "fmi2GetReal");

    for (k = 0; k < n_steps; k++) {
        tic = now_us();
        if (inputs.n) CHECK(SetReal(c, inputs.vr, inputs.n, inputs.real), "fmi2SetReal(inputs)");
        CHECK(DoStep(c, t0 + k * h, h, fmi2True), "fmi2DoStep");
        CHECK(GetReal(c, outputs.vr, outputs.n, rows + (size_t)(k + 1) * outputs.n), "fmi2GetReal");
        elapsed += now_us() - tic;
    }
    CHECK(Terminate(c), "fmi2Terminate");
    FreeInstance(c);

    for (k = 0; k <= n_steps; k++) {
        size_t j;
        if (k % every != 0 && k != n_steps) continue;
        printf("%ld %.17g", k, t0 + k * h);
        for (j = 0; j < outputs.n; j++) printf(" %.17g", rows[(size_t)k * outputs.n + j]);
        putchar('\n');
    }
    printf("# us_per_step %.3f\n", n_steps ? elapsed / n_steps : 0.0);
    fflush(stdout);
    free(rows);
    if (do_dlclose) dlclose(lib);
    return 0;
}
