/*
 * chost3.c -- the FMI 3.0 twin of chost.c: a minimal non-Python co-simulation host that loads an FMU's
 * binary, instantiates it (fmi3InstantiateCoSimulation), steps it, terminates, frees, dlcloses and
 * returns from main.  Driven by interop/chost/run.py.
 *
 * usage: chost3 LIBRARY INSTANTIATION_TOKEN RESOURCE_PATH N_STEPS STEP_SIZE [options]
 *   -p VR=VALUE   Float64 parameter / start value, set in Initialization Mode (repeatable)
 *   -n VR=VALUE   Int32 parameter, set in Initialization Mode (repeatable)
 *   -i VR=VALUE   Float64 input, set before every step (repeatable; constant over the run)
 *   -o VR[,VR..]  Float64 outputs to print (required)
 *   -e K          print every K-th step only (default 1; the last step is always printed)
 *   -v            FMU logging on
 *   --no-dlclose  leave the library loaded at the end (default: dlclose it)
 *
 * Output and exit codes as chost.c (RESOURCE_PATH is a path, FMI 3.0 style, not a URI).
 */
#define _POSIX_C_SOURCE 200809L

#include <dlfcn.h>
#include <errno.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "fmi3Functions.h"

#define MAX_VARS 256

typedef struct {
    fmi3ValueReference vr[MAX_VARS];
    fmi3Float64 real[MAX_VARS];
    fmi3Int32 integer[MAX_VARS];
    size_t n;
} VarList;

static const char *const STATUS[] = {"ok", "warning", "discard", "error", "fatal"};

static void logger(fmi3InstanceEnvironment env, fmi3Status status, fmi3String category, fmi3String message)
{
    (void)env;
    fprintf(stderr, "[chost3] %s (%s): %s\n", (status >= 0 && status <= 4) ? STATUS[status] : "?",
            category ? category : "", message ? message : "");
}

static int usage(const char *msg)
{
    fprintf(stderr, "chost3: %s\nusage: chost3 LIBRARY TOKEN RESOURCE_PATH N_STEPS STEP_SIZE "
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
        list->integer[list->n] = (fmi3Int32)v;
    } else {
        double v = strtod(arg, &end);
        if (end == arg || *end != '\0') return 0;
        list->real[list->n] = v;
    }
    list->vr[list->n++] = (fmi3ValueReference)vr;
    return 1;
}

static int parse_refs(const char *arg, VarList *list)
{
    const char *p = arg;
    char *end;
    while (*p) {
        if (list->n >= MAX_VARS) return 0;
        list->vr[list->n++] = (fmi3ValueReference)strtoul(p, &end, 10);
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
        fprintf(stderr, "chost3: symbol %s not found: %s\n", name, dlerror());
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
    const char *library, *token, *resources;
    long n_steps, every = 1, k;
    double h, t0 = 0.0, elapsed = 0.0, tic;
    int logging = 0, do_dlclose = 1, ok = 1, i;
    fmi3Float64 *rows, last_t;
    fmi3Boolean event, terminate, early;
    void *lib;
    fmi3Instance c;
    fmi3Status s;

    fmi3InstantiateCoSimulationTYPE *Instantiate;
    fmi3FreeInstanceTYPE *FreeInstance;
    fmi3EnterInitializationModeTYPE *EnterInit;
    fmi3ExitInitializationModeTYPE *ExitInit;
    fmi3TerminateTYPE *Terminate;
    fmi3SetFloat64TYPE *SetFloat64;
    fmi3SetInt32TYPE *SetInt32;
    fmi3GetFloat64TYPE *GetFloat64;
    fmi3DoStepTYPE *DoStep;

    if (argc < 6) return usage("too few arguments");
    library = argv[1];
    token = argv[2];
    resources = argv[3];
    n_steps = strtol(argv[4], NULL, 10);
    h = strtod(argv[5], NULL);
    if (n_steps < 0 || !(h > 0.0)) return usage("N_STEPS must be >= 0 and STEP_SIZE > 0");
    for (i = 6; i < argc; i++) {
        const char *a = argv[i];
        if (strcmp(a, "-v") == 0) logging = 1;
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
        fprintf(stderr, "chost3: cannot load %s: %s\n", library, err ? err : "?");
        return 3;
    }
    Instantiate = (fmi3InstantiateCoSimulationTYPE *)load(lib, "fmi3InstantiateCoSimulation", &ok);
    FreeInstance = (fmi3FreeInstanceTYPE *)load(lib, "fmi3FreeInstance", &ok);
    EnterInit = (fmi3EnterInitializationModeTYPE *)load(lib, "fmi3EnterInitializationMode", &ok);
    ExitInit = (fmi3ExitInitializationModeTYPE *)load(lib, "fmi3ExitInitializationMode", &ok);
    Terminate = (fmi3TerminateTYPE *)load(lib, "fmi3Terminate", &ok);
    SetFloat64 = (fmi3SetFloat64TYPE *)load(lib, "fmi3SetFloat64", &ok);
    SetInt32 = (fmi3SetInt32TYPE *)load(lib, "fmi3SetInt32", &ok);
    GetFloat64 = (fmi3GetFloat64TYPE *)load(lib, "fmi3GetFloat64", &ok);
    DoStep = (fmi3DoStepTYPE *)load(lib, "fmi3DoStep", &ok);
    if (!ok) return 3;

    rows = (fmi3Float64 *)calloc((size_t)(n_steps + 1) * outputs.n, sizeof *rows);
    if (rows == NULL) return usage("out of memory");

#define CHECK(call, what)                                                                 \
    do {                                                                                  \
        s = (call);                                                                       \
        if (s > fmi3Warning) {                                                            \
            fprintf(stderr, "chost3: %s returned %s\n", what, (s <= 4) ? STATUS[s] : "?"); \
            if (s != fmi3Fatal) FreeInstance(c);                                          \
            fflush(stdout);                                                               \
            return 3;                                                                     \
        }                                                                                 \
    } while (0)

    c = Instantiate("chost3", token, resources, fmi3False, logging ? fmi3True : fmi3False, fmi3False, fmi3False,
                    NULL, 0, NULL, logger, NULL);
    if (c == NULL) {
        fprintf(stderr, "chost3: fmi3InstantiateCoSimulation failed\n");
        return 3;
    }
    CHECK(EnterInit(c, fmi3False, 0.0, t0, fmi3False, 0.0), "fmi3EnterInitializationMode");
    if (params.n) CHECK(SetFloat64(c, params.vr, params.n, params.real, params.n), "fmi3SetFloat64(parameters)");
    if (iparams.n) CHECK(SetInt32(c, iparams.vr, iparams.n, iparams.integer, iparams.n), "fmi3SetInt32(parameters)");
    if (inputs.n) CHECK(SetFloat64(c, inputs.vr, inputs.n, inputs.real, inputs.n), "fmi3SetFloat64(inputs)");
    CHECK(ExitInit(c), "fmi3ExitInitializationMode");
    CHECK(GetFloat64(c, outputs.vr, outputs.n, rows, outputs.n), "fmi3GetFloat64");

    for (k = 0; k < n_steps; k++) {
        tic = now_us();
        if (inputs.n) CHECK(SetFloat64(c, inputs.vr, inputs.n, inputs.real, inputs.n), "fmi3SetFloat64(inputs)");
        CHECK(DoStep(c, t0 + k * h, h, fmi3True, &event, &terminate, &early, &last_t), "fmi3DoStep");
        CHECK(GetFloat64(c, outputs.vr, outputs.n, rows + (size_t)(k + 1) * outputs.n, outputs.n), "fmi3GetFloat64");
        elapsed += now_us() - tic;
    }
    CHECK(Terminate(c), "fmi3Terminate");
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
