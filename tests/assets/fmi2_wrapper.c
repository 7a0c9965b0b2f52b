/* FMI 2.0 Model Exchange and Co-Simulation wrapper around one test model (compiled with
 * -DMODEL_FILE='"model_x.h"' -DMODEL_GUID='"{...}"'); the model description says which interfaces
 * the FMU offers.  Every FMI 2.0 function is exported. */
#include <stdio.h>
#include <stdlib.h>
#include "fmi2Functions.h"
#include "iqv_model.h"
#include MODEL_FILE
#define IQV_MODEL_GENERIC
#include "iqv_model.h"

typedef enum { M_INSTANTIATED, M_INITIALIZATION, M_EVENT, M_CONTINUOUS, M_STEP, M_TERMINATED } Mode;

typedef struct {
    ModelData m;
    Mode mode;
    fmi2Type type;
    fmi2CallbackFunctions cb;
    char name[128];
} Instance;

typedef struct {
    ModelData m;
    Mode mode;
} State;

#define UNUSED(x) (void)(x)

static fmi2Status fail(Instance *c, const char *msg)
{
    if (c != NULL && c->cb.logger != NULL) c->cb.logger(c->cb.componentEnvironment, c->name, fmi2Error, "logStatusError", "%s", msg);
    return fmi2Error;
}

const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
const char *fmi2GetVersion(void) { return fmi2Version; }

fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean on, size_t n, const fmi2String cat[])
{
    UNUSED(c); UNUSED(on); UNUSED(n); UNUSED(cat);
    return fmi2OK;
}

fmi2Component fmi2Instantiate(fmi2String name, fmi2Type type, fmi2String guid, fmi2String resources,
                              const fmi2CallbackFunctions *cb, fmi2Boolean visible, fmi2Boolean logging)
{
    UNUSED(resources); UNUSED(visible); UNUSED(logging);
    if (cb == NULL || guid == NULL || strcmp(guid, MODEL_GUID) != 0) {
        if (cb != NULL && cb->logger != NULL) cb->logger(cb->componentEnvironment, name, fmi2Error, "logStatusError", "%s", "wrong GUID");
        return NULL;
    }
    Instance *c = (Instance *)calloc(1, sizeof(Instance));
    if (c == NULL) return NULL;
    c->cb = *cb;
    c->type = type;
    snprintf(c->name, sizeof(c->name), "%s", name != NULL ? name : "");
    model_init(&c->m, 0.0);
    c->mode = M_INSTANTIATED;
    return c;
}

void fmi2FreeInstance(fmi2Component c) { free(c); }

fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean tolDefined, fmi2Real tol, fmi2Real start,
                               fmi2Boolean stopDefined, fmi2Real stop)
{
    UNUSED(tolDefined); UNUSED(tol); UNUSED(stopDefined); UNUSED(stop);
    Instance *s = (Instance *)c;
    if (s == NULL) return fmi2Error;
    s->m.time = start;
    return fmi2OK;
}

fmi2Status fmi2EnterInitializationMode(fmi2Component c)
{
    Instance *s = (Instance *)c;
    if (s == NULL) return fmi2Error;
    s->mode = M_INITIALIZATION;
    return fmi2OK;
}

fmi2Status fmi2ExitInitializationMode(fmi2Component c)
{
    Instance *s = (Instance *)c;
    if (s == NULL) return fmi2Error;
    const char *why = model_check(s->m.v);
    if (why != NULL) return fail(s, why);
    model_event(&s->m);
    model_outputs(&s->m);
    s->mode = s->type == fmi2ModelExchange ? M_EVENT : M_STEP;
    return fmi2OK;
}

fmi2Status fmi2Terminate(fmi2Component c)
{
    Instance *s = (Instance *)c;
    if (s == NULL) return fmi2Error;
    s->mode = M_TERMINATED;
    return fmi2OK;
}

fmi2Status fmi2Reset(fmi2Component c)
{
    Instance *s = (Instance *)c;
    if (s == NULL) return fmi2Error;
    model_init(&s->m, 0.0);
    s->mode = M_INSTANTIATED;
    return fmi2OK;
}

fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Real value[])
{
    Instance *s = (Instance *)c;
    if (s == NULL) return fmi2Error;
    model_outputs(&s->m);
    for (size_t i = 0; i < n; i++) {
        if (vr[i] > VR_COMPLETED_STEPS) return fail(s, "unknown value reference");
        value[i] = vr[i] == VR_TIME ? s->m.time : s->m.v[vr[i]];
    }
    return fmi2OK;
}

fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Real value[])
{
    Instance *s = (Instance *)c;
    if (s == NULL) return fmi2Error;
    for (size_t i = 0; i < n; i++) {
        if (vr[i] >= MODEL_NV || vr[i] == VR_TIME) return fail(s, "value reference cannot be set");
        if (!isfinite(value[i])) return fail(s, "value is not finite");
        s->m.v[vr[i]] = value[i];
    }
    return fmi2OK;
}

#define NO_VARIABLES(NAME, T)                                                                 \
    fmi2Status NAME(fmi2Component c, const fmi2ValueReference vr[], size_t n, T value[])      \
    {                                                                                         \
        UNUSED(vr); UNUSED(value);                                                            \
        return n == 0 ? fmi2OK : fail((Instance *)c, "no variables of this type");            \
    }
NO_VARIABLES(fmi2GetInteger, fmi2Integer)
NO_VARIABLES(fmi2GetBoolean, fmi2Boolean)
NO_VARIABLES(fmi2GetString, fmi2String)
NO_VARIABLES(fmi2SetInteger, const fmi2Integer)
NO_VARIABLES(fmi2SetBoolean, const fmi2Boolean)
NO_VARIABLES(fmi2SetString, const fmi2String)

fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *state)
{
    Instance *s = (Instance *)c;
    if (s == NULL) return fmi2Error;
    State *st = *state != NULL ? (State *)*state : (State *)calloc(1, sizeof(State));
    if (st == NULL) return fmi2Error;
    st->m = s->m;
    st->mode = s->mode;
    *state = st;
    return fmi2OK;
}

fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate state)
{
    Instance *s = (Instance *)c;
    if (s == NULL || state == NULL) return fmi2Error;
    s->m = ((State *)state)->m;
    return fmi2OK;
}

fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *state)
{
    UNUSED(c);
    if (state != NULL) {
        free(*state);
        *state = NULL;
    }
    return fmi2OK;
}

fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate state, size_t *size)
{
    UNUSED(c); UNUSED(state);
    *size = sizeof(State);
    return fmi2OK;
}

fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate state, fmi2Byte bytes[], size_t size)
{
    if (state == NULL || size != sizeof(State)) return fail((Instance *)c, "bad state buffer");
    memcpy(bytes, state, sizeof(State));
    return fmi2OK;
}

fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte bytes[], size_t size, fmi2FMUstate *state)
{
    if (size != sizeof(State)) return fail((Instance *)c, "serialized state has the wrong size");
    State *st = (State *)calloc(1, sizeof(State));
    if (st == NULL) return fmi2Error;
    memcpy(st, bytes, sizeof(State));
    *state = st;
    return fmi2OK;
}

fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference u[], size_t nu,
                                        const fmi2ValueReference z[], size_t nz, const fmi2Real dz[],
                                        fmi2Real du[])
{
    UNUSED(u); UNUSED(nu); UNUSED(z); UNUSED(nz); UNUSED(dz); UNUSED(du);
    return fail((Instance *)c, "directional derivatives are not provided");
}

/* ---- Model Exchange ---- */
fmi2Status fmi2EnterEventMode(fmi2Component c)
{
    Instance *s = (Instance *)c;
    if (s == NULL) return fmi2Error;
    s->mode = M_EVENT;
    return fmi2OK;
}

fmi2Status fmi2NewDiscreteStates(fmi2Component c, fmi2EventInfo *info)
{
    Instance *s = (Instance *)c;
    if (s == NULL || s->mode != M_EVENT) return fail(s, "fmi2NewDiscreteStates outside Event Mode");
    model_event(&s->m);
    model_outputs(&s->m);
    info->newDiscreteStatesNeeded = fmi2False;
    info->terminateSimulation = fmi2False;
    info->nominalsOfContinuousStatesChanged = fmi2False;
    info->valuesOfContinuousStatesChanged = s->m.states_changed ? fmi2True : fmi2False;
    info->nextEventTimeDefined = isfinite(s->m.next_time) ? fmi2True : fmi2False;
    info->nextEventTime = isfinite(s->m.next_time) ? s->m.next_time : 0.0;
    return fmi2OK;
}

fmi2Status fmi2EnterContinuousTimeMode(fmi2Component c)
{
    Instance *s = (Instance *)c;
    if (s == NULL) return fmi2Error;
    s->mode = M_CONTINUOUS;
    return fmi2OK;
}

fmi2Status fmi2CompletedIntegratorStep(fmi2Component c, fmi2Boolean noSetPrior, fmi2Boolean *enterEventMode,
                                       fmi2Boolean *terminate)
{
    UNUSED(noSetPrior);
    Instance *s = (Instance *)c;
    if (s == NULL) return fmi2Error;
    s->m.v[VR_COMPLETED_STEPS] += 1.0;
    model_outputs(&s->m);
    *enterEventMode = model_step_event(&s->m) ? fmi2True : fmi2False;
    *terminate = fmi2False;
    return fmi2OK;
}

fmi2Status fmi2SetTime(fmi2Component c, fmi2Real t)
{
    Instance *s = (Instance *)c;
    if (s == NULL) return fmi2Error;
    s->m.time = t;
    return fmi2OK;
}

fmi2Status fmi2SetContinuousStates(fmi2Component c, const fmi2Real x[], size_t nx)
{
    Instance *s = (Instance *)c;
    if (s == NULL || nx != MODEL_NX) return fail(s, "wrong number of states");
    model_set_states(&s->m, x);
    return fmi2OK;
}

fmi2Status fmi2GetDerivatives(fmi2Component c, fmi2Real dx[], size_t nx)
{
    Instance *s = (Instance *)c;
    if (s == NULL || nx != MODEL_NX) return fail(s, "wrong number of states");
    model_derivatives(&s->m, dx);
    return fmi2OK;
}

fmi2Status fmi2GetEventIndicators(fmi2Component c, fmi2Real z[], size_t nz)
{
    Instance *s = (Instance *)c;
    if (s == NULL || nz != MODEL_NZ) return fail(s, "wrong number of event indicators");
    model_outputs(&s->m);
    model_indicators(&s->m, z);
    return fmi2OK;
}

fmi2Status fmi2GetContinuousStates(fmi2Component c, fmi2Real x[], size_t nx)
{
    Instance *s = (Instance *)c;
    if (s == NULL || nx != MODEL_NX) return fail(s, "wrong number of states");
    model_get_states(&s->m, x);
    return fmi2OK;
}

fmi2Status fmi2GetNominalsOfContinuousStates(fmi2Component c, fmi2Real nominal[], size_t nx)
{
    UNUSED(c);
    for (size_t i = 0; i < nx; i++) nominal[i] = 1.0;
    return fmi2OK;
}

/* ---- Co-Simulation ---- */
fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                                       const fmi2Integer order[], const fmi2Real value[])
{
    UNUSED(vr); UNUSED(n); UNUSED(order); UNUSED(value);
    return fail((Instance *)c, "input derivatives are not supported");
}

fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                                        const fmi2Integer order[], fmi2Real value[])
{
    UNUSED(vr); UNUSED(n); UNUSED(order); UNUSED(value);
    return fail((Instance *)c, "output derivatives are not supported");
}

fmi2Status fmi2DoStep(fmi2Component c, fmi2Real t, fmi2Real h, fmi2Boolean noSetPrior)
{
    UNUSED(noSetPrior);
    Instance *s = (Instance *)c;
    if (s == NULL || s->mode != M_STEP) return fail(s, "fmi2DoStep outside Step Mode");
    if (!(h > 0.0) || fabs(t - s->m.time) > 1e-9 * fmax(1.0, fabs(t))) return fail(s, "bad communication point");
    model_cs_step(&s->m, t, h);
    return fmi2OK;
}

fmi2Status fmi2CancelStep(fmi2Component c) { return fail((Instance *)c, "fmi2CancelStep is not supported"); }

#define NO_STATUS(NAME, T)                                                      \
    fmi2Status NAME(fmi2Component c, const fmi2StatusKind s, T *value)          \
    {                                                                           \
        UNUSED(s); UNUSED(value);                                               \
        return fail((Instance *)c, "asynchronous steps are not supported");     \
    }
NO_STATUS(fmi2GetStatus, fmi2Status)
NO_STATUS(fmi2GetRealStatus, fmi2Real)
NO_STATUS(fmi2GetIntegerStatus, fmi2Integer)
NO_STATUS(fmi2GetBooleanStatus, fmi2Boolean)
NO_STATUS(fmi2GetStringStatus, fmi2String)
