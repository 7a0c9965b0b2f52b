/*
 * thruster.c -- a thruster (actuator) model as a native FMI 2.0 FMU, Model Exchange and Co-Simulation
 * in one binary, to sit between a controller (commands tau_u, tau_r) and the vessel plant.
 *
 * Two independent channels i = u (surge force [N]) and r (yaw moment [N.m]):
 *
 *   first-order lag with a rate limit   ds_i/dt = clip((c_i - s_i) / T_i, -R_i, R_i)
 *   dead-band on the delivered thrust   tau_i = s_i if on_i else 0,  on_i = |s_i| > d_i
 *
 * c_i = tau_i_cmd (input), s_i = thrust_i (continuous state), T_i > 0 [s], R_i > 0 [unit/s], d_i >= 0
 * (d_i = 0: no dead-band, on_i = 1 always).
 * The dead-band switching is a state event: on_i is a discrete state that changes only in Event Mode
 * (Model Exchange: the host locates the zero crossings of the event indicators s_i - d_i and
 * s_i + d_i) or, in Co-Simulation, at the crossing time found in closed form inside the step.  The
 * rate limit is continuous (clip), its kinks are marked by the indicators (c_i - s_i) -+ R_i T_i.
 *
 * Co-Simulation: the command is held over the step (zero-order hold) and s_i(t) is integrated
 * exactly: with e = c - s, a linear phase ds/dt = R sign(e) while |e| > R T, then the exponential
 * e(t) = e1 exp(-(t - t1) / T).  s is monotone over a step, so each level +-d is crossed at most once
 * and its time is found by inverting the phase it falls in.  t_switch_i (the time of the last
 * dead-band switch, -1 before the first) and switches_i (their count) report the events.
 *
 * Value references, names and start values come from the generated thruster_config.h
 * (interop/thruster/build.py).  The FMI plumbing is plant_fmu/native/fmi2_support.h.
 */

#include "fmi2_support.h"
#include "thruster_config.h"

static const char *const REAL_NAME[NUM_REALS] = THRUSTER_REAL_NAMES;
static const char *const INTEGER_NAME[NUM_INTEGERS] = THRUSTER_INTEGER_NAMES;
static const fmi2Real DEFAULT_REAL[NUM_REALS] = THRUSTER_DEFAULT_REALS;
static const char STATE_TAG[STATE_TAG_SIZE] = THRUSTER_STATE_TAG;

#define NX 2
#define NZ 8

/* per channel: value references of its variables */
typedef struct {
    int cmd, state, out, der, T, R, d, s0, t_switch;
    int on, switches; /* Integer */
    const char *label;
} Channel;

static const Channel CHANNEL[NX] = {
    {VR_tau_u_cmd, VR_thrust_u, VR_tau_u, VR_derthrust_u, VR_T_u, VR_rate_u, VR_deadband_u, VR_thrust_u0,
     VR_t_switch_u, VR_on_u, VR_switches_u, "surge"},
    {VR_tau_r_cmd, VR_thrust_r, VR_tau_r, VR_derthrust_r, VR_T_r, VR_rate_r, VR_deadband_r, VR_thrust_r0,
     VR_t_switch_r, VR_on_r, VR_switches_r, "yaw"},
};

typedef struct {
    Mode mode;
    fmi2Real time;
    fmi2Real real[NUM_REALS];
    fmi2Integer integer[NUM_INTEGERS];
} ThrusterData;

typedef struct {
    FmuBase base;
    ThrusterData d;
} Thruster;

static fmi2Status fail(Thruster *p, const char *fmt, ...) __attribute__((format(printf, 2, 3)));
static fmi2Status fail(Thruster *p, const char *fmt, ...)
{
    va_list ap;
    va_start(ap, fmt);
    vlog_message(&p->base, fmi2Error, LOG_ERROR, fmt, ap);
    va_end(ap);
    p->d.mode = MODE_ERROR;
    return fmi2Error;
}

#define refuse(p, ...) report(&(p)->base, fmi2Error, __VA_ARGS__)
#define ALLOWED(p, fn, mask) mode_allowed(&(p)->base, (p)->d.mode, fn, mask)

/* ------------------------------------------------------------------------------------------------
 * The model
 * ---------------------------------------------------------------------------------------------- */
static double rate(const ThrusterData *d, const Channel *ch)
{
    const double v = (d->real[ch->cmd] - d->real[ch->state]) / d->real[ch->T], R = d->real[ch->R];
    return v > R ? R : (v < -R ? -R : v);
}

static void publish(ThrusterData *d)
{
    int i;
    for (i = 0; i < NX; i++) {
        const Channel *ch = &CHANNEL[i];
        d->real[ch->out] = d->integer[ch->on] ? d->real[ch->state] : 0.0;
        d->real[ch->der] = rate(d, ch);
    }
}

/* 1 outside the dead-band; a zero-width band (d = 0) is no dead-band: always 1 */
static int outside(double s, double band) { return band == 0.0 || fabs(s) > band; }

/* on_i from the state (initialisation); no switch is counted */
static void start(ThrusterData *d)
{
    int i;
    for (i = 0; i < NX; i++) {
        const Channel *ch = &CHANNEL[i];
        d->real[ch->state] = d->real[ch->s0];
        d->integer[ch->on] = outside(d->real[ch->state], d->real[ch->d]);
        d->integer[ch->switches] = 0;
        d->real[ch->t_switch] = -1.0;
    }
    publish(d);
}

static void load_defaults(ThrusterData *d)
{
    memset(d, 0, sizeof *d);
    memcpy(d->real, DEFAULT_REAL, sizeof d->real);
    d->mode = MODE_INSTANTIATED;
    start(d);
}

static fmi2Status validate(Thruster *p)
{
    int i, k;
    for (k = FIRST_PARAMETER; k < NUM_REALS; k++) {
        if (!isfinite(p->d.real[k])) return fail(p, "parameter %s = %g is not finite", REAL_NAME[k], p->d.real[k]);
    }
    for (i = 0; i < NX; i++) {
        const Channel *ch = &CHANNEL[i];
        if (!(p->d.real[ch->T] > 0.0))
            return fail(p, "parameter %s = %g must be > 0 (the lag time constant)", REAL_NAME[ch->T], p->d.real[ch->T]);
        if (!(p->d.real[ch->R] > 0.0))
            return fail(p, "parameter %s = %g must be > 0 (the rate limit)", REAL_NAME[ch->R], p->d.real[ch->R]);
        if (!(p->d.real[ch->d] >= 0.0))
            return fail(p, "parameter %s = %g must be >= 0 (the dead-band half-width)", REAL_NAME[ch->d],
                        p->d.real[ch->d]);
    }
    return fmi2OK;
}

/* Dead-band update at an event.  The host's root finder stops at (or within its tolerance of) the
 * crossing, so |s| may equal d or lie a rounding error on the old side: a channel within a relative
 * 1e-10 of its band edge switches when it moves across it (the sign of s ds/dt), else when |s| has
 * passed d. */
static void update_modes(ThrusterData *d)
{
    int i;
    for (i = 0; i < NX; i++) {
        const Channel *ch = &CHANNEL[i];
        const double s = d->real[ch->state], a = fabs(s), band = d->real[ch->d];
        const double outward = s * rate(d, ch), eps = 1e-10 * (1.0 + band);
        const int on = d->integer[ch->on];
        int flip;
        if (band == 0.0) continue;
        flip = on ? (a < band - eps || (a <= band + eps && outward < 0.0))
                  : (a > band + eps || (a >= band - eps && outward > 0.0));
        if (flip) {
            d->integer[ch->on] = !on;
            d->integer[ch->switches] += 1;
            d->real[ch->t_switch] = d->time;
        }
    }
    publish(d);
}

/* Closed-form solution over [0, h] with the command held: s(t) and the time at which s reaches
 * `level` (if it does within the step; returns -1 otherwise).  See the file comment. */
typedef struct {
    double s0, c, T, R, t1, e1; /* t1: end of the linear phase (0 if none), e1 = c - s(t1) */
    double sign;
} Segment;

static Segment segment(double s0, double c, double T, double R)
{
    Segment g;
    const double e0 = c - s0;
    g.s0 = s0, g.c = c, g.T = T, g.R = R;
    g.sign = e0 >= 0.0 ? 1.0 : -1.0;
    if (fabs(e0) > R * T) {
        g.t1 = (fabs(e0) - R * T) / R;
        g.e1 = g.sign * R * T;
    } else {
        g.t1 = 0.0;
        g.e1 = e0;
    }
    return g;
}

static double segment_value(const Segment *g, double t)
{
    if (t <= g->t1) return g->s0 + g->sign * g->R * t;
    return g->c - g->e1 * exp(-(t - g->t1) / g->T);
}

static double segment_time_of(const Segment *g, double level)
{
    const double s1 = g->s0 + g->sign * g->R * g->t1;
    double ratio;
    if (g->t1 > 0.0 && (level - g->s0) * g->sign >= 0.0 && (s1 - level) * g->sign >= 0.0)
        return (level - g->s0) / (g->sign * g->R);
    ratio = (g->c - level) / g->e1; /* e(t) = c - level = e1 exp(-(t - t1) / T) */
    if (!(ratio > 0.0 && ratio <= 1.0)) return -1.0;
    return g->t1 - g->T * log(ratio);
}

/* ------------------------------------------------------------------------------------------------
 * Common functions
 * ---------------------------------------------------------------------------------------------- */
const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }

const char *fmi2GetVersion(void) { return fmi2Version; }

fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean loggingOn, size_t nCategories,
                               const fmi2String categories[])
{
    Thruster *p = (Thruster *)c;
    if (p == NULL) return fmi2Error;
    return base_set_debug_logging(&p->base, loggingOn, nCategories, categories);
}

fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String fmuGUID,
                              fmi2String fmuResourceLocation, const fmi2CallbackFunctions *functions,
                              fmi2Boolean visible, fmi2Boolean loggingOn)
{
    Thruster *p;
    FmuBase b;
    (void)fmuResourceLocation;
    (void)visible;
    if (functions == NULL) return NULL;
    memset(&b, 0, sizeof b);
    if (!base_init(&b, instanceName, fmuType, fmuGUID, THRUSTER_GUID, functions, loggingOn)) return NULL;
    p = (Thruster *)allocate(functions, 1, sizeof *p);
    if (p == NULL) {
        report(&b, fmi2Error, "fmi2Instantiate: out of memory");
        release(functions, b.instance_name);
        return NULL;
    }
    memset(p, 0, sizeof *p);
    p->base = b;
    load_defaults(&p->d);
    return (fmi2Component)p;
}

void fmi2FreeInstance(fmi2Component c)
{
    Thruster *p = (Thruster *)c;
    fmi2CallbackFunctions cb;
    if (p == NULL) return;
    cb = p->base.cb;
    release(&cb, p->base.instance_name);
    release(&cb, p);
}

fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean toleranceDefined, fmi2Real tolerance,
                               fmi2Real startTime, fmi2Boolean stopTimeDefined, fmi2Real stopTime)
{
    Thruster *p = (Thruster *)c;
    (void)toleranceDefined;
    (void)tolerance;
    (void)stopTimeDefined;
    (void)stopTime;
    if (p == NULL) return fmi2Error;
    if (!ALLOWED(p, "fmi2SetupExperiment", IN(MODE_INSTANTIATED))) return fmi2Error;
    if (!isfinite(startTime)) return fail(p, "fmi2SetupExperiment: startTime = %g is not finite", startTime);
    p->d.time = startTime;
    return fmi2OK;
}

fmi2Status fmi2EnterInitializationMode(fmi2Component c)
{
    Thruster *p = (Thruster *)c;
    if (p == NULL) return fmi2Error;
    if (!ALLOWED(p, "fmi2EnterInitializationMode", IN(MODE_INSTANTIATED))) return fmi2Error;
    p->d.mode = MODE_INITIALIZATION;
    start(&p->d);
    return fmi2OK;
}

fmi2Status fmi2ExitInitializationMode(fmi2Component c)
{
    Thruster *p = (Thruster *)c;
    if (p == NULL) return fmi2Error;
    if (!ALLOWED(p, "fmi2ExitInitializationMode", IN(MODE_INITIALIZATION))) return fmi2Error;
    if (validate(p) != fmi2OK) return fmi2Error;
    start(&p->d);
    p->d.mode = p->base.type == fmi2ModelExchange ? MODE_EVENT : MODE_STEP;
    return fmi2OK;
}

fmi2Status fmi2Terminate(fmi2Component c)
{
    Thruster *p = (Thruster *)c;
    if (p == NULL) return fmi2Error;
    if (!ALLOWED(p, "fmi2Terminate", RUNNING | IN(MODE_INITIALIZATION) | IN(MODE_ERROR))) return fmi2Error;
    if (p->d.mode != MODE_ERROR) p->d.mode = MODE_TERMINATED;
    return fmi2OK;
}

fmi2Status fmi2Reset(fmi2Component c)
{
    Thruster *p = (Thruster *)c;
    if (p == NULL) return fmi2Error;
    load_defaults(&p->d);
    return fmi2OK;
}

/* ------------------------------------------------------------------------------------------------
 * Getters and setters
 * ---------------------------------------------------------------------------------------------- */
fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Real value[])
{
    Thruster *p = (Thruster *)c;
    size_t i;
    if (p == NULL) return fmi2Error;
    if (nvr > 0 && (vr == NULL || value == NULL)) return refuse(p, "fmi2GetReal: NULL array");
    if (p->base.type == fmi2ModelExchange) publish(&p->d);
    for (i = 0; i < nvr; i++) {
        if (vr[i] >= NUM_REALS) return refuse(p, "fmi2GetReal: no Real variable has value reference %u", vr[i]);
        value[i] = p->d.real[vr[i]];
    }
    return fmi2OK;
}

fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Integer value[])
{
    Thruster *p = (Thruster *)c;
    size_t i;
    if (p == NULL) return fmi2Error;
    if (nvr > 0 && (vr == NULL || value == NULL)) return refuse(p, "fmi2GetInteger: NULL array");
    for (i = 0; i < nvr; i++) {
        if (vr[i] >= NUM_INTEGERS)
            return refuse(p, "fmi2GetInteger: no Integer variable has value reference %u", vr[i]);
        value[i] = p->d.integer[vr[i]];
    }
    return fmi2OK;
}

fmi2Status fmi2GetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Boolean value[])
{
    Thruster *p = (Thruster *)c;
    (void)value;
    if (p == NULL) return fmi2Error;
    if (nvr == 0) return fmi2OK;
    return refuse(p, "fmi2GetBoolean: this FMU has no Boolean variables (value reference %u)", vr ? vr[0] : 0u);
}

fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2String value[])
{
    Thruster *p = (Thruster *)c;
    (void)value;
    if (p == NULL) return fmi2Error;
    if (nvr == 0) return fmi2OK;
    return refuse(p, "fmi2GetString: this FMU has no String variables (value reference %u)", vr ? vr[0] : 0u);
}

fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Real value[])
{
    Thruster *p = (Thruster *)c;
    size_t i;
    int params_changed = 0;
    if (p == NULL) return fmi2Error;
    if (!ALLOWED(p, "fmi2SetReal", IN(MODE_INSTANTIATED) | IN(MODE_INITIALIZATION) | RUNNING)) return fmi2Error;
    if (nvr > 0 && (vr == NULL || value == NULL)) return refuse(p, "fmi2SetReal: NULL array");
    for (i = 0; i < nvr; i++) {
        const fmi2ValueReference r = vr[i];
        if (r >= NUM_REALS) return refuse(p, "fmi2SetReal: no Real variable has value reference %u", r);
        if (r < FIRST_INPUT) return refuse(p, "fmi2SetReal: %s cannot be set (it is computed)", REAL_NAME[r]);
        if (r >= FIRST_PARAMETER && p->d.mode != MODE_INSTANTIATED && p->d.mode != MODE_INITIALIZATION)
            return refuse(p, "fmi2SetReal: %s is a fixed parameter; it can only be set before "
                          "fmi2ExitInitializationMode", REAL_NAME[r]);
        if (!isfinite(value[i]))
            return fail(p, "fmi2SetReal: %s %s = %g is not finite", r < FIRST_PARAMETER ? "input" : "parameter",
                        REAL_NAME[r], value[i]);
        p->d.real[r] = value[i];
        params_changed |= r >= FIRST_PARAMETER;
    }
    if (params_changed) start(&p->d);
    return fmi2OK;
}

fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Integer value[])
{
    Thruster *p = (Thruster *)c;
    (void)value;
    if (p == NULL) return fmi2Error;
    if (nvr == 0) return fmi2OK;
    if (vr == NULL) return refuse(p, "fmi2SetInteger: NULL array");
    return refuse(p, "fmi2SetInteger: %s is an output and cannot be set",
                  vr[0] < NUM_INTEGERS ? INTEGER_NAME[vr[0]] : "(unknown value reference)");
}

fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Boolean value[])
{
    Thruster *p = (Thruster *)c;
    (void)value;
    if (p == NULL) return fmi2Error;
    if (nvr == 0) return fmi2OK;
    return refuse(p, "fmi2SetBoolean: this FMU has no Boolean variables (value reference %u)", vr ? vr[0] : 0u);
}

fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2String value[])
{
    Thruster *p = (Thruster *)c;
    (void)value;
    if (p == NULL) return fmi2Error;
    if (nvr == 0) return fmi2OK;
    return refuse(p, "fmi2SetString: this FMU has no String variables (value reference %u)", vr ? vr[0] : 0u);
}

/* ------------------------------------------------------------------------------------------------
 * FMU state
 * ---------------------------------------------------------------------------------------------- */
fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *FMUstate)
{
    Thruster *p = (Thruster *)c;
    ThrusterData *s;
    if (p == NULL) return fmi2Error;
    if (FMUstate == NULL) return refuse(p, "fmi2GetFMUstate: NULL pointer");
    s = (ThrusterData *)(*FMUstate != NULL ? *FMUstate : allocate(&p->base.cb, 1, sizeof *s));
    if (s == NULL) return refuse(p, "fmi2GetFMUstate: out of memory");
    *s = p->d;
    *FMUstate = s;
    return fmi2OK;
}

fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate FMUstate)
{
    Thruster *p = (Thruster *)c;
    if (p == NULL) return fmi2Error;
    if (FMUstate == NULL) return refuse(p, "fmi2SetFMUstate: NULL state");
    p->d = *(const ThrusterData *)FMUstate;
    return fmi2OK;
}

fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *FMUstate)
{
    Thruster *p = (Thruster *)c;
    if (p == NULL) return fmi2Error;
    if (FMUstate == NULL) return fmi2OK;
    release(&p->base.cb, *FMUstate);
    *FMUstate = NULL;
    return fmi2OK;
}

fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate FMUstate, size_t *size)
{
    Thruster *p = (Thruster *)c;
    (void)FMUstate;
    if (p == NULL) return fmi2Error;
    if (size == NULL) return refuse(p, "fmi2SerializedFMUstateSize: NULL pointer");
    *size = serialized_size(sizeof(ThrusterData));
    return fmi2OK;
}

fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate FMUstate, fmi2Byte serializedState[], size_t size)
{
    Thruster *p = (Thruster *)c;
    if (p == NULL) return fmi2Error;
    if (FMUstate == NULL || serializedState == NULL || size < serialized_size(sizeof(ThrusterData)))
        return refuse(p, "fmi2SerializeFMUstate: NULL pointer or buffer too small");
    serialize_payload(STATE_TAG, FMUstate, sizeof(ThrusterData), serializedState);
    return fmi2OK;
}

fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte serializedState[], size_t size,
                                   fmi2FMUstate *FMUstate)
{
    Thruster *p = (Thruster *)c;
    ThrusterData *s;
    if (p == NULL) return fmi2Error;
    if (FMUstate == NULL) return refuse(p, "fmi2DeSerializeFMUstate: NULL pointer");
    if (!payload_matches(STATE_TAG, serializedState, size, sizeof(ThrusterData)))
        return refuse(p, "fmi2DeSerializeFMUstate: %lu bytes are not a serialized state of this FMU",
                      (unsigned long)size);
    s = (ThrusterData *)(*FMUstate != NULL ? *FMUstate : allocate(&p->base.cb, 1, sizeof *s));
    if (s == NULL) return refuse(p, "fmi2DeSerializeFMUstate: out of memory");
    memcpy(s, serializedState + STATE_HEADER_SIZE, sizeof *s);
    *FMUstate = s;
    return fmi2OK;
}

static fmi2Status unsupported(fmi2Component c, const char *function)
{
    Thruster *p = (Thruster *)c;
    if (p == NULL) return fmi2Error;
    return refuse(p, "%s is not supported by this FMU", function);
}

fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference vUnknown_ref[], size_t nUnknown,
                                        const fmi2ValueReference vKnown_ref[], size_t nKnown,
                                        const fmi2Real dvKnown[], fmi2Real dvUnknown[])
{
    (void)vUnknown_ref;
    (void)nUnknown;
    (void)vKnown_ref;
    (void)nKnown;
    (void)dvKnown;
    (void)dvUnknown;
    return unsupported(c, "fmi2GetDirectionalDerivative");
}

fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                       const fmi2Integer order[], const fmi2Real value[])
{
    (void)vr;
    (void)nvr;
    (void)order;
    (void)value;
    return unsupported(c, "fmi2SetRealInputDerivatives");
}

fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                        const fmi2Integer order[], fmi2Real value[])
{
    (void)vr;
    (void)nvr;
    (void)order;
    (void)value;
    return unsupported(c, "fmi2GetRealOutputDerivatives");
}

fmi2Status fmi2CancelStep(fmi2Component c) { return unsupported(c, "fmi2CancelStep"); }

/* ------------------------------------------------------------------------------------------------
 * Co-Simulation: exact solution over the step, dead-band switches at their closed-form times
 * ---------------------------------------------------------------------------------------------- */
fmi2Status fmi2DoStep(fmi2Component c, fmi2Real currentCommunicationPoint, fmi2Real communicationStepSize,
                      fmi2Boolean noSetFMUStatePriorToCurrentPoint)
{
    Thruster *p = (Thruster *)c;
    const fmi2Real t = currentCommunicationPoint, h = communicationStepSize;
    int i;
    (void)noSetFMUStatePriorToCurrentPoint;
    if (p == NULL) return fmi2Error;
    if (p->base.type != fmi2CoSimulation) return refuse(p, "fmi2DoStep: this instance is Model Exchange");
    if (!ALLOWED(p, "fmi2DoStep", IN(MODE_STEP))) return fmi2Error;
    if (!(h > 0.0) || !isfinite(h)) return fail(p, "fmi2DoStep: communication step size %g must be > 0", h);
    for (i = 0; i < NX; i++) {
        const Channel *ch = &CHANNEL[i];
        fmi2Real *q = p->d.real;
        const Segment g = segment(q[ch->state], q[ch->cmd], q[ch->T], q[ch->R]);
        const double s_end = segment_value(&g, h), band = q[ch->d];
        double levels[2], crossing;
        int k, on = p->d.integer[ch->on];
        /* the band edges in the direction of motion: entering the band (-> off), then leaving it (-> on);
         * an edge counts as passed in the step that reaches it (s0 < L <= s_end going up) */
        levels[0] = g.sign > 0 ? -band : band;
        levels[1] = -levels[0];
        for (k = 0; k < 2 && band > 0.0; k++) {
            const double L = levels[k];
            const int passed = g.sign > 0 ? (q[ch->state] < L && s_end >= L) : (q[ch->state] > L && s_end <= L);
            if (!passed) continue;
            crossing = segment_time_of(&g, L);
            if (crossing < 0.0 || crossing > h) crossing = h; /* rounding at the step's end */
            on = k == 1;
            p->d.integer[ch->switches] += 1;
            q[ch->t_switch] = t + crossing;
        }
        if (band > 0.0 && fabs(s_end) != band && on != outside(s_end, band)) {
            on = !on; /* the step started exactly on an edge and left it */
            p->d.integer[ch->switches] += 1;
            q[ch->t_switch] = t;
        }
        q[ch->state] = s_end;
        p->d.integer[ch->on] = band > 0.0 ? on : 1;
    }
    p->d.time = t + h;
    publish(&p->d);
    return fmi2OK;
}

fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind s, fmi2Status *value)
{
    (void)s;
    (void)value;
    return unsupported(c, "fmi2GetStatus");
}

fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind s, fmi2Real *value)
{
    Thruster *p = (Thruster *)c;
    if (p == NULL) return fmi2Error;
    if (s == fmi2LastSuccessfulTime && value != NULL) {
        *value = p->d.time;
        return fmi2OK;
    }
    return refuse(p, "fmi2GetRealStatus: status kind %d is not supported", (int)s);
}

fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind s, fmi2Integer *value)
{
    (void)s;
    (void)value;
    return unsupported(c, "fmi2GetIntegerStatus");
}

fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind s, fmi2Boolean *value)
{
    Thruster *p = (Thruster *)c;
    if (p == NULL) return fmi2Error;
    if (s == fmi2Terminated && value != NULL) {
        *value = fmi2False;
        return fmi2OK;
    }
    return refuse(p, "fmi2GetBooleanStatus: status kind %d is not supported", (int)s);
}

fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind s, fmi2String *value)
{
    (void)s;
    (void)value;
    return unsupported(c, "fmi2GetStringStatus");
}

/* ------------------------------------------------------------------------------------------------
 * Model Exchange
 * ---------------------------------------------------------------------------------------------- */
#define ME_ONLY(p, fn)                                                                       \
    do {                                                                                     \
        if ((p)->base.type != fmi2ModelExchange)                                             \
            return refuse(p, "%s: this instance is Co-Simulation, not Model Exchange", fn);   \
    } while (0)

fmi2Status fmi2EnterEventMode(fmi2Component c)
{
    Thruster *p = (Thruster *)c;
    if (p == NULL) return fmi2Error;
    ME_ONLY(p, "fmi2EnterEventMode");
    if (!ALLOWED(p, "fmi2EnterEventMode", IN(MODE_EVENT) | IN(MODE_CONTINUOUS))) return fmi2Error;
    p->d.mode = MODE_EVENT;
    return fmi2OK;
}

fmi2Status fmi2NewDiscreteStates(fmi2Component c, fmi2EventInfo *info)
{
    Thruster *p = (Thruster *)c;
    if (p == NULL) return fmi2Error;
    ME_ONLY(p, "fmi2NewDiscreteStates");
    if (!ALLOWED(p, "fmi2NewDiscreteStates", IN(MODE_EVENT))) return fmi2Error;
    if (info == NULL) return refuse(p, "fmi2NewDiscreteStates: NULL pointer");
    update_modes(&p->d);
    info->newDiscreteStatesNeeded = fmi2False;
    info->terminateSimulation = fmi2False;
    info->nominalsOfContinuousStatesChanged = fmi2False;
    info->valuesOfContinuousStatesChanged = fmi2False;
    info->nextEventTimeDefined = fmi2False;
    info->nextEventTime = 0.0;
    return fmi2OK;
}

fmi2Status fmi2EnterContinuousTimeMode(fmi2Component c)
{
    Thruster *p = (Thruster *)c;
    if (p == NULL) return fmi2Error;
    ME_ONLY(p, "fmi2EnterContinuousTimeMode");
    if (!ALLOWED(p, "fmi2EnterContinuousTimeMode", IN(MODE_EVENT))) return fmi2Error;
    p->d.mode = MODE_CONTINUOUS;
    return fmi2OK;
}

fmi2Status fmi2CompletedIntegratorStep(fmi2Component c, fmi2Boolean noSetFMUStatePriorToCurrentPoint,
                                       fmi2Boolean *enterEventMode, fmi2Boolean *terminateSimulation)
{
    Thruster *p = (Thruster *)c;
    (void)noSetFMUStatePriorToCurrentPoint;
    if (p == NULL) return fmi2Error;
    ME_ONLY(p, "fmi2CompletedIntegratorStep");
    if (enterEventMode == NULL || terminateSimulation == NULL)
        return refuse(p, "fmi2CompletedIntegratorStep: NULL pointer");
    *enterEventMode = fmi2False;
    *terminateSimulation = fmi2False;
    return fmi2OK;
}

fmi2Status fmi2SetTime(fmi2Component c, fmi2Real time)
{
    Thruster *p = (Thruster *)c;
    if (p == NULL) return fmi2Error;
    ME_ONLY(p, "fmi2SetTime");
    if (!isfinite(time)) return fail(p, "fmi2SetTime: time = %g is not finite", time);
    p->d.time = time;
    return fmi2OK;
}

fmi2Status fmi2SetContinuousStates(fmi2Component c, const fmi2Real x[], size_t nx)
{
    Thruster *p = (Thruster *)c;
    size_t i;
    if (p == NULL) return fmi2Error;
    ME_ONLY(p, "fmi2SetContinuousStates");
    if (!ALLOWED(p, "fmi2SetContinuousStates", IN(MODE_EVENT) | IN(MODE_CONTINUOUS))) return fmi2Error;
    if (nx != NX || x == NULL)
        return refuse(p, "fmi2SetContinuousStates: expected %d states, got %lu", NX, (unsigned long)nx);
    for (i = 0; i < NX; i++) {
        if (!isfinite(x[i])) return fail(p, "fmi2SetContinuousStates: %s = %g is not finite",
                                         REAL_NAME[CHANNEL[i].state], x[i]);
        p->d.real[CHANNEL[i].state] = x[i];
    }
    return fmi2OK;
}

fmi2Status fmi2GetDerivatives(fmi2Component c, fmi2Real derivatives[], size_t nx)
{
    Thruster *p = (Thruster *)c;
    size_t i;
    if (p == NULL) return fmi2Error;
    ME_ONLY(p, "fmi2GetDerivatives");
    if (nx != NX || derivatives == NULL)
        return refuse(p, "fmi2GetDerivatives: expected %d derivatives, got %lu", NX, (unsigned long)nx);
    for (i = 0; i < NX; i++) derivatives[i] = rate(&p->d, &CHANNEL[i]);
    return fmi2OK;
}

fmi2Status fmi2GetEventIndicators(fmi2Component c, fmi2Real eventIndicators[], size_t ni)
{
    Thruster *p = (Thruster *)c;
    size_t i;
    if (p == NULL) return fmi2Error;
    ME_ONLY(p, "fmi2GetEventIndicators");
    if (ni != NZ || eventIndicators == NULL)
        return refuse(p, "fmi2GetEventIndicators: expected %d event indicators, got %lu", NZ, (unsigned long)ni);
    for (i = 0; i < NX; i++) {
        const Channel *ch = &CHANNEL[i];
        const fmi2Real *q = p->d.real;
        const double e = q[ch->cmd] - q[ch->state], RT = q[ch->R] * q[ch->T];
        eventIndicators[4 * i + 0] = q[ch->state] - q[ch->d]; /* dead-band: the state events */
        eventIndicators[4 * i + 1] = q[ch->state] + q[ch->d];
        eventIndicators[4 * i + 2] = e - RT; /* rate-limit kinks */
        eventIndicators[4 * i + 3] = e + RT;
    }
    return fmi2OK;
}

fmi2Status fmi2GetContinuousStates(fmi2Component c, fmi2Real x[], size_t nx)
{
    Thruster *p = (Thruster *)c;
    size_t i;
    if (p == NULL) return fmi2Error;
    ME_ONLY(p, "fmi2GetContinuousStates");
    if (nx != NX || x == NULL)
        return refuse(p, "fmi2GetContinuousStates: expected %d states, got %lu", NX, (unsigned long)nx);
    for (i = 0; i < NX; i++) x[i] = p->d.real[CHANNEL[i].state];
    return fmi2OK;
}

fmi2Status fmi2GetNominalsOfContinuousStates(fmi2Component c, fmi2Real x_nominal[], size_t nx)
{
    Thruster *p = (Thruster *)c;
    size_t i;
    if (p == NULL) return fmi2Error;
    ME_ONLY(p, "fmi2GetNominalsOfContinuousStates");
    if (nx != NX || x_nominal == NULL)
        return refuse(p, "fmi2GetNominalsOfContinuousStates: expected %d states, got %lu", NX, (unsigned long)nx);
    for (i = 0; i < NX; i++) x_nominal[i] = 1.0;
    return fmi2OK;
}
