/* The master's stepping loop in C: the steps of orchestrator/cosim/master.py's CoSimulation._step_loop,
 * for co-simulation participants whose signals are all Real (FMI 2.0 Real, FMI 3.0 Float64).
 *
 * Built at first use with the system C compiler and loaded with ctypes.PyDLL: the loop is entered with the
 * GIL held, and lets it go while the FMUs compute, as FMPy's ctypes calls do on the Python path (so a
 * PythonFMU FMU takes it for its own Python as ever, and another thread runs meanwhile: the second signal's
 * watchdog saves the rows while an FMU hangs in fmi2DoStep).  The four functions of the Python C API this
 * file calls are passed in as pointers: it includes no Python header.  Python prepares everything
 * (orchestrator/cosim/compiled_loop.py): the FMUs are loaded, instantiated and initialised by FMPy, the
 * bus, the input buffers and the recorder are the master's own numpy and ctypes arrays, and every message
 * is written by the same Python code as on the Python path, from what this loop reports.
 *
 * The arithmetic is the Python loop's, operation by operation (a copy, then * gain, then + offset; the
 * time t0 + k h), compiled without contraction into fused multiply-adds (-ffp-contract=off), so that
 * both loops give the same bits.
 */
#include <math.h>
#include <stddef.h>
#include <stdint.h>

#define IQV_EXPORT __attribute__((visibility("default")))

/* the FMI 2.0 and 3.0 prototypes used here (fmi2Boolean is an int, fmi3Boolean a C bool) */
typedef int (*fmi2DoStepFn)(void *c, double t, double h, int no_set_prior);
typedef int (*fmi2RealFn)(void *c, const unsigned int *vr, size_t nvr, double *values);
typedef int (*fmi3DoStepFn)(void *c, double t, double h, _Bool no_set_prior, _Bool *event_needed,
                            _Bool *terminate, _Bool *early_return, double *last_time);
typedef int (*fmi3Float64Fn)(void *c, const unsigned int *vr, size_t nvr, double *values, size_t n_values);

/* the functions of the Python C API the loop calls (the first two with the GIL held: ctypes.PyDLL) */
typedef int (*CheckSignalsFn)(void);
typedef ptrdiff_t (*ListSizeFn)(void *list);
typedef void *(*SaveThreadFn)(void);          /* PyEval_SaveThread: lets the GIL go */
typedef void (*RestoreThreadFn)(void *state); /* PyEval_RestoreThread: takes it back */

enum { IQV_FMI2 = 2, IQV_FMI3 = 3 };
enum { IQV_OP_SET = 0, IQV_OP_STEP = 1, IQV_OP_GET = 2 };
enum { IQV_STOP_NONE = 0, IQV_STOP_TRUE, IQV_STOP_LT, IQV_STOP_LE, IQV_STOP_GT, IQV_STOP_GE, IQV_STOP_EQ,
       IQV_STOP_NE };
/* what iqv_run returns */
enum { IQV_CHUNK_DONE = 0, IQV_COMPLETED, IQV_DIVERGED, IQV_STOPPED, IQV_INTERRUPTED, IQV_CALL_FAILED,
       IQV_PYTHON_ERROR };

typedef struct {
    int32_t fmi;              /* IQV_FMI2 or IQV_FMI3 */
    int32_t scaled;           /* 1: the inputs get * gain + offset after the copy */
    void *instance;
    void *do_step;
    void *get;                /* fmi2GetReal / fmi3GetFloat64, or NULL when nothing is read */
    const unsigned int *get_vr;
    int64_t n_get;
    double *get_dst;          /* the component's slice of the bus */
    void *set;                /* fmi2SetReal / fmi3SetFloat64, or NULL when no input is connected */
    const unsigned int *set_vr;
    int64_t n_set;
    double *set_buf;
    const int64_t *set_src;   /* bus index of each input's source */
    const double *gain;
    const double *offset;
} IqvComponent;

typedef struct {
    IqvComponent *comp;       /* in stepping order */
    int64_t n_comp;
    int64_t record_after;     /* Gauss-Seidel: row k is recorded after the first record_after components */
    int64_t gauss_seidel;
    int64_t n_steps;
    double t0, h;
    double *bus;
    const int64_t *record_index;
    int64_t n_record;
    double *rows;             /* (n_steps + 1) x n_record, row-major */
    /* the user's stop condition on a bus value: op(factor * bus[i] + offset, value) */
    int64_t stop_op, stop_index;
    double stop_factor, stop_offset, stop_value;
    /* signals: Python's handlers run in PyErr_CheckSignals (main thread); a non-empty PENDING list stops */
    void *check_signals;
    void *list_size;
    void *pending;
    /* the GIL, let go around the FMU calls of each step (NULL: kept; only benchmarks/bench_engines.py's
     * comparison of the two asks for that) */
    void *save_thread;
    void *restore_thread;
    /* out: where the loop stopped */
    int64_t k;                /* the step it was in */
    int64_t recorded;         /* rows recorded */
    int64_t failed_comp, failed_op, status;
    int64_t terminate;        /* FMI 3: terminateSimulation of the step that stopped the loop */
    double last_time;         /* FMI 3: lastSuccessfulTime of that step */
} IqvLoop;

static int write_inputs(IqvLoop *L, IqvComponent *c)
{
    if (c->set == NULL) return 0;
    const double *bus = L->bus;
    double *buf = c->set_buf;
    for (int64_t i = 0; i < c->n_set; i++) buf[i] = bus[c->set_src[i]];
    if (c->scaled) {
        for (int64_t i = 0; i < c->n_set; i++) buf[i] = buf[i] * c->gain[i];
        for (int64_t i = 0; i < c->n_set; i++) buf[i] = buf[i] + c->offset[i];
    }
    if (c->fmi == IQV_FMI2)
        return ((fmi2RealFn)c->set)(c->instance, c->set_vr, (size_t)c->n_set, buf);
    return ((fmi3Float64Fn)c->set)(c->instance, c->set_vr, (size_t)c->n_set, buf, (size_t)c->n_set);
}

static int read_outputs(IqvComponent *c)
{
    if (c->get == NULL) return 0;
    if (c->fmi == IQV_FMI2)
        return ((fmi2RealFn)c->get)(c->instance, c->get_vr, (size_t)c->n_get, c->get_dst);
    return ((fmi3Float64Fn)c->get)(c->instance, c->get_vr, (size_t)c->n_get, c->get_dst, (size_t)c->n_get);
}

/* 0 when the step went through; else the loop stops (status > 1, or an FMI 3 terminate request) */
static int do_step(IqvLoop *L, IqvComponent *c, double t)
{
    if (c->fmi == IQV_FMI2) {
        int status = ((fmi2DoStepFn)c->do_step)(c->instance, t, L->h, 1);
        L->status = status;
        return status > 1;
    }
    _Bool event = 0, terminate = 0, early = 0;
    double last = 0.0;
    int status = ((fmi3DoStepFn)c->do_step)(c->instance, t, L->h, 1, &event, &terminate, &early, &last);
    L->status = status;
    L->terminate = terminate;
    L->last_time = last;
    return status > 1 || terminate;
}

static int failed(IqvLoop *L, int64_t comp, int64_t op, int status)
{
    L->failed_comp = comp;
    L->failed_op = op;
    if (op != IQV_OP_STEP) L->status = status;
    return IQV_CALL_FAILED;
}

static void record(IqvLoop *L, int64_t row)
{
    double *dst = L->rows + row * L->n_record;
    const double *bus = L->bus;
    for (int64_t j = 0; j < L->n_record; j++) dst[j] = bus[L->record_index[j]];
}

/* components [a, b) in order: write, step, read */
static int steps(IqvLoop *L, int64_t a, int64_t b, double t)
{
    for (int64_t i = a; i < b; i++) {
        IqvComponent *c = &L->comp[i];
        int s = write_inputs(L, c);
        if (s > 1) return failed(L, i, IQV_OP_SET, s);
        if (do_step(L, c, t)) return failed(L, i, IQV_OP_STEP, 0);
        s = read_outputs(c);
        if (s > 1) return failed(L, i, IQV_OP_GET, s);
    }
    return 0;
}

static int write_all(IqvLoop *L)
{
    for (int64_t i = 0; i < L->n_comp; i++) {
        int s = write_inputs(L, &L->comp[i]);
        if (s > 1) return failed(L, i, IQV_OP_SET, s);
    }
    return 0;
}

static int stop_holds(const IqvLoop *L)
{
    double x = L->stop_factor * L->bus[L->stop_index] + L->stop_offset;
    switch (L->stop_op) {
    case IQV_STOP_TRUE: return x != 0.0;   /* Python's bool(x): NaN is true */
    case IQV_STOP_LT: return x < L->stop_value;
    case IQV_STOP_LE: return x <= L->stop_value;
    case IQV_STOP_GT: return x > L->stop_value;
    case IQV_STOP_GE: return x >= L->stop_value;
    case IQV_STOP_EQ: return x == L->stop_value;
    case IQV_STOP_NE: return x != L->stop_value;
    default: return 0;
    }
}

/* the last row after a stop at t_(k+1): the Jacobi ordering writes the inputs first, as at t_final */
static int close_step(IqvLoop *L, int64_t row)
{
    if (!L->gauss_seidel) {
        int r = write_all(L);
        if (r) return r;
    }
    record(L, row);
    L->recorded = row + 1;
    return 0;
}

/* step k (every FMU call of it and its row) */
static int step_k(IqvLoop *L, int64_t k)
{
    const int64_t n_comp = L->n_comp, pre = L->record_after;
    const double t = L->t0 + (double)k * L->h;
    int r;
    L->k = k;
    if (L->gauss_seidel) {
        r = steps(L, 0, pre, t);
        if (r) return r;
        record(L, k);
        L->recorded = k + 1;
        return steps(L, pre, n_comp, t);
    }
    record(L, k);
    L->recorded = k + 1;
    r = write_all(L);
    if (r) return r;
    for (int64_t i = 0; i < n_comp; i++) {
        IqvComponent *c = &L->comp[i];
        if (do_step(L, c, t)) return failed(L, i, IQV_OP_STEP, 0);
        int s = read_outputs(c);
        if (s > 1) return failed(L, i, IQV_OP_GET, s);
    }
    return 0;
}

/* close_step without the GIL (the Jacobi ordering calls the FMUs' setters in it) */
static int close_step_released(IqvLoop *L, int64_t row)
{
    if (L->save_thread == NULL) return close_step(L, row);
    void *state = ((SaveThreadFn)L->save_thread)();
    int r = close_step(L, row);
    ((RestoreThreadFn)L->restore_thread)(state);
    return r;
}

/* Steps k_begin .. k_end - 1 (and the last row when k_end is n_steps); returns an IQV_* code.  Entered and
 * left with the GIL held; each step runs without it. */
IQV_EXPORT int iqv_run(IqvLoop *L, int64_t k_begin, int64_t k_end)
{
    const CheckSignalsFn check_signals = (CheckSignalsFn)L->check_signals;
    const ListSizeFn list_size = (ListSizeFn)L->list_size;
    const SaveThreadFn save_thread = (SaveThreadFn)L->save_thread;
    const RestoreThreadFn restore_thread = (RestoreThreadFn)L->restore_thread;
    for (int64_t k = k_begin; k < k_end; k++) {
        void *state = save_thread != NULL ? save_thread() : NULL;
        int r = step_k(L, k);
        if (restore_thread != NULL) restore_thread(state);
        if (r) return r;
        const double *row = L->rows + k * L->n_record;
        for (int64_t j = 0; j < L->n_record; j++)
            if (!isfinite(row[j])) return IQV_DIVERGED;
        if (L->stop_op != IQV_STOP_NONE && stop_holds(L)) {
            r = close_step_released(L, k + 1);
            return r ? r : IQV_STOPPED;
        }
        if (check_signals() < 0) return IQV_PYTHON_ERROR;  /* a handler raised: ctypes.PyDLL raises it */
        if (list_size(L->pending) > 0) {
            r = close_step_released(L, k + 1);
            return r ? r : IQV_INTERRUPTED;
        }
    }
    if (k_end < L->n_steps) return IQV_CHUNK_DONE;
    L->k = L->n_steps;
    int r = close_step_released(L, L->n_steps);
    return r ? r : IQV_COMPLETED;
}

/* the size of the structures, for the Python side to check its ctypes layout against */
IQV_EXPORT int64_t iqv_sizes(int64_t which)
{
    return which == 0 ? (int64_t)sizeof(IqvComponent) : (int64_t)sizeof(IqvLoop);
}
