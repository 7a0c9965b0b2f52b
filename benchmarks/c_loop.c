/* A minimal C co-simulation loop: the floor that benchmarks/bench_engines.py compares the masters with.
 *
 * It reads a plan on stdin (written by bench_engines.py from the system file), loads each FMI 2.0
 * co-simulation FMU with dlopen, instantiates it, sets the parameters, initialises, and then steps the
 * Jacobi scheme: every connection copied from the outputs read after the last step, one fmi2SetReal per
 * FMU, every fmi2DoStep, one fmi2GetReal per FMU.  Nothing is recorded, no status is looked at beyond
 * "not OK: stop".  It prints the CPU time of `measure` steps after `warmup` steps, per step:
 *     us_per_step <value>
 * Plan lines (whitespace-separated, one item per line):
 *     fmu NAME LIBRARY GUID RESOURCE_URI
 *     real NAME VR VALUE | int NAME VR VALUE | bool NAME VR VALUE     (parameters)
 *     conn SRC SRC_VR DST DST_VR
 *     run H WARMUP MEASURE
 * Build: cc -O2 -std=c99 -I<fmpy/c-code> c_loop.c -o c_loop -ldl
 */
#define _POSIX_C_SOURCE 200809L
#include <dlfcn.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "fmi2Functions.h"

#define MAX_FMUS 16
#define MAX_VARS 256

typedef struct {
    char name[64];
    void *lib;
    fmi2Component c;
    fmi2InstantiateTYPE *instantiate;
    fmi2DoStepTYPE *do_step;
    fmi2GetRealTYPE *get_real;
    fmi2SetRealTYPE *set_real;
    fmi2ValueReference out_vr[MAX_VARS], in_vr[MAX_VARS];
    double out[MAX_VARS], in[MAX_VARS];
    size_t n_out, n_in;
} Fmu;

typedef struct {
    int src, src_slot, dst, dst_slot;
} Conn;

static Fmu fmus[MAX_FMUS];
static int n_fmus;
static Conn conns[MAX_VARS];
static int n_conns;

static void logger(fmi2ComponentEnvironment env, fmi2String name, fmi2Status status, fmi2String category,
                   fmi2String message, ...)
{
    (void)env; (void)name; (void)category;
    if (status >= fmi2Error) fprintf(stderr, "FMU: %s\n", message);
}

static const fmi2CallbackFunctions callbacks = {logger, calloc, free, NULL, NULL};

static int find(const char *name)
{
    for (int i = 0; i < n_fmus; i++)
        if (strcmp(fmus[i].name, name) == 0) return i;
    fprintf(stderr, "unknown FMU %s\n", name);
    exit(2);
}

static void *sym(void *lib, const char *name)
{
    void *p = dlsym(lib, name);
    if (p == NULL) {
        fprintf(stderr, "missing %s\n", name);
        exit(2);
    }
    return p;
}

static size_t slot(fmi2ValueReference *vrs, size_t *n, fmi2ValueReference vr)
{
    for (size_t i = 0; i < *n; i++)
        if (vrs[i] == vr) return i;
    vrs[*n] = vr;
    return (*n)++;
}

static double cpu_seconds(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &ts);
    return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

static int step(double t, double h)
{
    for (int i = 0; i < n_conns; i++)
        fmus[conns[i].dst].in[conns[i].dst_slot] = fmus[conns[i].src].out[conns[i].src_slot];
    for (int i = 0; i < n_fmus; i++)
        if (fmus[i].n_in && fmus[i].set_real(fmus[i].c, fmus[i].in_vr, fmus[i].n_in, fmus[i].in) != fmi2OK) return 1;
    for (int i = 0; i < n_fmus; i++) {
        if (fmus[i].do_step(fmus[i].c, t, h, fmi2True) != fmi2OK) return 1;
        if (fmus[i].n_out && fmus[i].get_real(fmus[i].c, fmus[i].out_vr, fmus[i].n_out, fmus[i].out) != fmi2OK)
            return 1;
    }
    return 0;
}

int main(void)
{
    char kind[16];
    double h = 0.05;
    long warmup = 0, measure = 0;
    while (scanf("%15s", kind) == 1) {
        if (strcmp(kind, "fmu") == 0) {
            char lib_path[4096], guid[256], uri[4096];
            Fmu *f = &fmus[n_fmus++];
            if (scanf("%63s %4095s %255s %4095s", f->name, lib_path, guid, uri) != 4) return 2;
            void *lib = f->lib = dlopen(lib_path, RTLD_NOW | RTLD_LOCAL);
            if (lib == NULL) {
                fprintf(stderr, "dlopen: %s\n", dlerror());
                return 2;
            }
            f->instantiate = (fmi2InstantiateTYPE *)sym(lib, "fmi2Instantiate");
            f->do_step = (fmi2DoStepTYPE *)sym(lib, "fmi2DoStep");
            f->get_real = (fmi2GetRealTYPE *)sym(lib, "fmi2GetReal");
            f->set_real = (fmi2SetRealTYPE *)sym(lib, "fmi2SetReal");
            f->c = f->instantiate(f->name, fmi2CoSimulation, guid, uri, &callbacks, fmi2False, fmi2False);
            if (f->c == NULL) return 3;
            ((fmi2SetupExperimentTYPE *)sym(lib, "fmi2SetupExperiment"))(f->c, fmi2False, 0.0, 0.0, fmi2False, 0.0);
            ((fmi2EnterInitializationModeTYPE *)sym(lib, "fmi2EnterInitializationMode"))(f->c);
        } else if (strcmp(kind, "real") == 0 || strcmp(kind, "int") == 0 || strcmp(kind, "bool") == 0) {
            char name[64];
            unsigned vr;
            double value;
            if (scanf("%63s %u %lf", name, &vr, &value) != 3) return 2;
            Fmu *f = &fmus[find(name)];
            void *lib = f->lib;
            fmi2ValueReference r = vr;
            fmi2Status s;
            if (kind[0] == 'r') {
                s = f->set_real(f->c, &r, 1, &value);
            } else {
                fmi2Integer i = (fmi2Integer)value;
                s = ((fmi2SetIntegerTYPE *)sym(lib, kind[0] == 'i' ? "fmi2SetInteger" : "fmi2SetBoolean"))(f->c, &r, 1,
                                                                                                           &i);
            }
            if (s > fmi2Warning) return 4;
        } else if (strcmp(kind, "conn") == 0) {
            char src[64], dst[64];
            unsigned svr, dvr;
            if (scanf("%63s %u %63s %u", src, &svr, dst, &dvr) != 4) return 2;
            Conn *c = &conns[n_conns++];
            c->src = find(src);
            c->dst = find(dst);
            c->src_slot = (int)slot(fmus[c->src].out_vr, &fmus[c->src].n_out, svr);
            c->dst_slot = (int)slot(fmus[c->dst].in_vr, &fmus[c->dst].n_in, dvr);
        } else if (strcmp(kind, "run") == 0) {
            if (scanf("%lf %ld %ld", &h, &warmup, &measure) != 3) return 2;
        }
    }
    for (int i = 0; i < n_fmus; i++)
        if (((fmi2ExitInitializationModeTYPE *)sym(fmus[i].lib, "fmi2ExitInitializationMode"))(fmus[i].c) > fmi2Warning)
            return 5;
    for (int i = 0; i < n_fmus; i++)  /* the outputs after initialisation */
        if (fmus[i].n_out) fmus[i].get_real(fmus[i].c, fmus[i].out_vr, fmus[i].n_out, fmus[i].out);
    long k = 0;
    for (; k < warmup; k++)
        if (step((double)k * h, h)) return 6;
    double c0 = cpu_seconds();
    for (; k < warmup + measure; k++)
        if (step((double)k * h, h)) return 6;
    double cpu = cpu_seconds() - c0;
    printf("us_per_step %.6f\n", 1e6 * cpu / (double)(measure > 0 ? measure : 1));
    return 0;
}
