/*
 * fmi2_cs.c -- the FMI 2.0 Co-Simulation functions of every translated native FMU, written once.
 *
 * The model is what orchestrator/build/native_twins.py generates from the Python of the PythonFMU twin
 * (orchestrator/build/translate.py): a file that defines ModelData, the variable tables and the hooks
 *
 *     slave_rebuild(d)          IqvSlave.rebuild            (derive everything from the parameters)
 *     slave_start(d)            IqvSlave.start              (the internal state at t = 0)
 *     slave_compute_outputs(d)  IqvSlave.compute_outputs    (outputs for the current inputs)
 *     slave_advance(d, t, h)    IqvSlave.advance            (one step; 0 after a failure)
 *     slave_setup_experiment(d, start, stop, tol)
 *
 * and then includes this file.  What happens around the hooks is what plant_fmu/slave_base.py
 * (IqvSlave) and PythonFMU do around the Python methods, so a host sees the same behaviour:
 *
 *   - instantiation, fmi2EnterInitializationMode, fmi2ExitInitializationMode and every fmi2Set* in
 *     Initialization Mode run _initialise (failure cleared, rebuild, start, compute_outputs);
 *   - a failure (iqv_fail) is logged with status error and latched: fmi2DoStep then refuses with
 *     fmi2Discard, naming it; an exception that escapes translated code becomes such a failure
 *     ("initialisation: ValueError: ...", "doStep at t = ...: ..."), as IqvSlave.guard does;
 *   - fmi2DoStep with a step size that is not > 0 and finite fails; advance returning 0 gives fmi2Discard.
 *
 * Everything that is FMU state is the plain-data ModelData (one pointer to the logger, fixed up after a
 * state is set), so get/set/serialize copy it.  No Python, no memory allocated after instantiation.
 */

#ifndef MODEL_GUID
#error "include this file from a generated model file (orchestrator/build/native_twins.py)"
#endif

typedef struct {
    FmuBase base;
    ModelData d;
} Instance;

static const char STATE_TAG[STATE_TAG_SIZE] = MODEL_STATE_TAG;

static void log_error_in(const FmuBase *b, const char *category, const char *fmt, ...)
    __attribute__((format(printf, 3, 4)));
static void log_error_in(const FmuBase *b, const char *category, const char *fmt, ...)
{
    va_list ap;
    va_start(ap, fmt);
    vlog_named(b, fmi2Error, category, fmt, ap);
    va_end(ap);
}

/* IqvSlave.fail's log line: status error, under the slave's category (NULL: logStatusError, as PythonFMU). */
static void model_log_error(const ModelData *d, const char *category, const char *msg)
{
    if (category == NULL) report(d->base, fmi2Error, "%s: %s", MODEL_CLASS, msg);
    else log_error_in(d->base, category, "%s: %s", MODEL_CLASS, msg);
}

static void load_defaults(ModelData *d)
{
    int i;
    for (i = 0; i < NUM_VARS; i++) {
        d->r[i] = DEFAULT_REAL[i];
        d->i[i] = DEFAULT_INTEGER[i];
    }
    memset(d->sf, 0, sizeof d->sf);
    memset(d->si, 0, sizeof d->si);
    d->time = 0.0;
    d->failure[0] = '\0';
    d->raised = 0;
    d->in_initialization = 0;
    slave_defaults(d);
}

/* An exception that escaped translated code: a failure named like IqvSlave.guard names it. */
static void escaped(ModelData *d, const char *what)
{
    char msg[sizeof d->failure];
    if (!d->raised) return;
    d->raised = 0;
    snprintf(msg, sizeof msg, "%.120s: %.40s: %.300s", what, d->exc_name, d->message);
    iqv_fail(d, "%s", msg);
}

/* IqvSlave._initialise */
static void initialise(ModelData *d)
{
    d->failure[0] = '\0';
    d->raised = 0;
    slave_rebuild(d);
    escaped(d, "initialisation");
    if (d->failure[0] == '\0') {
        slave_start(d);
        escaped(d, "initialisation");
    }
    if (d->failure[0] == '\0') {
        slave_compute_outputs(d);
        escaped(d, "initialisation");
    }
}

#define ALLOWED(p, fn, mask) mode_allowed(&(p)->base, (p)->d.mode, fn, mask)

const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }

const char *fmi2GetVersion(void) { return fmi2Version; }

fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean loggingOn, size_t nCategories,
                               const fmi2String categories[])
{
    Instance *p = (Instance *)c;
    const char *known[NUM_LOG_CATEGORIES];
    size_t i, n_known = 0;
    int k;
    if (p == NULL) return fmi2Error;
    if (nCategories > 0 && categories == NULL) return report(&p->base, fmi2Error, "fmi2SetDebugLogging: categories is NULL");
    /* every category of the model description is accepted; the three of fmi2_support.h filter messages */
    for (i = 0; i < nCategories; i++) {
        int found = 0;
        for (k = 0; k < NUM_MODEL_LOG_CATEGORIES; k++)
            if (categories[i] != NULL && strcmp(categories[i], MODEL_LOG_CATEGORY[k]) == 0) found = 1;
        if (!found)
            return report(&p->base, fmi2Error, "fmi2SetDebugLogging: unknown log category '%s' (this FMU's: %s)",
                          categories[i] ? categories[i] : "(null)", MODEL_LOG_CATEGORY_LIST);
        for (k = 0; k < NUM_LOG_CATEGORIES; k++)
            if (strcmp(categories[i], LOG_CATEGORY[k]) == 0 && n_known < NUM_LOG_CATEGORIES) known[n_known++] = categories[i];
    }
    if (nCategories > 0 && n_known == 0) {   /* only categories fmi2_support.h does not filter by */
        p->base.logging_on = loggingOn ? 1 : 0;
        return fmi2OK;
    }
    return base_set_debug_logging(&p->base, loggingOn, n_known, known);
}

fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String fmuGUID,
                              fmi2String fmuResourceLocation, const fmi2CallbackFunctions *functions,
                              fmi2Boolean visible, fmi2Boolean loggingOn)
{
    Instance *p;
    FmuBase b;
    (void)fmuResourceLocation;
    (void)visible;
    if (functions == NULL) return NULL;
    memset(&b, 0, sizeof b);
    if (!base_init(&b, instanceName, fmuType, fmuGUID, MODEL_GUID, functions, loggingOn)) return NULL;
    if (fmuType != fmi2CoSimulation) {
        report(&b, fmi2Error, "fmi2Instantiate: this FMU is Co-Simulation only");
        release(functions, b.instance_name);
        return NULL;
    }
    p = (Instance *)allocate(functions, 1, sizeof *p);
    if (p == NULL) {
        report(&b, fmi2Error, "fmi2Instantiate: out of memory");
        release(functions, b.instance_name);
        return NULL;
    }
    memset(p, 0, sizeof *p);
    p->base = b;
    p->d.base = &p->base;
    load_defaults(&p->d);
    p->d.mode = MODE_INSTANTIATED;
    initialise(&p->d);      /* as the PythonFMU slave's constructor: outputs for the start values */
    log_info(&p->base, "fmi2Instantiate: %s (native, translated from Python), GUID %s", MODEL_CLASS, MODEL_GUID);
    return (fmi2Component)p;
}

void fmi2FreeInstance(fmi2Component c)
{
    Instance *p = (Instance *)c;
    fmi2CallbackFunctions cb;
    if (p == NULL) return;
    cb = p->base.cb;
    release(&cb, p->base.instance_name);
    release(&cb, p);
}

fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean toleranceDefined, fmi2Real tolerance,
                               fmi2Real startTime, fmi2Boolean stopTimeDefined, fmi2Real stopTime)
{
    Instance *p = (Instance *)c;
    if (p == NULL) return fmi2Error;
    if (!ALLOWED(p, "fmi2SetupExperiment", IN(MODE_INSTANTIATED))) return fmi2Error;
    slave_setup_experiment(&p->d, startTime, stopTimeDefined ? stopTime : NAN, toleranceDefined ? tolerance : NAN);
    escaped(&p->d, "fmi2SetupExperiment");
    return fmi2OK;
}

fmi2Status fmi2EnterInitializationMode(fmi2Component c)
{
    Instance *p = (Instance *)c;
    if (p == NULL) return fmi2Error;
    if (!ALLOWED(p, "fmi2EnterInitializationMode", IN(MODE_INSTANTIATED))) return fmi2Error;
    initialise(&p->d);
    p->d.in_initialization = 1;
    p->d.mode = MODE_INITIALIZATION;
    return fmi2OK;
}

fmi2Status fmi2ExitInitializationMode(fmi2Component c)
{
    Instance *p = (Instance *)c;
    if (p == NULL) return fmi2Error;
    if (!ALLOWED(p, "fmi2ExitInitializationMode", IN(MODE_INITIALIZATION))) return fmi2Error;
    p->d.in_initialization = 0;
    initialise(&p->d);
    p->d.mode = MODE_STEP;
    return fmi2OK;
}

fmi2Status fmi2Terminate(fmi2Component c)
{
    Instance *p = (Instance *)c;
    if (p == NULL) return fmi2Error;
    p->d.mode = MODE_TERMINATED;
    return fmi2OK;
}

fmi2Status fmi2Reset(fmi2Component c)
{
    Instance *p = (Instance *)c;
    if (p == NULL) return fmi2Error;
    load_defaults(&p->d);
    p->d.mode = MODE_INSTANTIATED;
    initialise(&p->d);
    return fmi2OK;
}

/* ------------------------------------------------------------------------------------------------
 * Variables (value references are the PythonFMU twin's; VAR_TYPE says which array holds each)
 * ---------------------------------------------------------------------------------------------- */
static int check_vrs(Instance *p, const char *fn, const fmi2ValueReference vr[], size_t nvr, char type)
{
    size_t k;
    for (k = 0; k < nvr; k++) {
        if (vr[k] >= NUM_VARS || VAR_TYPE[vr[k]] != type) {
            char msg[160];
            snprintf(msg, sizeof msg, "%s: value reference(s) [%u] are not %s variables of this FMU", fn,
                     (unsigned)vr[k], type == 'R' ? "Real" : "Integer");
            iqv_fail(&p->d, "%s", msg);
            return 0;
        }
    }
    return 1;
}

fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Real value[])
{
    Instance *p = (Instance *)c;
    size_t k;
    if (p == NULL) return fmi2Error;
    if (nvr > 0 && (vr == NULL || value == NULL)) return fmi2Error;
    if (!check_vrs(p, "fmi2GetReal", vr, nvr, 'R')) return fmi2Error;
    for (k = 0; k < nvr; k++) value[k] = p->d.r[vr[k]];
    return fmi2OK;
}

fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Integer value[])
{
    Instance *p = (Instance *)c;
    size_t k;
    if (p == NULL) return fmi2Error;
    if (nvr > 0 && (vr == NULL || value == NULL)) return fmi2Error;
    if (!check_vrs(p, "fmi2GetInteger", vr, nvr, 'I')) return fmi2Error;
    for (k = 0; k < nvr; k++) value[k] = p->d.i[vr[k]];
    return fmi2OK;
}

fmi2Status fmi2GetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Boolean value[])
{
    Instance *p = (Instance *)c;
    (void)vr;
    (void)value;
    if (p == NULL) return fmi2Error;
    if (nvr == 0) return fmi2OK;
    iqv_fail(&p->d, "fmi2GetBoolean: this FMU has no Boolean variables");
    return fmi2Error;
}

fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2String value[])
{
    Instance *p = (Instance *)c;
    (void)vr;
    (void)value;
    if (p == NULL) return fmi2Error;
    if (nvr == 0) return fmi2OK;
    iqv_fail(&p->d, "fmi2GetString: this FMU has no String variables");
    return fmi2Error;
}

fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Real value[])
{
    Instance *p = (Instance *)c;
    size_t k;
    if (p == NULL) return fmi2Error;
    if (nvr > 0 && (vr == NULL || value == NULL)) return fmi2Error;
    if (!check_vrs(p, "fmi2SetReal", vr, nvr, 'R')) return fmi2Error;
    for (k = 0; k < nvr; k++) p->d.r[vr[k]] = value[k];
    if (p->d.in_initialization) initialise(&p->d);
    return fmi2OK;
}

fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Integer value[])
{
    Instance *p = (Instance *)c;
    size_t k;
    if (p == NULL) return fmi2Error;
    if (nvr > 0 && (vr == NULL || value == NULL)) return fmi2Error;
    if (!check_vrs(p, "fmi2SetInteger", vr, nvr, 'I')) return fmi2Error;
    for (k = 0; k < nvr; k++) p->d.i[vr[k]] = value[k];
    if (p->d.in_initialization) initialise(&p->d);
    return fmi2OK;
}

fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Boolean value[])
{
    Instance *p = (Instance *)c;
    (void)vr;
    (void)value;
    if (p == NULL) return fmi2Error;
    if (nvr == 0) return fmi2OK;
    iqv_fail(&p->d, "fmi2SetBoolean: this FMU has no Boolean variables");
    return fmi2Error;
}

fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2String value[])
{
    Instance *p = (Instance *)c;
    (void)vr;
    (void)value;
    if (p == NULL) return fmi2Error;
    if (nvr == 0) return fmi2OK;
    iqv_fail(&p->d, "fmi2SetString: this FMU has no String variables");
    return fmi2Error;
}

/* ------------------------------------------------------------------------------------------------
 * FMU state: a copy of ModelData
 * ---------------------------------------------------------------------------------------------- */
fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *FMUstate)
{
    Instance *p = (Instance *)c;
    ModelData *s;
    if (p == NULL) return fmi2Error;
    if (FMUstate == NULL) return report(&p->base, fmi2Error, "fmi2GetFMUstate: NULL pointer");
    s = (ModelData *)(*FMUstate != NULL ? *FMUstate : allocate(&p->base.cb, 1, sizeof *s));
    if (s == NULL) return report(&p->base, fmi2Error, "fmi2GetFMUstate: out of memory");
    *s = p->d;
    *FMUstate = s;
    return fmi2OK;
}

fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate FMUstate)
{
    Instance *p = (Instance *)c;
    if (p == NULL) return fmi2Error;
    if (FMUstate == NULL) return report(&p->base, fmi2Error, "fmi2SetFMUstate: NULL state");
    p->d = *(const ModelData *)FMUstate;
    p->d.base = &p->base;
    return fmi2OK;
}

fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *FMUstate)
{
    Instance *p = (Instance *)c;
    if (p == NULL) return fmi2Error;
    if (FMUstate == NULL) return fmi2OK;
    release(&p->base.cb, *FMUstate);
    *FMUstate = NULL;
    return fmi2OK;
}

fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate FMUstate, size_t *size)
{
    Instance *p = (Instance *)c;
    (void)FMUstate;
    if (p == NULL) return fmi2Error;
    if (size == NULL) return report(&p->base, fmi2Error, "fmi2SerializedFMUstateSize: NULL pointer");
    *size = serialized_size(sizeof(ModelData));
    return fmi2OK;
}

fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate FMUstate, fmi2Byte serializedState[], size_t size)
{
    Instance *p = (Instance *)c;
    if (p == NULL) return fmi2Error;
    if (FMUstate == NULL || serializedState == NULL)
        return report(&p->base, fmi2Error, "fmi2SerializeFMUstate: NULL pointer");
    if (size < serialized_size(sizeof(ModelData)))
        return report(&p->base, fmi2Error, "fmi2SerializeFMUstate: buffer of %lu bytes, %lu needed",
                      (unsigned long)size, (unsigned long)serialized_size(sizeof(ModelData)));
    serialize_payload(STATE_TAG, FMUstate, sizeof(ModelData), serializedState);
    return fmi2OK;
}

fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte serializedState[], size_t size,
                                   fmi2FMUstate *FMUstate)
{
    Instance *p = (Instance *)c;
    ModelData *s;
    if (p == NULL) return fmi2Error;
    if (FMUstate == NULL) return report(&p->base, fmi2Error, "fmi2DeSerializeFMUstate: NULL pointer");
    if (!payload_matches(STATE_TAG, serializedState, size, sizeof(ModelData)))
        return report(&p->base, fmi2Error, "fmi2DeSerializeFMUstate: %lu bytes are not a serialized state of "
                      "this FMU (build %s)", (unsigned long)size, MODEL_GUID);
    s = (ModelData *)(*FMUstate != NULL ? *FMUstate : allocate(&p->base.cb, 1, sizeof *s));
    if (s == NULL) return report(&p->base, fmi2Error, "fmi2DeSerializeFMUstate: out of memory");
    memcpy(s, serializedState + STATE_HEADER_SIZE, sizeof *s);
    s->base = &p->base;
    *FMUstate = s;
    return fmi2OK;
}

/* ------------------------------------------------------------------------------------------------
 * Co-Simulation
 * ---------------------------------------------------------------------------------------------- */
fmi2Status fmi2DoStep(fmi2Component c, fmi2Real currentCommunicationPoint, fmi2Real communicationStepSize,
                      fmi2Boolean noSetFMUStatePriorToCurrentPoint)
{
    Instance *p = (Instance *)c;
    const double t = currentCommunicationPoint, h = communicationStepSize;
    int ok;
    (void)noSetFMUStatePriorToCurrentPoint;
    if (p == NULL) return fmi2Error;
    if (!ALLOWED(p, "fmi2DoStep", IN(MODE_STEP))) return fmi2Error;
    if (p->d.failure[0] != '\0') {
        report(&p->base, fmi2Error, "%s: refusing to step: %s", MODEL_CLASS, p->d.failure);
        return fmi2Discard;
    }
    if (!(0.0 < h && h < INFINITY)) {
        char msg[96];
        snprintf(msg, sizeof msg, "communication step size %s must be > 0", iqv_repr((char[32]){0}, h));
        iqv_fail(&p->d, "%s", msg);
        return fmi2Discard;
    }
    ok = slave_advance(&p->d, t, h);
    if (p->d.raised) {
        char what[96], buf[32];
        snprintf(what, sizeof what, "doStep at t = %.6g s (state left at the last good step)", t);
        (void)buf;
        escaped(&p->d, what);
        return fmi2Discard;
    }
    return ok ? fmi2OK : fmi2Discard;
}

fmi2Status fmi2CancelStep(fmi2Component c)
{
    Instance *p = (Instance *)c;
    if (p == NULL) return fmi2Error;
    return report(&p->base, fmi2Error, "fmi2CancelStep is not supported by this FMU");
}

fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind s, fmi2Status *value)
{
    Instance *p = (Instance *)c;
    (void)s;
    (void)value;
    if (p == NULL) return fmi2Error;
    return report(&p->base, fmi2Error, "fmi2GetStatus is not supported by this FMU");
}

fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind s, fmi2Real *value)
{
    Instance *p = (Instance *)c;
    if (p == NULL) return fmi2Error;
    if (s == fmi2LastSuccessfulTime && value != NULL) {
        *value = p->d.time;
        return fmi2OK;
    }
    return report(&p->base, fmi2Error, "fmi2GetRealStatus: status kind %d is not supported", (int)s);
}

fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind s, fmi2Integer *value)
{
    Instance *p = (Instance *)c;
    (void)s;
    (void)value;
    if (p == NULL) return fmi2Error;
    return report(&p->base, fmi2Error, "fmi2GetIntegerStatus is not supported by this FMU");
}

fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind s, fmi2Boolean *value)
{
    Instance *p = (Instance *)c;
    if (p == NULL) return fmi2Error;
    if (s == fmi2Terminated && value != NULL) {
        *value = fmi2False;
        return fmi2OK;
    }
    return report(&p->base, fmi2Error, "fmi2GetBooleanStatus: status kind %d is not supported", (int)s);
}

fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind s, fmi2String *value)
{
    Instance *p = (Instance *)c;
    (void)s;
    (void)value;
    if (p == NULL) return fmi2Error;
    return report(&p->base, fmi2Error, "fmi2GetStringStatus is not supported by this FMU");
}

fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference vUnknown_ref[], size_t nUnknown,
                                        const fmi2ValueReference vKnown_ref[], size_t nKnown,
                                        const fmi2Real dvKnown[], fmi2Real dvUnknown[])
{
    Instance *p = (Instance *)c;
    (void)vUnknown_ref;
    (void)nUnknown;
    (void)vKnown_ref;
    (void)nKnown;
    (void)dvKnown;
    (void)dvUnknown;
    if (p == NULL) return fmi2Error;
    return report(&p->base, fmi2Error, "fmi2GetDirectionalDerivative is not supported by this FMU");
}

fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                       const fmi2Integer order[], const fmi2Real value[])
{
    Instance *p = (Instance *)c;
    (void)vr;
    (void)nvr;
    (void)order;
    (void)value;
    if (p == NULL) return fmi2Error;
    return report(&p->base, fmi2Error, "fmi2SetRealInputDerivatives is not supported by this FMU");
}

fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                        const fmi2Integer order[], fmi2Real value[])
{
    Instance *p = (Instance *)c;
    (void)vr;
    (void)nvr;
    (void)order;
    (void)value;
    if (p == NULL) return fmi2Error;
    return report(&p->base, fmi2Error, "fmi2GetRealOutputDerivatives is not supported by this FMU");
}
