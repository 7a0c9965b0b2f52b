/*
 * plant.c -- the iqv-cosim vessel plant as a native FMI 2.0 FMU with Model Exchange and Co-Simulation
 * in one binary (Herman 2025, eqs. 1-2; the model of plant_fmu/model.py, the interface of
 * plant_fmu/plant_slave.py).  No Python at run time.
 *
 *   eta_dot = J(psi) nu,                 eta = [x, y, psi]  [m, m, rad]
 *   M nu_dot + C(nu) nu + D(nu) nu = tau + f_d,   nu = [u, v, r]  [m/s, m/s, rad/s]
 *   tau = [sat(tau_u, tau_u_max), 0, sat(tau_r, tau_r_max)],  f_d = [f_u, f_v, f_r]
 *   c13 = -m22 v - m23 r,  c23 = m11 u + s23 m13 r  (ambiguity A3)
 *   d11 = X_u + X_uu|u| + X_ru|r|        d13 = X_r + X_rr|r| + X_ur|u|
 *   d22 = Y_v + Y_vv|v| + Y_rv|r|        d23 = Y_r + Y_vr|v| + Y_rr|r|
 *   d31 = N_u + N_uu|u| + N_vu|v| + N_ru|r|
 *   d32 = N_v + N_vv|v| + N_rv|r| + N_uv|u|
 *   d33 = N_r + N_vr|v| + N_rr|r| + N_ur|u|
 *
 * The right-hand side is written term for term as VesselDynamics.derivatives (same operations in the
 * same order, M^-1 computed once from the adjugate), so the two agree to rounding.
 *
 * Co-Simulation: fmi2DoStep does exactly what the PythonFMU plant does: saturate the inputs, hold
 * them constant over the step (zero-order hold) and take n_substeps classic RK4 substeps; the outputs
 * tau_u_applied / tau_r_applied are the saturated forces of the last step (0 before the first).
 *
 * Model Exchange: the host integrates the six states x, y, psi, u, v, r (derivatives der(x) ...);
 * the inputs are whatever the host sets at each evaluation, saturated here, so tau_u_applied /
 * tau_r_applied are sat(tau_u) / sat(tau_r) now.  The right-hand side is continuous (|u| etc. and
 * the saturation are continuous functions) but has kinks where a commanded force crosses its limit;
 * four event indicators (tau_u - tau_u_max, tau_u + tau_u_max, tau_r - tau_r_max, tau_r + tau_r_max)
 * mark them, so that a host's integrator stops and restarts there instead of stepping across them
 * with a high-order formula.  Nothing discrete changes at these events (the saturation is not
 * mode-based): the right-hand side is always the plain saturation of the inputs set.
 *
 * Errors: parameters are validated at fmi2ExitInitializationMode (M positive definite, drag >= 0,
 * limits > 0, n_substeps >= 1, s23 = +-1, finite initial state), a non-finite value passed to
 * fmi2SetReal and a state that leaves the finite range give fmi2Error with a logged message naming
 * the variable; the instance then stays in the error state until fmi2Reset (the last finite state
 * is kept).  FMU state get/set/serialize covers everything.
 *
 * Value references, names and start values come from the generated header plant_config.h
 * (orchestrator/native_build.py writes it from plant_fmu/data/<vehicle>.json and the PythonFMU
 * plant's interface).
 */

#include "fmi2_support.h"
#include "plant_config.h"

#if !defined(PLANT_GUID) || !defined(PLANT_VEHICLE) || !defined(PLANT_STATE_TAG) || !defined(PLANT_DEFAULT_REALS)
#error "plant_config.h is incomplete (generate it with orchestrator/native_build.py)"
#endif

static const char *const REAL_NAME[NUM_REALS] = PLANT_REAL_NAMES;
static const char *const INTEGER_NAME[NUM_INTEGERS] = PLANT_INTEGER_NAMES;
static const fmi2Real DEFAULT_REAL[NUM_REALS] = PLANT_DEFAULT_REALS;
static const fmi2Integer DEFAULT_INTEGER[NUM_INTEGERS] = PLANT_DEFAULT_INTEGERS;

#define NX 6  /* continuous states x, y, psi, u, v, r (value references VR_x .. VR_r) */
#define NZ 4  /* event indicators: tau_u -+ tau_u_max, tau_r -+ tau_r_max (the saturation kinks) */

/* Everything that is FMU state, as plain data (a snapshot is a copy of this struct). */
typedef struct {
    Mode mode;
    fmi2Real time;
    fmi2Real real[NUM_REALS];
    fmi2Integer integer[NUM_INTEGERS];
    /* derived from the parameters (recomputed whenever a parameter changes before initialisation ends) */
    double i11, i12, i13, i22, i23, i33;   /* M^-1 (symmetric) */
    double s23m13;                          /* s23 * m13 */
    double Phi13, Phi23, N1, N2, N3;        /* IQV coefficients, eqs. 5-8 */
    int stop_time_defined;
    fmi2Real stop_time;
    int stale;  /* Model Exchange: states or inputs changed since me_outputs last ran */
} PlantData;

typedef struct {
    FmuBase base;
    PlantData d;
} Plant;

static const char STATE_TAG[STATE_TAG_SIZE] = PLANT_STATE_TAG;

static fmi2Status fail(Plant *p, const char *fmt, ...) __attribute__((format(printf, 2, 3)));
static fmi2Status fail(Plant *p, const char *fmt, ...)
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
static double saturate(double value, double limit)
{
    return value > limit ? limit : (value < -limit ? -limit : value);
}

/* M^-1, s23 m13 and the IQV coefficients from the current parameters (no checks: see validate). */
static void derive(PlantData *d)
{
    const fmi2Real *q = d->real;
    const double m11 = q[VR_m11], m22 = q[VR_m22], m33 = q[VR_m33], m13 = q[VR_m13], m23 = q[VR_m23];
    /* M = [m11 0 m13; 0 m22 m23; m13 m23 m33]: adjugate / det */
    const double a11 = m22 * m33 - m23 * m23, a12 = m13 * m23, a13 = -m13 * m22;
    const double a22 = m11 * m33 - m13 * m13, a23 = -m11 * m23, a33 = m11 * m22;
    const double det = m11 * a11 + m13 * a13;
    d->i11 = a11 / det;
    d->i12 = a12 / det;
    d->i13 = a13 / det;
    d->i22 = a22 / det;
    d->i23 = a23 / det;
    d->i33 = a33 / det;
    d->s23m13 = (double)d->integer[VR_s23] * m13;
    d->Phi13 = -m13 / m11;
    d->Phi23 = -m23 / m22;
    d->N1 = m11;
    d->N2 = m22;
    d->N3 = m33 - m13 * m13 / m11 - m23 * m23 / m22;
}

/* The checks of plant_fmu.vehicles.validate and of the PythonFMU plant; fail() names the culprit. */
static fmi2Status validate(Plant *p)
{
    const fmi2Real *q = p->d.real;
    int i;
    for (i = FIRST_PARAMETER; i < NUM_REALS; i++) {
        if (!isfinite(q[i])) return fail(p, "parameter %s = %g is not finite", REAL_NAME[i], q[i]);
    }
    if (!(q[VR_tau_u_max] > 0.0)) return fail(p, "thrust limit tau_u_max = %g must be > 0", q[VR_tau_u_max]);
    if (!(q[VR_tau_r_max] > 0.0)) return fail(p, "thrust limit tau_r_max = %g must be > 0", q[VR_tau_r_max]);
    for (i = FIRST_DRAG; i <= LAST_DRAG; i++) {
        if (q[i] < 0.0)
            return fail(p, "drag coefficient %s = %g must be >= 0 (coefficients are magnitudes; the plant "
                        "applies -D(nu) nu)", REAL_NAME[i], q[i]);
    }
    if (!(q[VR_m11] > 0.0)) return fail(p, "m11 = %g must be > 0 (M not positive definite)", q[VR_m11]);
    if (!(q[VR_m22] > 0.0)) return fail(p, "m22 = %g must be > 0 (M not positive definite)", q[VR_m22]);
    if (!(p->d.N3 > 0.0 && isfinite(p->d.N3)))
        return fail(p, "M is not positive definite: N3 = m33 - m13^2/m11 - m23^2/m22 = %.6g <= 0 (m33=%g, "
                    "m13=%g, m23=%g)", p->d.N3, q[VR_m33], q[VR_m13], q[VR_m23]);
    if (p->d.integer[VR_n_substeps] < 1)
        return fail(p, "parameter n_substeps = %d must be >= 1", (int)p->d.integer[VR_n_substeps]);
    if (p->d.integer[VR_s23] != 1 && p->d.integer[VR_s23] != -1)
        return fail(p, "parameter s23 = %d must be +1 or -1", (int)p->d.integer[VR_s23]);
    return fmi2OK;
}

/* (x_dot, y_dot, psi_dot, u_dot, v_dot, r_dot) for total forces X, Y [N] and moment Nz [N m]
 * (VesselDynamics.derivatives, operation for operation). */
static void derivatives(const PlantData *d, double psi, double u, double v, double r, double X, double Y,
                        double Nz, double out[NX])
{
    const fmi2Real *q = d->real;
    const double au = fabs(u), av = fabs(v), ar = fabs(r);
    const double d11 = q[VR_X_u] + q[VR_X_uu] * au + q[VR_X_ru] * ar;
    const double d13 = q[VR_X_r] + q[VR_X_rr] * ar + q[VR_X_ur] * au;
    const double d22 = q[VR_Y_v] + q[VR_Y_vv] * av + q[VR_Y_rv] * ar;
    const double d23 = q[VR_Y_r] + q[VR_Y_vr] * av + q[VR_Y_rr] * ar;
    const double d31 = q[VR_N_u] + q[VR_N_uu] * au + q[VR_N_vu] * av + q[VR_N_ru] * ar;
    const double d32 = q[VR_N_v] + q[VR_N_vv] * av + q[VR_N_rv] * ar + q[VR_N_uv] * au;
    const double d33 = q[VR_N_r] + q[VR_N_vr] * av + q[VR_N_rr] * ar + q[VR_N_ur] * au;
    const double c13 = -q[VR_m22] * v - q[VR_m23] * r;
    const double c23 = q[VR_m11] * u + d->s23m13 * r;
    const double b1 = X - c13 * r - d11 * u - d13 * r;
    const double b2 = Y - c23 * r - d22 * v - d23 * r;
    const double b3 = Nz + c13 * u + c23 * v - d31 * u - d32 * v - d33 * r;
    const double c = cos(psi), s = sin(psi);
    out[0] = c * u - s * v;
    out[1] = s * u + c * v;
    out[2] = r;
    out[3] = d->i11 * b1 + d->i12 * b2 + d->i13 * b3;
    out[4] = d->i12 * b1 + d->i22 * b2 + d->i23 * b3;
    out[5] = d->i13 * b1 + d->i23 * b2 + d->i33 * b3;
}

/* zeta1..3, delta_zeta1..2, K, K1..3 from the current velocities (VesselDynamics.observe). */
static void observe(PlantData *d)
{
    fmi2Real *q = d->real;
    const double u = q[VR_u], v = q[VR_v], r = q[VR_r];
    const double z1 = u - d->Phi13 * r, z2 = v - d->Phi23 * r;
    const double K1 = 0.5 * d->N1 * z1 * z1, K2 = 0.5 * d->N2 * z2 * z2, K3 = 0.5 * d->N3 * r * r;
    q[VR_zeta1] = z1;
    q[VR_zeta2] = z2;
    q[VR_zeta3] = r;
    q[VR_K] = K1 + K2 + K3;
    q[VR_K1] = K1;
    q[VR_K2] = K2;
    q[VR_K3] = K3;
    q[VR_delta_zeta1] = z1 - u;
    q[VR_delta_zeta2] = z2 - v;
}

/* Model Exchange: the outputs that follow the current inputs, and the derivative variables. */
static void me_outputs(PlantData *d)
{
    fmi2Real *q = d->real;
    double dx[NX];
    int i;
    q[VR_tau_u_applied] = saturate(q[VR_tau_u], q[VR_tau_u_max]);
    q[VR_tau_r_applied] = saturate(q[VR_tau_r], q[VR_tau_r_max]);
    derivatives(d, q[VR_psi], q[VR_u], q[VR_v], q[VR_r], q[VR_tau_u_applied] + q[VR_f_u], q[VR_f_v],
                q[VR_tau_r_applied] + q[VR_f_r], dx);
    for (i = 0; i < NX; i++) q[FIRST_DERIVATIVE + i] = dx[i];
    observe(d);
    d->stale = 0;
}

/* Model Exchange: me_outputs only if something it depends on changed (a host reads the derivatives
 * and the outputs at the same point). */
static void me_refresh(PlantData *d)
{
    if (d->stale) me_outputs(d);
}

/* The state <- the initial-state parameters; outputs as before the first step. */
static void start(PlantData *d)
{
    fmi2Real *q = d->real;
    q[VR_x] = q[VR_x0];
    q[VR_y] = q[VR_y0];
    q[VR_psi] = q[VR_psi0];
    q[VR_u] = q[VR_u0];
    q[VR_v] = q[VR_v0];
    q[VR_r] = q[VR_r0];
    derive(d);
    d->stale = 1;
    if (d->mode != MODE_INSTANTIATED && d->mode != MODE_INITIALIZATION && d->mode != MODE_STEP) {
        me_outputs(d);
    } else {
        q[VR_tau_u_applied] = 0.0; /* no force has been applied before the first step */
        q[VR_tau_r_applied] = 0.0;
        observe(d);
    }
}

static void load_defaults(PlantData *d)
{
    memcpy(d->real, DEFAULT_REAL, sizeof d->real);
    memcpy(d->integer, DEFAULT_INTEGER, sizeof d->integer);
    d->mode = MODE_INSTANTIATED;
    d->time = 0.0;
    d->stop_time_defined = 0;
    d->stop_time = 0.0;
    start(d);
}

/* ------------------------------------------------------------------------------------------------
 * Common functions
 * ---------------------------------------------------------------------------------------------- */
const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }

const char *fmi2GetVersion(void) { return fmi2Version; }

fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean loggingOn, size_t nCategories,
                               const fmi2String categories[])
{
    Plant *p = (Plant *)c;
    if (p == NULL) return fmi2Error;
    return base_set_debug_logging(&p->base, loggingOn, nCategories, categories);
}

fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String fmuGUID,
                              fmi2String fmuResourceLocation, const fmi2CallbackFunctions *functions,
                              fmi2Boolean visible, fmi2Boolean loggingOn)
{
    Plant *p;
    FmuBase b;
    (void)fmuResourceLocation; /* no resources: the vehicle's start values are compiled in */
    (void)visible;
    if (functions == NULL) return NULL;
    memset(&b, 0, sizeof b);
    if (!base_init(&b, instanceName, fmuType, fmuGUID, PLANT_GUID, functions, loggingOn)) return NULL;
    p = (Plant *)allocate(functions, 1, sizeof *p);
    if (p == NULL) {
        report(&b, fmi2Error, "fmi2Instantiate: out of memory");
        release(functions, b.instance_name);
        return NULL;
    }
    memset(p, 0, sizeof *p);
    p->base = b;
    load_defaults(&p->d);
    log_info(&p->base, "fmi2Instantiate: vessel plant '%s' (%s), GUID %s", PLANT_VEHICLE,
             fmuType == fmi2ModelExchange ? "Model Exchange" : "Co-Simulation", PLANT_GUID);
    return (fmi2Component)p;
}

void fmi2FreeInstance(fmi2Component c)
{
    Plant *p = (Plant *)c;
    fmi2CallbackFunctions cb;
    if (p == NULL) return;
    cb = p->base.cb;
    release(&cb, p->base.instance_name);
    release(&cb, p);
}

fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean toleranceDefined, fmi2Real tolerance,
                               fmi2Real startTime, fmi2Boolean stopTimeDefined, fmi2Real stopTime)
{
    Plant *p = (Plant *)c;
    (void)toleranceDefined; /* Co-Simulation: fixed-step RK4; Model Exchange: the host's integrator */
    (void)tolerance;
    if (p == NULL) return fmi2Error;
    if (!ALLOWED(p, "fmi2SetupExperiment", IN(MODE_INSTANTIATED))) return fmi2Error;
    if (!isfinite(startTime)) return fail(p, "fmi2SetupExperiment: startTime = %g is not finite", startTime);
    if (stopTimeDefined && !(stopTime >= startTime))
        return fail(p, "fmi2SetupExperiment: stopTime = %g is before startTime = %g", stopTime, startTime);
    p->d.time = startTime;
    p->d.stop_time_defined = stopTimeDefined ? 1 : 0;
    p->d.stop_time = stopTime;
    return fmi2OK;
}

fmi2Status fmi2EnterInitializationMode(fmi2Component c)
{
    Plant *p = (Plant *)c;
    if (p == NULL) return fmi2Error;
    if (!ALLOWED(p, "fmi2EnterInitializationMode", IN(MODE_INSTANTIATED))) return fmi2Error;
    p->d.mode = MODE_INITIALIZATION;
    start(&p->d);
    return fmi2OK;
}

fmi2Status fmi2ExitInitializationMode(fmi2Component c)
{
    Plant *p = (Plant *)c;
    if (p == NULL) return fmi2Error;
    if (!ALLOWED(p, "fmi2ExitInitializationMode", IN(MODE_INITIALIZATION))) return fmi2Error;
    derive(&p->d);
    if (validate(p) != fmi2OK) return fmi2Error;
    p->d.mode = p->base.type == fmi2ModelExchange ? MODE_EVENT : MODE_STEP;
    start(&p->d);
    log_info(&p->base, "fmi2ExitInitializationMode: N3 = %.6g, n_substeps = %d, s23 = %d", p->d.N3,
             (int)p->d.integer[VR_n_substeps], (int)p->d.integer[VR_s23]);
    return fmi2OK;
}

fmi2Status fmi2Terminate(fmi2Component c)
{
    Plant *p = (Plant *)c;
    if (p == NULL) return fmi2Error;
    if (!ALLOWED(p, "fmi2Terminate", RUNNING | IN(MODE_INITIALIZATION) | IN(MODE_ERROR))) return fmi2Error;
    if (p->d.mode != MODE_ERROR) p->d.mode = MODE_TERMINATED;
    return fmi2OK;
}

fmi2Status fmi2Reset(fmi2Component c)
{
    Plant *p = (Plant *)c;
    if (p == NULL) return fmi2Error;
    load_defaults(&p->d);
    return fmi2OK;
}

/* ------------------------------------------------------------------------------------------------
 * Getters and setters
 * ---------------------------------------------------------------------------------------------- */
fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Real value[])
{
    Plant *p = (Plant *)c;
    size_t i;
    if (p == NULL) return fmi2Error;
    if (nvr > 0 && (vr == NULL || value == NULL)) return refuse(p, "fmi2GetReal: NULL array");
    if (p->d.mode == MODE_EVENT || p->d.mode == MODE_CONTINUOUS || p->d.mode == MODE_INITIALIZATION) {
        if (p->base.type == fmi2ModelExchange) me_refresh(&p->d);
    }
    for (i = 0; i < nvr; i++) {
        if (vr[i] >= NUM_REALS) return refuse(p, "fmi2GetReal: no Real variable has value reference %u", vr[i]);
        value[i] = p->d.real[vr[i]];
    }
    return fmi2OK;
}

fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Integer value[])
{
    Plant *p = (Plant *)c;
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
    Plant *p = (Plant *)c;
    (void)value;
    if (p == NULL) return fmi2Error;
    if (nvr == 0) return fmi2OK;
    return refuse(p, "fmi2GetBoolean: this FMU has no Boolean variables (value reference %u)", vr ? vr[0] : 0u);
}

fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2String value[])
{
    Plant *p = (Plant *)c;
    (void)value;
    if (p == NULL) return fmi2Error;
    if (nvr == 0) return fmi2OK;
    return refuse(p, "fmi2GetString: this FMU has no String variables (value reference %u)", vr ? vr[0] : 0u);
}

fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Real value[])
{
    Plant *p = (Plant *)c;
    size_t i;
    int params_changed = 0;
    if (p == NULL) return fmi2Error;
    if (!ALLOWED(p, "fmi2SetReal", IN(MODE_INSTANTIATED) | IN(MODE_INITIALIZATION) | RUNNING)) return fmi2Error;
    if (nvr > 0 && (vr == NULL || value == NULL)) return refuse(p, "fmi2SetReal: NULL array");
    for (i = 0; i < nvr; i++) {
        const fmi2ValueReference r = vr[i];
        if (r >= NUM_REALS) return refuse(p, "fmi2SetReal: no Real variable has value reference %u", r);
        if (r < FIRST_INPUT)
            return refuse(p, "fmi2SetReal: %s is %s and cannot be set", REAL_NAME[r],
                          r < FIRST_DERIVATIVE ? "an output" : "a state derivative");
        if (r >= FIRST_PARAMETER && p->d.mode != MODE_INSTANTIATED && p->d.mode != MODE_INITIALIZATION)
            return refuse(p, "fmi2SetReal: %s is a fixed parameter; it can only be set before "
                          "fmi2ExitInitializationMode", REAL_NAME[r]);
        if (!isfinite(value[i]))
            return fail(p, "fmi2SetReal: %s %s = %g is not finite", r <= LAST_INPUT ? "input" : "parameter",
                        REAL_NAME[r], value[i]);
        p->d.real[r] = value[i];
        params_changed |= r >= FIRST_PARAMETER;
    }
    p->d.stale = 1;
    if (params_changed) start(&p->d); /* outputs before initialisation follow the parameters */
    return fmi2OK;
}

fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Integer value[])
{
    Plant *p = (Plant *)c;
    size_t i;
    if (p == NULL) return fmi2Error;
    if (!ALLOWED(p, "fmi2SetInteger", IN(MODE_INSTANTIATED) | IN(MODE_INITIALIZATION) | RUNNING))
        return fmi2Error;
    if (nvr > 0 && (vr == NULL || value == NULL)) return refuse(p, "fmi2SetInteger: NULL array");
    for (i = 0; i < nvr; i++) {
        if (vr[i] >= NUM_INTEGERS)
            return refuse(p, "fmi2SetInteger: no Integer variable has value reference %u", vr[i]);
        if (p->d.mode != MODE_INSTANTIATED && p->d.mode != MODE_INITIALIZATION)
            return refuse(p, "fmi2SetInteger: %s is a fixed parameter; it can only be set before "
                          "fmi2ExitInitializationMode", INTEGER_NAME[vr[i]]);
        p->d.integer[vr[i]] = value[i];
    }
    start(&p->d);
    return fmi2OK;
}

fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Boolean value[])
{
    Plant *p = (Plant *)c;
    (void)value;
    if (p == NULL) return fmi2Error;
    if (nvr == 0) return fmi2OK;
    return refuse(p, "fmi2SetBoolean: this FMU has no Boolean variables (value reference %u)", vr ? vr[0] : 0u);
}

fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2String value[])
{
    Plant *p = (Plant *)c;
    (void)value;
    if (p == NULL) return fmi2Error;
    if (nvr == 0) return fmi2OK;
    return refuse(p, "fmi2SetString: this FMU has no String variables (value reference %u)", vr ? vr[0] : 0u);
}

/* ------------------------------------------------------------------------------------------------
 * FMU state: a copy of PlantData
 * ---------------------------------------------------------------------------------------------- */
fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *FMUstate)
{
    Plant *p = (Plant *)c;
    PlantData *s;
    if (p == NULL) return fmi2Error;
    if (FMUstate == NULL) return refuse(p, "fmi2GetFMUstate: NULL pointer");
    s = (PlantData *)(*FMUstate != NULL ? *FMUstate : allocate(&p->base.cb, 1, sizeof *s));
    if (s == NULL) return refuse(p, "fmi2GetFMUstate: out of memory");
    *s = p->d;
    *FMUstate = s;
    return fmi2OK;
}

fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate FMUstate)
{
    Plant *p = (Plant *)c;
    if (p == NULL) return fmi2Error;
    if (FMUstate == NULL) return refuse(p, "fmi2SetFMUstate: NULL state");
    p->d = *(const PlantData *)FMUstate;
    return fmi2OK;
}

fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *FMUstate)
{
    Plant *p = (Plant *)c;
    if (p == NULL) return fmi2Error;
    if (FMUstate == NULL) return fmi2OK;
    release(&p->base.cb, *FMUstate);
    *FMUstate = NULL;
    return fmi2OK;
}

fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate FMUstate, size_t *size)
{
    Plant *p = (Plant *)c;
    (void)FMUstate;
    if (p == NULL) return fmi2Error;
    if (size == NULL) return refuse(p, "fmi2SerializedFMUstateSize: NULL pointer");
    *size = serialized_size(sizeof(PlantData));
    return fmi2OK;
}

fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate FMUstate, fmi2Byte serializedState[], size_t size)
{
    Plant *p = (Plant *)c;
    if (p == NULL) return fmi2Error;
    if (FMUstate == NULL || serializedState == NULL) return refuse(p, "fmi2SerializeFMUstate: NULL pointer");
    if (size < serialized_size(sizeof(PlantData)))
        return refuse(p, "fmi2SerializeFMUstate: buffer of %lu bytes, %lu needed", (unsigned long)size,
                      (unsigned long)serialized_size(sizeof(PlantData)));
    serialize_payload(STATE_TAG, FMUstate, sizeof(PlantData), serializedState);
    return fmi2OK;
}

fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte serializedState[], size_t size,
                                   fmi2FMUstate *FMUstate)
{
    Plant *p = (Plant *)c;
    PlantData *s;
    if (p == NULL) return fmi2Error;
    if (FMUstate == NULL) return refuse(p, "fmi2DeSerializeFMUstate: NULL pointer");
    if (!payload_matches(STATE_TAG, serializedState, size, sizeof(PlantData)))
        return refuse(p, "fmi2DeSerializeFMUstate: %lu bytes are not a serialized state of this FMU (build %s)",
                      (unsigned long)size, PLANT_GUID);
    s = (PlantData *)(*FMUstate != NULL ? *FMUstate : allocate(&p->base.cb, 1, sizeof *s));
    if (s == NULL) return refuse(p, "fmi2DeSerializeFMUstate: out of memory");
    memcpy(s, serializedState + STATE_HEADER_SIZE, sizeof *s);
    *FMUstate = s;
    return fmi2OK;
}

/* ------------------------------------------------------------------------------------------------
 * Unsupported optional features (providesDirectionalDerivative = false, no input/output derivatives)
 * ---------------------------------------------------------------------------------------------- */
static fmi2Status unsupported(fmi2Component c, const char *function)
{
    Plant *p = (Plant *)c;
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
 * Co-Simulation
 * ---------------------------------------------------------------------------------------------- */
static const char *const STATE_LABEL[NX] = {"x", "y", "psi", "u", "v", "r"};

fmi2Status fmi2DoStep(fmi2Component c, fmi2Real currentCommunicationPoint, fmi2Real communicationStepSize,
                      fmi2Boolean noSetFMUStatePriorToCurrentPoint)
{
    Plant *p = (Plant *)c;
    const fmi2Real t = currentCommunicationPoint, h = communicationStepSize;
    double x, y, psi, u, v, r, X, Y, Nz, tu, tr, dt, hd, w, k1[NX], k2[NX], k3[NX], k4[NX], out[NX];
    fmi2Real *q;
    int n, j;
    (void)noSetFMUStatePriorToCurrentPoint;

    if (p == NULL) return fmi2Error;
    if (p->base.type != fmi2CoSimulation) return refuse(p, "fmi2DoStep: this instance is Model Exchange");
    if (p->d.mode == MODE_ERROR)
        return refuse(p, "fmi2DoStep: refusing to step: the instance is in the error state after an earlier "
                      "error; call fmi2Reset or fmi2FreeInstance");
    if (!ALLOWED(p, "fmi2DoStep", IN(MODE_STEP))) return fmi2Error;
    if (!(h > 0.0) || !isfinite(h)) return fail(p, "fmi2DoStep: communication step size %g must be > 0", h);
    if (!isfinite(t) || fabs(t - p->d.time) > 1e-9 * (1.0 + fabs(t)))
        return fail(p, "fmi2DoStep: currentCommunicationPoint = %.17g differs from the FMU's time %.17g "
                    "(steps must be contiguous)", t, p->d.time);
    q = p->d.real;
    tu = saturate(q[VR_tau_u], q[VR_tau_u_max]);
    tr = saturate(q[VR_tau_r], q[VR_tau_r_max]);
    X = tu + q[VR_f_u];
    Y = q[VR_f_v];
    Nz = tr + q[VR_f_r];
    x = q[VR_x], y = q[VR_y], psi = q[VR_psi], u = q[VR_u], v = q[VR_v], r = q[VR_r];
    n = (int)p->d.integer[VR_n_substeps];
    dt = h / n;
    for (j = 0; j < n; j++) { /* VesselDynamics.step, operation for operation */
        derivatives(&p->d, psi, u, v, r, X, Y, Nz, k1);
        hd = 0.5 * dt;
        derivatives(&p->d, psi + hd * k1[2], u + hd * k1[3], v + hd * k1[4], r + hd * k1[5], X, Y, Nz, k2);
        derivatives(&p->d, psi + hd * k2[2], u + hd * k2[3], v + hd * k2[4], r + hd * k2[5], X, Y, Nz, k3);
        derivatives(&p->d, psi + dt * k3[2], u + dt * k3[3], v + dt * k3[4], r + dt * k3[5], X, Y, Nz, k4);
        w = dt / 6.0;
        x += w * (k1[0] + 2.0 * k2[0] + 2.0 * k3[0] + k4[0]);
        y += w * (k1[1] + 2.0 * k2[1] + 2.0 * k3[1] + k4[1]);
        psi += w * (k1[2] + 2.0 * k2[2] + 2.0 * k3[2] + k4[2]);
        u += w * (k1[3] + 2.0 * k2[3] + 2.0 * k3[3] + k4[3]);
        v += w * (k1[4] + 2.0 * k2[4] + 2.0 * k3[4] + k4[4]);
        r += w * (k1[5] + 2.0 * k2[5] + 2.0 * k3[5] + k4[5]);
    }
    out[0] = x, out[1] = y, out[2] = psi, out[3] = u, out[4] = v, out[5] = r;
    for (j = 0; j < NX; j++) {
        const int i = (j + 3) % NX; /* velocities first: they blow up first and drag the positions along */
        if (!isfinite(out[i]))
            return fail(p, "state %s became %g in the step from t = %g s (plant blew up; last finite state kept)",
                        STATE_LABEL[i], out[i], t);
    }
    for (j = 0; j < NX; j++) q[VR_x + j] = out[j];
    q[VR_tau_u_applied] = tu;
    q[VR_tau_r_applied] = tr;
    observe(&p->d);
    p->d.time = t + h;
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
    Plant *p = (Plant *)c;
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
    Plant *p = (Plant *)c;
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
#define ME_ONLY(p, fn)                                                                   \
    do {                                                                                 \
        if ((p)->base.type != fmi2ModelExchange)                                         \
            return refuse(p, "%s: this instance is Co-Simulation, not Model Exchange", fn); \
    } while (0)

fmi2Status fmi2EnterEventMode(fmi2Component c)
{
    Plant *p = (Plant *)c;
    if (p == NULL) return fmi2Error;
    ME_ONLY(p, "fmi2EnterEventMode");
    if (!ALLOWED(p, "fmi2EnterEventMode", IN(MODE_EVENT) | IN(MODE_CONTINUOUS))) return fmi2Error;
    p->d.mode = MODE_EVENT;
    return fmi2OK;
}

fmi2Status fmi2NewDiscreteStates(fmi2Component c, fmi2EventInfo *info)
{
    Plant *p = (Plant *)c;
    if (p == NULL) return fmi2Error;
    ME_ONLY(p, "fmi2NewDiscreteStates");
    if (!ALLOWED(p, "fmi2NewDiscreteStates", IN(MODE_EVENT))) return fmi2Error;
    if (info == NULL) return refuse(p, "fmi2NewDiscreteStates: NULL pointer");
    info->newDiscreteStatesNeeded = fmi2False; /* no discrete states, no time events */
    info->terminateSimulation = fmi2False;
    info->nominalsOfContinuousStatesChanged = fmi2False;
    info->valuesOfContinuousStatesChanged = fmi2False;
    info->nextEventTimeDefined = fmi2False;
    info->nextEventTime = 0.0;
    return fmi2OK;
}

fmi2Status fmi2EnterContinuousTimeMode(fmi2Component c)
{
    Plant *p = (Plant *)c;
    if (p == NULL) return fmi2Error;
    ME_ONLY(p, "fmi2EnterContinuousTimeMode");
    if (!ALLOWED(p, "fmi2EnterContinuousTimeMode", IN(MODE_EVENT))) return fmi2Error;
    p->d.mode = MODE_CONTINUOUS;
    return fmi2OK;
}

fmi2Status fmi2CompletedIntegratorStep(fmi2Component c, fmi2Boolean noSetFMUStatePriorToCurrentPoint,
                                       fmi2Boolean *enterEventMode, fmi2Boolean *terminateSimulation)
{
    Plant *p = (Plant *)c;
    (void)noSetFMUStatePriorToCurrentPoint;
    if (p == NULL) return fmi2Error;
    ME_ONLY(p, "fmi2CompletedIntegratorStep");
    if (!ALLOWED(p, "fmi2CompletedIntegratorStep", IN(MODE_CONTINUOUS))) return fmi2Error;
    if (enterEventMode == NULL || terminateSimulation == NULL)
        return refuse(p, "fmi2CompletedIntegratorStep: NULL pointer");
    *enterEventMode = fmi2False;
    *terminateSimulation = fmi2False;
    return fmi2OK;
}

fmi2Status fmi2SetTime(fmi2Component c, fmi2Real time)
{
    Plant *p = (Plant *)c;
    if (p == NULL) return fmi2Error;
    ME_ONLY(p, "fmi2SetTime");
    if (!ALLOWED(p, "fmi2SetTime", IN(MODE_EVENT) | IN(MODE_CONTINUOUS))) return fmi2Error;
    if (!isfinite(time)) return fail(p, "fmi2SetTime: time = %g is not finite", time);
    p->d.time = time;
    return fmi2OK;
}

fmi2Status fmi2SetContinuousStates(fmi2Component c, const fmi2Real x[], size_t nx)
{
    Plant *p = (Plant *)c;
    size_t i;
    if (p == NULL) return fmi2Error;
    ME_ONLY(p, "fmi2SetContinuousStates");
    if (!ALLOWED(p, "fmi2SetContinuousStates", IN(MODE_EVENT) | IN(MODE_CONTINUOUS))) return fmi2Error;
    if (nx != NX || x == NULL) return refuse(p, "fmi2SetContinuousStates: expected %d states, got %lu", NX,
                                             (unsigned long)nx);
    for (i = 0; i < NX; i++) {
        if (!isfinite(x[i]))
            return fail(p, "fmi2SetContinuousStates: state %s = %g is not finite (plant blew up?)", STATE_LABEL[i],
                        x[i]);
    }
    for (i = 0; i < NX; i++) p->d.real[VR_x + i] = x[i];
    p->d.stale = 1;
    return fmi2OK;
}

fmi2Status fmi2GetDerivatives(fmi2Component c, fmi2Real derivatives_out[], size_t nx)
{
    Plant *p = (Plant *)c;
    size_t i;
    if (p == NULL) return fmi2Error;
    ME_ONLY(p, "fmi2GetDerivatives");
    if (!ALLOWED(p, "fmi2GetDerivatives", IN(MODE_INITIALIZATION) | IN(MODE_EVENT) | IN(MODE_CONTINUOUS) |
                 IN(MODE_TERMINATED)))
        return fmi2Error;
    if (nx != NX || derivatives_out == NULL)
        return refuse(p, "fmi2GetDerivatives: expected %d derivatives, got %lu", NX, (unsigned long)nx);
    me_refresh(&p->d);
    for (i = 0; i < NX; i++) derivatives_out[i] = p->d.real[FIRST_DERIVATIVE + i];
    return fmi2OK;
}

fmi2Status fmi2GetEventIndicators(fmi2Component c, fmi2Real eventIndicators[], size_t ni)
{
    Plant *p = (Plant *)c;
    const fmi2Real *q;
    if (p == NULL) return fmi2Error;
    ME_ONLY(p, "fmi2GetEventIndicators");
    if (ni != NZ || eventIndicators == NULL)
        return refuse(p, "fmi2GetEventIndicators: expected %d event indicators, got %lu", NZ, (unsigned long)ni);
    q = p->d.real;
    eventIndicators[0] = q[VR_tau_u] - q[VR_tau_u_max];
    eventIndicators[1] = q[VR_tau_u] + q[VR_tau_u_max];
    eventIndicators[2] = q[VR_tau_r] - q[VR_tau_r_max];
    eventIndicators[3] = q[VR_tau_r] + q[VR_tau_r_max];
    return fmi2OK;
}

fmi2Status fmi2GetContinuousStates(fmi2Component c, fmi2Real x[], size_t nx)
{
    Plant *p = (Plant *)c;
    size_t i;
    if (p == NULL) return fmi2Error;
    ME_ONLY(p, "fmi2GetContinuousStates");
    if (nx != NX || x == NULL) return refuse(p, "fmi2GetContinuousStates: expected %d states, got %lu", NX,
                                             (unsigned long)nx);
    for (i = 0; i < NX; i++) x[i] = p->d.real[VR_x + i];
    return fmi2OK;
}

fmi2Status fmi2GetNominalsOfContinuousStates(fmi2Component c, fmi2Real x_nominal[], size_t nx)
{
    Plant *p = (Plant *)c;
    size_t i;
    if (p == NULL) return fmi2Error;
    ME_ONLY(p, "fmi2GetNominalsOfContinuousStates");
    if (nx != NX || x_nominal == NULL)
        return refuse(p, "fmi2GetNominalsOfContinuousStates: expected %d states, got %lu", NX, (unsigned long)nx);
    for (i = 0; i < NX; i++) x_nominal[i] = 1.0;
    return fmi2OK;
}
