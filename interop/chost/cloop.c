/*
 * cloop.c -- a closed-loop FMI 2.0 co-simulation host in C, the way common importers run FMUs: dlopen each
 * FMU's binary, instantiate, set up, initialise, step, terminate, free, dlclose, exit.  It runs several FMUs
 * wired output -> input at a fixed communication step with the same Gauss-Seidel scheme as our master
 * (orchestrator/cosim/master.py), so that its results can be compared with the master's bit for bit.
 * Driven by interop/chost/cloop.py, which writes the plan (FMUs, parameters, connections) as a text file.
 *
 * usage: cloop PLAN_FILE
 *
 * The plan, one item per line (values as C99 hex floats, so they arrive exact):
 *   fmu NAME LIBRARY GUID RESOURCE_URI      a component; the lines' order is the stepping order
 *   real NAME VR VALUE                      a Real parameter or input start value, set after fmi2SetupExperiment
 *   int NAME VR VALUE                       the same for an Integer
 *   out NAME VR                             an output of NAME on the bus (read after NAME steps; the bus index
 *                                           is the line's position among the out lines)
 *   conn NAME VR BUS GAIN OFFSET            input VR of NAME = GAIN * bus[BUS] + OFFSET (copied when GAIN is 1
 *                                           and OFFSET 0 in the loop, as the master does)
 *   record BUS                              a recorded column
 *   run T0 T_FINAL H N_STEPS RECORD_AFTER REPEATS
 *
 * The life cycle is the master's: every FMU instantiated (fmi2SetupExperiment t0, t_final), its values set,
 * fmi2EnterInitializationMode for all, each connected input set from its source's initial output (GAIN * v +
 * OFFSET), fmi2ExitInitializationMode for all, the outputs read.  Step k (t = t0 + k h): each component in
 * order sets its inputs from the bus, steps, reads its outputs; row k is recorded after the first
 * RECORD_AFTER components have stepped; the last row after the last step.  REPEATS runs of the whole life
 * cycle (each a fresh instance of every FMU; the libraries stay loaded between them) give the best time.
 *
 * Output (stdout): the rows of the last run, the recorded columns as %a, one row per line; then
 * "# us_per_step WALL CPU" (best of the runs: the loop only, wall and process CPU time per step).  FMU log
 * messages go to stderr.  Exit status 0 on success, 2 on a bad plan, 3 when an FMI call fails or a library
 * cannot be loaded.  Every library is dlclose()d before the exit.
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
#define MAX_VALUES 512
#define MAX_BUS 1024
#define MAX_LINE 4096

static const char *const STATUS[] = {"ok", "warning", "discard", "error", "fatal", "pending"};

typedef struct {
    char name[64];
    void *lib;
    fmi2Component c;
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
    char guid[128];
    char resources[MAX_LINE];
    /* values set before initialisation */
    fmi2ValueReference real_vr[MAX_VALUES], int_vr[MAX_VALUES];
    fmi2Real real_val[MAX_VALUES];
    fmi2Integer int_val[MAX_VALUES];
    size_t n_real, n_int;
    /* outputs: bus[out_first .. out_first + n_out) */
    fmi2ValueReference out_vr[MAX_VALUES];
    size_t out_first, n_out;
    /* inputs: vr <- gain * bus[src] + offset */
    fmi2ValueReference in_vr[MAX_VALUES];
    size_t in_src[MAX_VALUES];
    double in_gain[MAX_VALUES], in_offset[MAX_VALUES];
    fmi2Real in_buf[MAX_VALUES];
    size_t n_in;
    int plain;  /* every gain 1 and offset 0: inputs are copied */
} Component;

static Component fmus[MAX_FMUS];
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

static const fmi2CallbackFunctions callbacks = {logger, calloc, free, NULL, NULL};   /* valid for every instance */
static size_t n_fmus;
static double bus[MAX_BUS];
static size_t n_bus;
static size_t record[MAX_BUS], n_record;

static int bad_plan(int line, const char *what)
{
    fprintf(stderr, "cloop: plan line %d: %s\n", line, what);
    return 2;
}

static Component *find(const char *name)
{
    size_t i;
    for (i = 0; i < n_fmus; i++)
        if (strcmp(fmus[i].name, name) == 0) return &fmus[i];
    return NULL;
}

static void *sym(Component *f, const char *name, int *ok)
{
    void *p = dlsym(f->lib, name);
    if (p == NULL) {
        fprintf(stderr, "cloop: %s: symbol %s not found\n", f->name, name);
        *ok = 0;
    }
    return p;
}

static int load(Component *f, const char *library)
{
    int ok = 1;
    f->lib = dlopen(library, RTLD_NOW | RTLD_LOCAL);
    if (f->lib == NULL) {
        const char *err = dlerror();
        fprintf(stderr, "cloop: cannot load %s: %s\n", library, err ? err : "?");
        return 0;
    }
    f->Instantiate = (fmi2InstantiateTYPE *)sym(f, "fmi2Instantiate", &ok);
    f->FreeInstance = (fmi2FreeInstanceTYPE *)sym(f, "fmi2FreeInstance", &ok);
    f->SetupExperiment = (fmi2SetupExperimentTYPE *)sym(f, "fmi2SetupExperiment", &ok);
    f->EnterInit = (fmi2EnterInitializationModeTYPE *)sym(f, "fmi2EnterInitializationMode", &ok);
    f->ExitInit = (fmi2ExitInitializationModeTYPE *)sym(f, "fmi2ExitInitializationMode", &ok);
    f->Terminate = (fmi2TerminateTYPE *)sym(f, "fmi2Terminate", &ok);
    f->SetReal = (fmi2SetRealTYPE *)sym(f, "fmi2SetReal", &ok);
    f->SetInteger = (fmi2SetIntegerTYPE *)sym(f, "fmi2SetInteger", &ok);
    f->GetReal = (fmi2GetRealTYPE *)sym(f, "fmi2GetReal", &ok);
    f->DoStep = (fmi2DoStepTYPE *)sym(f, "fmi2DoStep", &ok);
    return ok;
}

static int failed(const Component *f, const char *what, fmi2Status s)
{
    if (s <= fmi2Warning) return 0;
    fprintf(stderr, "cloop: %s: %s returned %s\n", f->name, what, (s >= 0 && s <= 5) ? STATUS[s] : "?");
    return 1;
}

#define CALL(f, call, what) do { if (failed((f), (what), (call))) return 0; } while (0)

static int set_inputs(Component *f)
{
    size_t j;
    if (f->n_in == 0) return 1;
    if (f->plain) {
        for (j = 0; j < f->n_in; j++) f->in_buf[j] = bus[f->in_src[j]];
    } else {
        for (j = 0; j < f->n_in; j++) f->in_buf[j] = f->in_gain[j] * bus[f->in_src[j]] + f->in_offset[j];
    }
    CALL(f, f->SetReal(f->c, f->in_vr, f->n_in, f->in_buf), "fmi2SetReal(inputs)");
    return 1;
}

static int get_outputs(Component *f)
{
    if (f->n_out) CALL(f, f->GetReal(f->c, f->out_vr, f->n_out, bus + f->out_first), "fmi2GetReal");
    return 1;
}

static void take_row(double *row)
{
    size_t j;
    for (j = 0; j < n_record; j++) row[j] = bus[record[j]];
}

static double seconds(clockid_t clock)
{
    struct timespec ts;
    clock_gettime(clock, &ts);
    return ts.tv_sec + ts.tv_nsec * 1e-9;
}

static void free_all(void)
{
    size_t i;
    for (i = 0; i < n_fmus; i++) {
        if (fmus[i].c != NULL) {
            fmus[i].Terminate(fmus[i].c);
            fmus[i].FreeInstance(fmus[i].c);
            fmus[i].c = NULL;
        }
    }
}

/* One life cycle; rows receives N_STEPS + 1 rows.  Returns 1 on success. */
static int run_once(double t0, double t_final, double h, long n_steps, size_t record_after, double *rows,
                    double *wall, double *cpu)
{
    size_t i, j;
    long k;
    double w0, c0;
    for (i = 0; i < n_fmus; i++) {
        Component *f = &fmus[i];
        f->c = f->Instantiate(f->name, fmi2CoSimulation, f->guid, f->resources, &callbacks, fmi2False, fmi2False);
        if (f->c == NULL) {
            fprintf(stderr, "cloop: %s: fmi2Instantiate failed\n", f->name);
            return 0;
        }
        CALL(f, f->SetupExperiment(f->c, fmi2False, 0.0, t0, fmi2True, t_final), "fmi2SetupExperiment");
        if (f->n_real) CALL(f, f->SetReal(f->c, f->real_vr, f->n_real, f->real_val), "fmi2SetReal(parameters)");
        if (f->n_int) CALL(f, f->SetInteger(f->c, f->int_vr, f->n_int, f->int_val), "fmi2SetInteger(parameters)");
    }
    for (i = 0; i < n_fmus; i++) CALL(&fmus[i], fmus[i].EnterInit(fmus[i].c), "fmi2EnterInitializationMode");
    for (i = 0; i < n_fmus; i++)
        if (!get_outputs(&fmus[i])) return 0;
    for (i = 0; i < n_fmus; i++) {   /* each input from its source's initial output, as gain * v + offset */
        Component *f = &fmus[i];
        for (j = 0; j < f->n_in; j++) f->in_buf[j] = f->in_gain[j] * bus[f->in_src[j]] + f->in_offset[j];
        if (f->n_in) CALL(f, f->SetReal(f->c, f->in_vr, f->n_in, f->in_buf), "fmi2SetReal(initial inputs)");
        if (!get_outputs(f)) return 0;   /* what the next component reads */
    }
    for (i = 0; i < n_fmus; i++) CALL(&fmus[i], fmus[i].ExitInit(fmus[i].c), "fmi2ExitInitializationMode");
    for (i = 0; i < n_fmus; i++)
        if (!get_outputs(&fmus[i])) return 0;
    w0 = seconds(CLOCK_MONOTONIC);
    c0 = seconds(CLOCK_PROCESS_CPUTIME_ID);
    for (k = 0; k < n_steps; k++) {
        double t = t0 + k * h;
        for (i = 0; i < n_fmus; i++) {
            Component *f = &fmus[i];
            if (i == record_after) take_row(rows + (size_t)k * n_record);
            if (!set_inputs(f)) return 0;
            CALL(f, f->DoStep(f->c, t, h, fmi2True), "fmi2DoStep");
            if (!get_outputs(f)) return 0;
        }
        if (record_after >= n_fmus) take_row(rows + (size_t)k * n_record);
    }
    take_row(rows + (size_t)n_steps * n_record);
    *wall = (seconds(CLOCK_MONOTONIC) - w0) / (n_steps ? n_steps : 1);
    *cpu = (seconds(CLOCK_PROCESS_CPUTIME_ID) - c0) / (n_steps ? n_steps : 1);
    free_all();
    return 1;
}

int main(int argc, char **argv)
{
    static char line[MAX_LINE];
    char a[MAX_LINE], b[MAX_LINE], c[MAX_LINE], d[MAX_LINE];
    double t0 = 0.0, t_final = 0.0, h = 0.0, best_wall = 1e300, best_cpu = 1e300, wall, cpu;
    long n_steps = -1, repeats = 1, r, k;
    size_t record_after = 0, i, j;
    int lineno = 0, status = 0;
    double *rows;
    FILE *plan;

    if (argc != 2) {
        fprintf(stderr, "usage: cloop PLAN_FILE\n");
        return 2;
    }
    plan = fopen(argv[1], "r");
    if (plan == NULL) {
        fprintf(stderr, "cloop: cannot open %s\n", argv[1]);
        return 2;
    }
    while (fgets(line, sizeof line, plan) != NULL) {
        Component *f;
        unsigned long vr;
        double v, gain, offset;
        long iv;
        size_t src;
        lineno++;
        if (line[0] == '\n' || line[0] == '#') continue;
        if (sscanf(line, "fmu %63s %4095s %127s %4095s", a, b, c, d) == 4) {
            if (n_fmus >= MAX_FMUS || find(a) != NULL) return bad_plan(lineno, "too many FMUs or a repeated name");
            f = &fmus[n_fmus++];
            strcpy(f->name, a);
            strcpy(f->guid, c);
            strcpy(f->resources, d);
            if (!load(f, b)) return 3;
        } else if (sscanf(line, "real %63s %lu %lf", a, &vr, &v) == 3) {
            if ((f = find(a)) == NULL || f->n_real >= MAX_VALUES) return bad_plan(lineno, "unknown FMU");
            f->real_vr[f->n_real] = (fmi2ValueReference)vr;
            f->real_val[f->n_real++] = v;
        } else if (sscanf(line, "int %63s %lu %ld", a, &vr, &iv) == 3) {
            if ((f = find(a)) == NULL || f->n_int >= MAX_VALUES) return bad_plan(lineno, "unknown FMU");
            f->int_vr[f->n_int] = (fmi2ValueReference)vr;
            f->int_val[f->n_int++] = (fmi2Integer)iv;
        } else if (sscanf(line, "out %63s %lu", a, &vr) == 2) {
            if ((f = find(a)) == NULL || n_bus >= MAX_BUS) return bad_plan(lineno, "unknown FMU or bus full");
            if (f->n_out == 0) f->out_first = n_bus;
            else if (f->out_first + f->n_out != n_bus) return bad_plan(lineno, "an FMU's outputs must be adjacent");
            f->out_vr[f->n_out++] = (fmi2ValueReference)vr;
            n_bus++;
        } else if (sscanf(line, "conn %63s %lu %zu %lf %lf", a, &vr, &src, &gain, &offset) == 5) {
            if ((f = find(a)) == NULL || src >= n_bus || f->n_in >= MAX_VALUES)
                return bad_plan(lineno, "unknown FMU or bus index");
            f->in_vr[f->n_in] = (fmi2ValueReference)vr;
            f->in_src[f->n_in] = src;
            f->in_gain[f->n_in] = gain;
            f->in_offset[f->n_in++] = offset;
        } else if (sscanf(line, "record %zu", &src) == 1) {
            if (src >= n_bus || n_record >= MAX_BUS) return bad_plan(lineno, "bad bus index");
            record[n_record++] = src;
        } else if (sscanf(line, "run %lf %lf %lf %ld %zu %ld", &t0, &t_final, &h, &n_steps, &record_after,
                          &repeats) == 6) {
            if (n_steps < 0 || !(h > 0.0) || repeats < 1) return bad_plan(lineno, "bad run line");
        } else {
            return bad_plan(lineno, "not understood");
        }
    }
    fclose(plan);
    if (n_steps < 0 || n_fmus == 0) return bad_plan(lineno, "no run line or no FMU");
    for (i = 0; i < n_fmus; i++) {
        fmus[i].plain = 1;
        for (j = 0; j < fmus[i].n_in; j++)
            if (fmus[i].in_gain[j] != 1.0 || fmus[i].in_offset[j] != 0.0) fmus[i].plain = 0;
    }
    rows = (double *)calloc((size_t)(n_steps + 1) * (n_record ? n_record : 1), sizeof *rows);
    if (rows == NULL) return bad_plan(lineno, "out of memory");
    for (r = 0; r < repeats; r++) {
        if (!run_once(t0, t_final, h, n_steps, record_after, rows, &wall, &cpu)) {
            status = 3;
            break;
        }
        if (wall < best_wall) best_wall = wall;
        if (cpu < best_cpu) best_cpu = cpu;
    }
    if (status == 0) {
        for (k = 0; k <= n_steps; k++) {
            for (j = 0; j < n_record; j++) printf(j ? " %a" : "%a", rows[(size_t)k * n_record + j]);
            putchar('\n');
        }
        printf("# us_per_step %.4f %.4f\n", best_wall * 1e6, best_cpu * 1e6);
    }
    fflush(stdout);
    free(rows);
    free_all();   /* after a failed call: what was instantiated is freed too */
    for (i = 0; i < n_fmus; i++) dlclose(fmus[i].lib);
    return status;
}
