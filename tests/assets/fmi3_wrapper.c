/* FMI 3.0 Model Exchange and Co-Simulation wrapper around one test model (compiled with
 * -DMODEL_FILE='"model_x.h"' -DMODEL_GUID='"{...}"'); the model description says which interfaces
 * the FMU offers.  Every FMI 3.0 function is exported; the ones the models do not need return an error. */
#include <stdio.h>
#include <stdlib.h>
#include "fmi3Functions.h"
#include "iqv_model.h"
#include MODEL_FILE
#define IQV_MODEL_GENERIC
#include "iqv_model.h"

typedef enum { M_INSTANTIATED, M_INITIALIZATION, M_EVENT, M_CONTINUOUS, M_STEP, M_TERMINATED } Mode;

typedef struct {
    ModelData m;
    Mode mode;
    int cs;
    fmi3InstanceEnvironment env;
    fmi3LogMessageCallback log;
} Instance;

typedef struct {
    ModelData m;
    Mode mode;
} State;

#define UNUSED(x) (void)(x)

static fmi3Status fail(fmi3Instance c, const char *msg)
{
    Instance *s = (Instance *)c;
    if (s != NULL && s->log != NULL) s->log(s->env, fmi3Error, "logStatusError", msg);
    return fmi3Error;
}

const char *fmi3GetVersion(void) { return fmi3Version; }

fmi3Status fmi3SetDebugLogging(fmi3Instance c, fmi3Boolean on, size_t n, const fmi3String cat[])
{
    UNUSED(c); UNUSED(on); UNUSED(n); UNUSED(cat);
    return fmi3OK;
}

static fmi3Instance instantiate(fmi3String token, int cs, fmi3InstanceEnvironment env, fmi3LogMessageCallback log)
{
    if (token == NULL || strcmp(token, MODEL_GUID) != 0) {
        if (log != NULL) log(env, fmi3Error, "logStatusError", "wrong instantiationToken");
        return NULL;
    }
    Instance *s = (Instance *)calloc(1, sizeof(Instance));
    if (s == NULL) return NULL;
    s->cs = cs;
    s->env = env;
    s->log = log;
    model_init(&s->m, 0.0);
    s->mode = M_INSTANTIATED;
    return s;
}

fmi3Instance fmi3InstantiateModelExchange(fmi3String name, fmi3String token, fmi3String resources, fmi3Boolean visible,
                                          fmi3Boolean logging, fmi3InstanceEnvironment env, fmi3LogMessageCallback log)
{
    UNUSED(name); UNUSED(resources); UNUSED(visible); UNUSED(logging);
    return instantiate(token, 0, env, log);
}

fmi3Instance fmi3InstantiateCoSimulation(fmi3String name, fmi3String token, fmi3String resources, fmi3Boolean visible,
                                         fmi3Boolean logging, fmi3Boolean eventModeUsed, fmi3Boolean earlyReturn,
                                         const fmi3ValueReference required[], size_t nRequired,
                                         fmi3InstanceEnvironment env, fmi3LogMessageCallback log,
                                         fmi3IntermediateUpdateCallback update)
{
    UNUSED(name); UNUSED(resources); UNUSED(visible); UNUSED(logging); UNUSED(earlyReturn); UNUSED(required);
    UNUSED(nRequired); UNUSED(update);
    if (eventModeUsed) {
        if (log != NULL) log(env, fmi3Error, "logStatusError", "event mode in co-simulation is not supported");
        return NULL;
    }
    return instantiate(token, 1, env, log);
}

fmi3Instance fmi3InstantiateScheduledExecution(fmi3String name, fmi3String token, fmi3String resources,
                                               fmi3Boolean visible, fmi3Boolean logging, fmi3InstanceEnvironment env,
                                               fmi3LogMessageCallback log, fmi3ClockUpdateCallback clock,
                                               fmi3LockPreemptionCallback lock, fmi3UnlockPreemptionCallback unlock)
{
    UNUSED(name); UNUSED(token); UNUSED(resources); UNUSED(visible); UNUSED(logging); UNUSED(clock);
    UNUSED(lock); UNUSED(unlock);
    if (log != NULL) log(env, fmi3Error, "logStatusError", "scheduled execution is not supported");
    return NULL;
}

void fmi3FreeInstance(fmi3Instance c) { free(c); }

fmi3Status fmi3EnterInitializationMode(fmi3Instance c, fmi3Boolean tolDefined, fmi3Float64 tol, fmi3Float64 start,
                                       fmi3Boolean stopDefined, fmi3Float64 stop)
{
    UNUSED(tolDefined); UNUSED(tol); UNUSED(stopDefined); UNUSED(stop);
    Instance *s = (Instance *)c;
    if (s == NULL) return fmi3Error;
    s->m.time = start;
    s->mode = M_INITIALIZATION;
    return fmi3OK;
}

fmi3Status fmi3ExitInitializationMode(fmi3Instance c)
{
    Instance *s = (Instance *)c;
    if (s == NULL) return fmi3Error;
    const char *why = model_check(s->m.v);
    if (why != NULL) return fail(c, why);
    model_event(&s->m);
    model_outputs(&s->m);
    s->mode = s->cs ? M_STEP : M_EVENT;
    return fmi3OK;
}

fmi3Status fmi3EnterEventMode(fmi3Instance c)
{
    Instance *s = (Instance *)c;
    if (s == NULL || s->cs) return fail(c, "fmi3EnterEventMode: not a Model Exchange instance");
    s->mode = M_EVENT;
    return fmi3OK;
}

fmi3Status fmi3Terminate(fmi3Instance c)
{
    Instance *s = (Instance *)c;
    if (s == NULL) return fmi3Error;
    s->mode = M_TERMINATED;
    return fmi3OK;
}

fmi3Status fmi3Reset(fmi3Instance c)
{
    Instance *s = (Instance *)c;
    if (s == NULL) return fmi3Error;
    model_init(&s->m, 0.0);
    s->mode = M_INSTANTIATED;
    return fmi3OK;
}

fmi3Status fmi3GetFloat64(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr, fmi3Float64 values[],
                          size_t n)
{
    Instance *s = (Instance *)c;
    if (s == NULL || n != nvr) return fail(c, "fmi3GetFloat64: arrays are not supported");
    model_outputs(&s->m);
    for (size_t i = 0; i < nvr; i++) {
        if (vr[i] > VR_COMPLETED_STEPS) return fail(c, "unknown value reference");
        values[i] = vr[i] == VR_TIME ? s->m.time : s->m.v[vr[i]];
    }
    return fmi3OK;
}

fmi3Status fmi3SetFloat64(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr, const fmi3Float64 values[],
                          size_t n)
{
    Instance *s = (Instance *)c;
    if (s == NULL || n != nvr) return fail(c, "fmi3SetFloat64: arrays are not supported");
    for (size_t i = 0; i < nvr; i++) {
        if (vr[i] >= MODEL_NV || vr[i] == VR_TIME) return fail(c, "value reference cannot be set");
        if (!isfinite(values[i])) return fail(c, "value is not finite");
        s->m.v[vr[i]] = values[i];
    }
    return fmi3OK;
}

#define NO_VARIABLES(NAME, T)                                                                               \
    fmi3Status NAME(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr, T values[], size_t n)        \
    {                                                                                                       \
        UNUSED(vr); UNUSED(values); UNUSED(n);                                                              \
        return nvr == 0 ? fmi3OK : fail(c, "no variables of this type");                                  \
    }
NO_VARIABLES(fmi3GetFloat32, fmi3Float32)
NO_VARIABLES(fmi3GetInt8, fmi3Int8)
NO_VARIABLES(fmi3GetUInt8, fmi3UInt8)
NO_VARIABLES(fmi3GetInt16, fmi3Int16)
NO_VARIABLES(fmi3GetUInt16, fmi3UInt16)
NO_VARIABLES(fmi3GetInt32, fmi3Int32)
NO_VARIABLES(fmi3GetUInt32, fmi3UInt32)
NO_VARIABLES(fmi3GetInt64, fmi3Int64)
NO_VARIABLES(fmi3GetUInt64, fmi3UInt64)
NO_VARIABLES(fmi3GetBoolean, fmi3Boolean)
NO_VARIABLES(fmi3GetString, fmi3String)
NO_VARIABLES(fmi3SetFloat32, const fmi3Float32)
NO_VARIABLES(fmi3SetInt8, const fmi3Int8)
NO_VARIABLES(fmi3SetUInt8, const fmi3UInt8)
NO_VARIABLES(fmi3SetInt16, const fmi3Int16)
NO_VARIABLES(fmi3SetUInt16, const fmi3UInt16)
NO_VARIABLES(fmi3SetInt32, const fmi3Int32)
NO_VARIABLES(fmi3SetUInt32, const fmi3UInt32)
NO_VARIABLES(fmi3SetInt64, const fmi3Int64)
NO_VARIABLES(fmi3SetUInt64, const fmi3UInt64)
NO_VARIABLES(fmi3SetBoolean, const fmi3Boolean)
NO_VARIABLES(fmi3SetString, const fmi3String)

fmi3Status fmi3GetBinary(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr, size_t sizes[],
                         fmi3Binary values[], size_t n)
{
    UNUSED(vr); UNUSED(sizes); UNUSED(values); UNUSED(n);
    return nvr == 0 ? fmi3OK : fail(c, "no Binary variables");
}

fmi3Status fmi3SetBinary(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr, const size_t sizes[],
                         const fmi3Binary values[], size_t n)
{
    UNUSED(vr); UNUSED(sizes); UNUSED(values); UNUSED(n);
    return nvr == 0 ? fmi3OK : fail(c, "no Binary variables");
}

fmi3Status fmi3GetClock(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr, fmi3Clock values[])
{
    UNUSED(vr); UNUSED(values);
    return nvr == 0 ? fmi3OK : fail(c, "no clocks");
}

fmi3Status fmi3SetClock(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr, const fmi3Clock values[])
{
    UNUSED(vr); UNUSED(values);
    return nvr == 0 ? fmi3OK : fail(c, "no clocks");
}

fmi3Status fmi3GetNumberOfVariableDependencies(fmi3Instance c, fmi3ValueReference vr, size_t *n)
{
    UNUSED(vr); UNUSED(n);
    return fail(c, "variable dependencies are not provided");
}

fmi3Status fmi3GetVariableDependencies(fmi3Instance c, fmi3ValueReference dep, size_t e1[], fmi3ValueReference ind[],
                                       size_t e2[], fmi3DependencyKind kinds[], size_t n)
{
    UNUSED(dep); UNUSED(e1); UNUSED(ind); UNUSED(e2); UNUSED(kinds); UNUSED(n);
    return fail(c, "variable dependencies are not provided");
}

fmi3Status fmi3GetFMUState(fmi3Instance c, fmi3FMUState *state)
{
    Instance *s = (Instance *)c;
    if (s == NULL) return fmi3Error;
    State *st = *state != NULL ? (State *)*state : (State *)calloc(1, sizeof(State));
    if (st == NULL) return fmi3Error;
    st->m = s->m;
    st->mode = s->mode;
    *state = st;
    return fmi3OK;
}

fmi3Status fmi3SetFMUState(fmi3Instance c, fmi3FMUState state)
{
    Instance *s = (Instance *)c;
    if (s == NULL || state == NULL) return fmi3Error;
    s->m = ((State *)state)->m;
    return fmi3OK;
}

fmi3Status fmi3FreeFMUState(fmi3Instance c, fmi3FMUState *state)
{
    UNUSED(c);
    if (state != NULL) {
        free(*state);
        *state = NULL;
    }
    return fmi3OK;
}

fmi3Status fmi3SerializedFMUStateSize(fmi3Instance c, fmi3FMUState state, size_t *size)
{
    UNUSED(c); UNUSED(state);
    *size = sizeof(State);
    return fmi3OK;
}

fmi3Status fmi3SerializeFMUState(fmi3Instance c, fmi3FMUState state, fmi3Byte bytes[], size_t size)
{
    if (state == NULL || size != sizeof(State)) return fail(c, "bad state buffer");
    memcpy(bytes, state, sizeof(State));
    return fmi3OK;
}

fmi3Status fmi3DeserializeFMUState(fmi3Instance c, const fmi3Byte bytes[], size_t size, fmi3FMUState *state)
{
    if (size != sizeof(State)) return fail(c, "serialized state has the wrong size");
    State *st = (State *)calloc(1, sizeof(State));
    if (st == NULL) return fmi3Error;
    memcpy(st, bytes, sizeof(State));
    *state = st;
    return fmi3OK;
}

#define NO_DERIVATIVES(NAME)                                                                                 \
    fmi3Status NAME(fmi3Instance c, const fmi3ValueReference u[], size_t nu, const fmi3ValueReference k[],  \
                    size_t nk, const fmi3Float64 seed[], size_t ns, fmi3Float64 sens[], size_t nsens)       \
    {                                                                                                        \
        UNUSED(u); UNUSED(nu); UNUSED(k); UNUSED(nk); UNUSED(seed); UNUSED(ns); UNUSED(sens); UNUSED(nsens); \
        return fail(c, "partial derivatives are not provided");                                             \
    }
NO_DERIVATIVES(fmi3GetDirectionalDerivative)
NO_DERIVATIVES(fmi3GetAdjointDerivative)

fmi3Status fmi3EnterConfigurationMode(fmi3Instance c) { return fail(c, "no structural parameters"); }
fmi3Status fmi3ExitConfigurationMode(fmi3Instance c) { return fail(c, "no structural parameters"); }

fmi3Status fmi3GetIntervalDecimal(fmi3Instance c, const fmi3ValueReference vr[], size_t n, fmi3Float64 iv[],
                                  fmi3IntervalQualifier q[])
{
    UNUSED(vr); UNUSED(n); UNUSED(iv); UNUSED(q);
    return fail(c, "no clocks");
}

fmi3Status fmi3GetIntervalFraction(fmi3Instance c, const fmi3ValueReference vr[], size_t n, fmi3UInt64 cnt[],
                                   fmi3UInt64 res[], fmi3IntervalQualifier q[])
{
    UNUSED(vr); UNUSED(n); UNUSED(cnt); UNUSED(res); UNUSED(q);
    return fail(c, "no clocks");
}

fmi3Status fmi3GetShiftDecimal(fmi3Instance c, const fmi3ValueReference vr[], size_t n, fmi3Float64 sh[])
{
    UNUSED(vr); UNUSED(n); UNUSED(sh);
    return fail(c, "no clocks");
}

fmi3Status fmi3GetShiftFraction(fmi3Instance c, const fmi3ValueReference vr[], size_t n, fmi3UInt64 cnt[],
                                fmi3UInt64 res[])
{
    UNUSED(vr); UNUSED(n); UNUSED(cnt); UNUSED(res);
    return fail(c, "no clocks");
}

fmi3Status fmi3SetIntervalDecimal(fmi3Instance c, const fmi3ValueReference vr[], size_t n, const fmi3Float64 iv[])
{
    UNUSED(vr); UNUSED(n); UNUSED(iv);
    return fail(c, "no clocks");
}

fmi3Status fmi3SetIntervalFraction(fmi3Instance c, const fmi3ValueReference vr[], size_t n, const fmi3UInt64 cnt[],
                                   const fmi3UInt64 res[])
{
    UNUSED(vr); UNUSED(n); UNUSED(cnt); UNUSED(res);
    return fail(c, "no clocks");
}

fmi3Status fmi3SetShiftDecimal(fmi3Instance c, const fmi3ValueReference vr[], size_t n, const fmi3Float64 sh[])
{
    UNUSED(vr); UNUSED(n); UNUSED(sh);
    return fail(c, "no clocks");
}

fmi3Status fmi3SetShiftFraction(fmi3Instance c, const fmi3ValueReference vr[], size_t n, const fmi3UInt64 cnt[],
                                const fmi3UInt64 res[])
{
    UNUSED(vr); UNUSED(n); UNUSED(cnt); UNUSED(res);
    return fail(c, "no clocks");
}

fmi3Status fmi3EvaluateDiscreteStates(fmi3Instance c) { return fail(c, "no clocks"); }

fmi3Status fmi3UpdateDiscreteStates(fmi3Instance c, fmi3Boolean *again, fmi3Boolean *terminate,
                                    fmi3Boolean *nominalsChanged, fmi3Boolean *valuesChanged,
                                    fmi3Boolean *nextDefined, fmi3Float64 *next)
{
    Instance *s = (Instance *)c;
    if (s == NULL || s->mode != M_EVENT) return fail(c, "fmi3UpdateDiscreteStates outside Event Mode");
    model_event(&s->m);
    model_outputs(&s->m);
    *again = fmi3False;
    *terminate = fmi3False;
    *nominalsChanged = fmi3False;
    *valuesChanged = s->m.states_changed ? fmi3True : fmi3False;
    *nextDefined = isfinite(s->m.next_time) ? fmi3True : fmi3False;
    *next = isfinite(s->m.next_time) ? s->m.next_time : 0.0;
    return fmi3OK;
}

fmi3Status fmi3EnterContinuousTimeMode(fmi3Instance c)
{
    Instance *s = (Instance *)c;
    if (s == NULL) return fmi3Error;
    s->mode = M_CONTINUOUS;
    return fmi3OK;
}

fmi3Status fmi3CompletedIntegratorStep(fmi3Instance c, fmi3Boolean noSetPrior, fmi3Boolean *enterEventMode,
                                       fmi3Boolean *terminate)
{
    UNUSED(noSetPrior);
    Instance *s = (Instance *)c;
    if (s == NULL) return fmi3Error;
    s->m.v[VR_COMPLETED_STEPS] += 1.0;
    model_outputs(&s->m);
    *enterEventMode = model_step_event(&s->m) ? fmi3True : fmi3False;
    *terminate = fmi3False;
    return fmi3OK;
}

fmi3Status fmi3SetTime(fmi3Instance c, fmi3Float64 t)
{
    Instance *s = (Instance *)c;
    if (s == NULL) return fmi3Error;
    s->m.time = t;
    return fmi3OK;
}

fmi3Status fmi3SetContinuousStates(fmi3Instance c, const fmi3Float64 x[], size_t nx)
{
    Instance *s = (Instance *)c;
    if (s == NULL || nx != MODEL_NX) return fail(c, "wrong number of states");
    model_set_states(&s->m, x);
    return fmi3OK;
}

fmi3Status fmi3GetContinuousStateDerivatives(fmi3Instance c, fmi3Float64 dx[], size_t nx)
{
    Instance *s = (Instance *)c;
    if (s == NULL || nx != MODEL_NX) return fail(c, "wrong number of states");
    model_derivatives(&s->m, dx);
    return fmi3OK;
}

fmi3Status fmi3GetEventIndicators(fmi3Instance c, fmi3Float64 z[], size_t nz)
{
    Instance *s = (Instance *)c;
    if (s == NULL || nz != MODEL_NZ) return fail(c, "wrong number of event indicators");
    model_outputs(&s->m);
    model_indicators(&s->m, z);
    return fmi3OK;
}

fmi3Status fmi3GetContinuousStates(fmi3Instance c, fmi3Float64 x[], size_t nx)
{
    Instance *s = (Instance *)c;
    if (s == NULL || nx != MODEL_NX) return fail(c, "wrong number of states");
    model_get_states(&s->m, x);
    return fmi3OK;
}

fmi3Status fmi3GetNominalsOfContinuousStates(fmi3Instance c, fmi3Float64 nominals[], size_t nx)
{
    UNUSED(c);
    for (size_t i = 0; i < nx; i++) nominals[i] = 1.0;
    return fmi3OK;
}

fmi3Status fmi3GetNumberOfEventIndicators(fmi3Instance c, size_t *n)
{
    UNUSED(c);
    *n = MODEL_NZ;
    return fmi3OK;
}

fmi3Status fmi3GetNumberOfContinuousStates(fmi3Instance c, size_t *n)
{
    UNUSED(c);
    *n = MODEL_NX;
    return fmi3OK;
}

fmi3Status fmi3EnterStepMode(fmi3Instance c) { return fail(c, "event mode in co-simulation is not supported"); }

fmi3Status fmi3GetOutputDerivatives(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr,
                                    const fmi3Int32 orders[], fmi3Float64 values[], size_t n)
{
    UNUSED(vr); UNUSED(nvr); UNUSED(orders); UNUSED(values); UNUSED(n);
    return fail(c, "output derivatives are not provided");
}

fmi3Status fmi3DoStep(fmi3Instance c, fmi3Float64 t, fmi3Float64 h, fmi3Boolean noSetPrior, fmi3Boolean *eventNeeded,
                      fmi3Boolean *terminate, fmi3Boolean *earlyReturn, fmi3Float64 *lastTime)
{
    UNUSED(noSetPrior);
    Instance *s = (Instance *)c;
    if (s == NULL || s->mode != M_STEP) return fail(c, "fmi3DoStep outside Step Mode");
    if (!(h > 0.0) || fabs(t - s->m.time) > 1e-9 * fmax(1.0, fabs(t))) return fail(c, "bad communication point");
    model_cs_step(&s->m, t, h);
    *eventNeeded = fmi3False;
    *terminate = fmi3False;
    *earlyReturn = fmi3False;
    *lastTime = t + h;
    return fmi3OK;
}

fmi3Status fmi3ActivateModelPartition(fmi3Instance c, fmi3ValueReference clock, fmi3Float64 t)
{
    UNUSED(clock); UNUSED(t);
    return fail(c, "scheduled execution is not supported");
}
