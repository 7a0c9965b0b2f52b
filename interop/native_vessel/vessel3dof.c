/*
 * vessel3dof.c -- a native FMI 2.0 co-simulation FMU of a 3-DOF horizontal vessel model.
 *
 * Written as an independent, third-party-style implementation of the model used by iqv-cosim
 * (Herman 2025, eqs. 1-2 and Appendix A; signs per docs/design.md section 2),
 * for interoperability and cross-checking.  It shares no code with the Python plant.
 *
 *   eta_dot = J(psi) nu,                 eta = [x, y, psi]   (north, east, heading)
 *   M nu_dot + C(nu) nu + D(nu) nu = tau + f,   nu = [u, v, r]  (surge, sway, yaw rate)
 *
 *   J(psi) = [cos -sin 0; sin cos 0; 0 0 1]
 *   M      = [m11 0 m13; 0 m22 m23; m13 m23 m33]            (full symmetric, must be pos. definite)
 *   C(nu)  = [0 0 c13; 0 0 c23; -c13 -c23 0],  c13 = -m22 v - m23 r,  c23 = m11 u + s23 m13 r
 *   D(nu)  = [d11 0 d13; 0 d22 d23; d31 d32 d33] with (all coefficients are magnitudes >= 0)
 *            d11 = X_u + X_uu|u| + X_ru|r|        d13 = X_r + X_rr|r| + X_ur|u|
 *            d22 = Y_v + Y_vv|v| + Y_rv|r|        d23 = Y_r + Y_vr|v| + Y_rr|r|
 *            d31 = N_u + N_uu|u| + N_vu|v| + N_ru|r|
 *            d32 = N_v + N_vv|v| + N_rv|r| + N_uv|u|
 *            d33 = N_r + N_vr|v| + N_rr|r| + N_ur|u|
 *   tau    = [sat(force[1], tau_u_max), 0, sat(force[3], tau_r_max)]   (underactuated: no sway thrust)
 *   f      = [disturbance[1], disturbance[2], disturbance[3]]          (added after saturation)
 *
 * Interface (OSP style: arrays with 1-based indices; angles in degrees at the interface):
 *   outputs     position[1..3]  [m, m, deg]      velocity[1..3] [m/s, m/s, deg/s]
 *               appliedForce[1] [N], appliedForce[3] [N.m]  (saturated thrust of the last step, 0 before)
 *   inputs      force[1] [N] surge thrust, force[2] [N] IGNORED (no sway actuator; a warning is logged
 *               once if it is non-zero), force[3] [N.m] yaw moment, disturbance[1..3] [N, N, N.m]
 *   parameters  initialPosition[1..3] [m, m, deg], initialVelocity[1..3] [m/s, m/s, deg/s],
 *               the model parameters under the iqv-cosim names (m11 .. m23, X_u .. N_ur,
 *               tau_u_max, tau_r_max), Integer n_substeps (RK4 substeps per step) and s23 (+1/-1).
 *   Internally the state is kept in SI units (rad, rad/s); the heading is not wrapped.
 *
 * Numerics: classic fixed-step RK4, n_substeps equal substeps per communication step, all inputs
 * held constant over the communication step.  nu_dot is obtained with a Cholesky factorisation of
 * M computed once at fmi2ExitInitializationMode (which doubles as the positive-definiteness check).
 *
 * Errors: parameters are validated at fmi2ExitInitializationMode; a non-finite value passed to
 * fmi2SetReal, or a state that becomes non-finite in fmi2DoStep, gives fmi2Error.  Every error is
 * reported through the logger callback (category logStatusError) with a message naming the variable,
 * and the instance then stays in an error state until fmi2Reset or fmi2FreeInstance.
 * Errors and warnings are always logged; informational messages (category logAll) only when
 * logging is on.
 *
 * Build: see build.py (gcc -O2 -shared -fPIC -std=c99 -Wall -Wextra -Werror ... -lm); the generated
 * header vessel3dof_config.h provides the GUID and the start values read from the vehicle data file.
 */

#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2Functions.h"

/* ------------------------------------------------------------------------------------------------
 * Value references.  build.py reads this enum and the name table below to write modelDescription.xml,
 * so the numbers and names here are the only definition.
 * ---------------------------------------------------------------------------------------------- */
enum RealRef {
    VR_POS_N = 0,        /* position[1]   north [m]          output */
    VR_POS_E = 1,        /* position[2]   east [m]           output */
    VR_POS_HDG = 2,      /* position[3]   heading [deg]      output */
    VR_VEL_U = 3,        /* velocity[1]   surge [m/s]        output */
    VR_VEL_V = 4,        /* velocity[2]   sway [m/s]         output */
    VR_VEL_R = 5,        /* velocity[3]   yaw rate [deg/s]   output */
    VR_APPLIED_U = 6,    /* appliedForce[1] [N]              output */
    VR_APPLIED_R = 7,    /* appliedForce[3] [N.m]            output */
    VR_FORCE_U = 8,      /* force[1] [N]                     input  */
    VR_FORCE_V = 9,      /* force[2] [N] (ignored)           input  */
    VR_FORCE_R = 10,     /* force[3] [N.m]                   input  */
    VR_DIST_U = 11,      /* disturbance[1] [N]               input  */
    VR_DIST_V = 12,      /* disturbance[2] [N]               input  */
    VR_DIST_R = 13,      /* disturbance[3] [N.m]             input  */
    VR_INIT_N = 14,      /* initialPosition[1] [m]           parameter */
    VR_INIT_E = 15,      /* initialPosition[2] [m]           parameter */
    VR_INIT_HDG = 16,    /* initialPosition[3] [deg]         parameter */
    VR_INIT_U = 17,      /* initialVelocity[1] [m/s]         parameter */
    VR_INIT_V = 18,      /* initialVelocity[2] [m/s]         parameter */
    VR_INIT_R = 19,      /* initialVelocity[3] [deg/s]       parameter */
    VR_M11 = 20,         /* model parameters (iqv-cosim names), all parameters from here on */
    VR_M22 = 21,
    VR_M33 = 22,
    VR_M13 = 23,
    VR_M23 = 24,
    VR_X_U = 25,
    VR_X_UU = 26,
    VR_X_RU = 27,
    VR_X_R = 28,
    VR_X_RR = 29,
    VR_X_UR = 30,
    VR_Y_V = 31,
    VR_Y_VV = 32,
    VR_Y_RV = 33,
    VR_Y_R = 34,
    VR_Y_VR = 35,
    VR_Y_RR = 36,
    VR_N_U = 37,
    VR_N_UU = 38,
    VR_N_VU = 39,
    VR_N_RU = 40,
    VR_N_V = 41,
    VR_N_VV = 42,
    VR_N_RV = 43,
    VR_N_UV = 44,
    VR_N_R = 45,
    VR_N_VR = 46,
    VR_N_RR = 47,
    VR_N_UR = 48,
    VR_TAU_U_MAX = 49,
    VR_TAU_R_MAX = 50,
    NUM_REALS = 51
};

enum IntegerRef {
    VR_N_SUBSTEPS = 0,   /* n_substeps  RK4 substeps per communication step   parameter */
    VR_S23 = 1,          /* s23         sign of m13 in c23 (+1 or -1)         parameter */
    NUM_INTEGERS = 2
};

static const char *const REAL_NAME[NUM_REALS] = {
    [VR_POS_N] = "position[1]",
    [VR_POS_E] = "position[2]",
    [VR_POS_HDG] = "position[3]",
    [VR_VEL_U] = "velocity[1]",
    [VR_VEL_V] = "velocity[2]",
    [VR_VEL_R] = "velocity[3]",
    [VR_APPLIED_U] = "appliedForce[1]",
    [VR_APPLIED_R] = "appliedForce[3]",
    [VR_FORCE_U] = "force[1]",
    [VR_FORCE_V] = "force[2]",
    [VR_FORCE_R] = "force[3]",
    [VR_DIST_U] = "disturbance[1]",
    [VR_DIST_V] = "disturbance[2]",
    [VR_DIST_R] = "disturbance[3]",
    [VR_INIT_N] = "initialPosition[1]",
    [VR_INIT_E] = "initialPosition[2]",
    [VR_INIT_HDG] = "initialPosition[3]",
    [VR_INIT_U] = "initialVelocity[1]",
    [VR_INIT_V] = "initialVelocity[2]",
    [VR_INIT_R] = "initialVelocity[3]",
    [VR_M11] = "m11",
    [VR_M22] = "m22",
    [VR_M33] = "m33",
    [VR_M13] = "m13",
    [VR_M23] = "m23",
    [VR_X_U] = "X_u",
    [VR_X_UU] = "X_uu",
    [VR_X_RU] = "X_ru",
    [VR_X_R] = "X_r",
    [VR_X_RR] = "X_rr",
    [VR_X_UR] = "X_ur",
    [VR_Y_V] = "Y_v",
    [VR_Y_VV] = "Y_vv",
    [VR_Y_RV] = "Y_rv",
    [VR_Y_R] = "Y_r",
    [VR_Y_VR] = "Y_vr",
    [VR_Y_RR] = "Y_rr",
    [VR_N_U] = "N_u",
    [VR_N_UU] = "N_uu",
    [VR_N_VU] = "N_vu",
    [VR_N_RU] = "N_ru",
    [VR_N_V] = "N_v",
    [VR_N_VV] = "N_vv",
    [VR_N_RV] = "N_rv",
    [VR_N_UV] = "N_uv",
    [VR_N_R] = "N_r",
    [VR_N_VR] = "N_vr",
    [VR_N_RR] = "N_rr",
    [VR_N_UR] = "N_ur",
    [VR_TAU_U_MAX] = "tau_u_max",
    [VR_TAU_R_MAX] = "tau_r_max",
};

static const char *const INTEGER_NAME[NUM_INTEGERS] = {
    [VR_N_SUBSTEPS] = "n_substeps",
    [VR_S23] = "s23",
};

/* The generated configuration: VESSEL_GUID, VESSEL_VEHICLE, VESSEL_DEFAULT_REALS (designated
 * initialisers of the parameter and input start values), VESSEL_DEFAULT_N_SUBSTEPS, VESSEL_DEFAULT_S23. */
#include "vessel3dof_config.h"

#if !defined(VESSEL_GUID) || !defined(VESSEL_DEFAULT_REALS) || !defined(VESSEL_DEFAULT_N_SUBSTEPS) \
    || !defined(VESSEL_DEFAULT_S23) || !defined(VESSEL_VEHICLE)
#error "vessel3dof_config.h is incomplete (generate it with interop/native_vessel/build.py)"
#endif

static const fmi2Real DEFAULT_REAL[NUM_REALS] = VESSEL_DEFAULT_REALS;

#define FIRST_OUTPUT VR_POS_N
#define LAST_OUTPUT VR_APPLIED_R
#define FIRST_INPUT VR_FORCE_U
#define LAST_INPUT VR_DIST_R
#define FIRST_PARAMETER VR_INIT_N
#define FIRST_DRAG VR_X_U
#define LAST_DRAG VR_N_UR

static const double PI = 3.14159265358979323846;
#define DEG_PER_RAD (180.0 / PI)
#define RAD_PER_DEG (PI / 180.0)

/* ------------------------------------------------------------------------------------------------
 * Instance
 * ---------------------------------------------------------------------------------------------- */
typedef enum { MODE_INSTANTIATED, MODE_INITIALIZATION, MODE_STEP, MODE_TERMINATED, MODE_ERROR } Mode;

static const char *const MODE_NAME[] = {"instantiated", "initialization mode", "step mode", "terminated",
                                        "error"};

enum { LOG_ALL = 0, LOG_WARNING = 1, LOG_ERROR = 2, NUM_LOG_CATEGORIES = 3 };
static const char *const LOG_CATEGORY[NUM_LOG_CATEGORIES] = {"logAll", "logStatusWarning", "logStatusError"};

typedef struct {
    /* environment */
    char *instance_name;
    fmi2CallbackFunctions cb;
    int logging_on;
    int log_enabled[NUM_LOG_CATEGORIES];
    Mode mode;

    /* variables: parameters, inputs and the last outputs as the master sees them */
    fmi2Real real[NUM_REALS];
    fmi2Integer integer[NUM_INTEGERS];

    /* derived at fmi2ExitInitializationMode */
    double L[3][3];     /* Cholesky factor of M (lower triangular) */
    double s23;

    /* continuous state in SI units: x, y, psi [m, m, rad], u, v, r [m/s, m/s, rad/s] */
    double state[6];
    double time;
    double stop_time;
    int stop_time_defined;
    int warned_sway_force;
} Instance;

/* ------------------------------------------------------------------------------------------------
 * Logging and memory
 * ---------------------------------------------------------------------------------------------- */
static void vlog_message(const Instance *inst, fmi2Status status, int category, const char *fmt, va_list ap)
{
    char raw[1024];
    char escaped[2 * sizeof raw];
    size_t i, j;

    if (inst == NULL || inst->cb.logger == NULL) return;
    if (status == fmi2OK && !(inst->logging_on && inst->log_enabled[category])) return;
    vsnprintf(raw, sizeof raw, fmt, ap);
    /* the logger's message is itself a printf format (FMI 2.0 sec. 2.1.5): escape '%' */
    for (i = 0, j = 0; raw[i] != '\0' && j + 2 < sizeof escaped; i++) {
        escaped[j++] = raw[i];
        if (raw[i] == '%') escaped[j++] = '%';
    }
    escaped[j] = '\0';
    inst->cb.logger(inst->cb.componentEnvironment, inst->instance_name, status, LOG_CATEGORY[category],
                    escaped);
}

static void log_info(const Instance *inst, const char *fmt, ...) __attribute__((format(printf, 2, 3)));
static void log_info(const Instance *inst, const char *fmt, ...)
{
    va_list ap;
    va_start(ap, fmt);
    vlog_message(inst, fmi2OK, LOG_ALL, fmt, ap);
    va_end(ap);
}

static void log_warning(const Instance *inst, const char *fmt, ...) __attribute__((format(printf, 2, 3)));
static void log_warning(const Instance *inst, const char *fmt, ...)
{
    va_list ap;
    va_start(ap, fmt);
    vlog_message(inst, fmi2Warning, LOG_WARNING, fmt, ap);
    va_end(ap);
}

/* Log an error, put the instance into the error state and return fmi2Error. */
static fmi2Status fail(Instance *inst, const char *fmt, ...) __attribute__((format(printf, 2, 3)));
static fmi2Status fail(Instance *inst, const char *fmt, ...)
{
    va_list ap;
    va_start(ap, fmt);
    vlog_message(inst, fmi2Error, LOG_ERROR, fmt, ap);
    va_end(ap);
    inst->mode = MODE_ERROR;
    return fmi2Error;
}

/* An error that does not change the instance's state (a call in the wrong state). */
static fmi2Status refuse(const Instance *inst, const char *fmt, ...) __attribute__((format(printf, 2, 3)));
static fmi2Status refuse(const Instance *inst, const char *fmt, ...)
{
    va_list ap;
    va_start(ap, fmt);
    vlog_message(inst, fmi2Error, LOG_ERROR, fmt, ap);
    va_end(ap);
    return fmi2Error;
}

static void *allocate(const fmi2CallbackFunctions *cb, size_t n, size_t size)
{
    return cb->allocateMemory ? cb->allocateMemory(n, size) : calloc(n, size);
}

static void release(const fmi2CallbackFunctions *cb, void *p)
{
    if (p == NULL) return;
    if (cb->freeMemory) cb->freeMemory(p);
    else free(p);
}

/* Checks common to every function that takes an instance. */
static int mode_allowed(const Instance *inst, const char *function, unsigned allowed_mask)
{
    if (allowed_mask & (1u << inst->mode)) return 1;
    refuse(inst, "%s is not allowed in state '%s'", function, MODE_NAME[inst->mode]);
    return 0;
}

#define IN(m) (1u << (m))
#define ANY_MODE (IN(MODE_INSTANTIATED) | IN(MODE_INITIALIZATION) | IN(MODE_STEP) | IN(MODE_TERMINATED) | IN(MODE_ERROR))

/* ------------------------------------------------------------------------------------------------
 * The model
 * ---------------------------------------------------------------------------------------------- */
static void load_defaults(Instance *inst)
{
    memcpy(inst->real, DEFAULT_REAL, sizeof inst->real);
    inst->integer[VR_N_SUBSTEPS] = VESSEL_DEFAULT_N_SUBSTEPS;
    inst->integer[VR_S23] = VESSEL_DEFAULT_S23;
    inst->warned_sway_force = 0;
}

/* state <- initial-state parameters; outputs <- state (used until the first step) */
static void start_from_parameters(Instance *inst)
{
    const fmi2Real *p = inst->real;
    inst->state[0] = p[VR_INIT_N];
    inst->state[1] = p[VR_INIT_E];
    inst->state[2] = p[VR_INIT_HDG] * RAD_PER_DEG;
    inst->state[3] = p[VR_INIT_U];
    inst->state[4] = p[VR_INIT_V];
    inst->state[5] = p[VR_INIT_R] * RAD_PER_DEG;
    inst->real[VR_APPLIED_U] = 0.0;
    inst->real[VR_APPLIED_R] = 0.0;
}

static void publish_state(Instance *inst)
{
    inst->real[VR_POS_N] = inst->state[0];
    inst->real[VR_POS_E] = inst->state[1];
    inst->real[VR_POS_HDG] = inst->state[2] * DEG_PER_RAD;
    inst->real[VR_VEL_U] = inst->state[3];
    inst->real[VR_VEL_V] = inst->state[4];
    inst->real[VR_VEL_R] = inst->state[5] * DEG_PER_RAD;
}

/* Validate the parameters and factorise M = L L^T.  Returns fmi2OK or fail(). */
static fmi2Status prepare_model(Instance *inst)
{
    const fmi2Real *p = inst->real;
    double M[3][3];
    int i, j, k;

    for (i = FIRST_PARAMETER; i < NUM_REALS; i++) {
        if (!isfinite(p[i])) return fail(inst, "parameter %s = %g is not finite", REAL_NAME[i], p[i]);
    }
    for (i = FIRST_DRAG; i <= LAST_DRAG; i++) {
        if (p[i] < 0.0)
            return fail(inst, "parameter %s = %g must be >= 0: drag coefficients are magnitudes "
                        "(the model applies -D(nu) nu)", REAL_NAME[i], p[i]);
    }
    if (!(p[VR_TAU_U_MAX] > 0.0)) return fail(inst, "parameter tau_u_max = %g must be > 0", p[VR_TAU_U_MAX]);
    if (!(p[VR_TAU_R_MAX] > 0.0)) return fail(inst, "parameter tau_r_max = %g must be > 0", p[VR_TAU_R_MAX]);
    if (inst->integer[VR_N_SUBSTEPS] < 1)
        return fail(inst, "parameter n_substeps = %d must be >= 1", (int)inst->integer[VR_N_SUBSTEPS]);
    if (inst->integer[VR_S23] != 1 && inst->integer[VR_S23] != -1)
        return fail(inst, "parameter s23 = %d must be +1 or -1", (int)inst->integer[VR_S23]);

    M[0][0] = p[VR_M11]; M[0][1] = 0.0;       M[0][2] = p[VR_M13];
    M[1][0] = 0.0;       M[1][1] = p[VR_M22]; M[1][2] = p[VR_M23];
    M[2][0] = p[VR_M13]; M[2][1] = p[VR_M23]; M[2][2] = p[VR_M33];

    /* Cholesky M = L L^T; a non-positive pivot means M is not positive definite */
    memset(inst->L, 0, sizeof inst->L);
    for (j = 0; j < 3; j++) {
        double d = M[j][j];
        for (k = 0; k < j; k++) d -= inst->L[j][k] * inst->L[j][k];
        if (!(d > 0.0)) {
            if (j == 0)
                return fail(inst, "the inertia matrix M is not positive definite: parameter m11 = %g must be > 0",
                            p[VR_M11]);
            if (j == 1)
                return fail(inst, "the inertia matrix M is not positive definite: parameter m22 = %g must be > 0",
                            p[VR_M22]);
            return fail(inst, "the inertia matrix M is not positive definite: m33 - m13^2/m11 - m23^2/m22 = %g "
                        "<= 0 (parameters m33 = %g, m13 = %g, m23 = %g, m11 = %g, m22 = %g)",
                        d, p[VR_M33], p[VR_M13], p[VR_M23], p[VR_M11], p[VR_M22]);
        }
        inst->L[j][j] = sqrt(d);
        for (i = j + 1; i < 3; i++) {
            double s = M[i][j];
            for (k = 0; k < j; k++) s -= inst->L[i][k] * inst->L[j][k];
            inst->L[i][j] = s / inst->L[j][j];
        }
    }
    inst->s23 = (double)inst->integer[VR_S23];

    for (i = VR_INIT_N; i <= VR_INIT_R; i++) {
        if (!isfinite(p[i])) return fail(inst, "initial state %s = %g is not finite", REAL_NAME[i], p[i]);
    }
    return fmi2OK;
}

/* Right-hand side: s = [x, y, psi, u, v, r] (only psi, u, v, r are used), F = [X, Y, N] total force. */
static void rhs(const Instance *inst, const double s[6], const double F[3], double ds[6])
{
    const fmi2Real *p = inst->real;
    const double psi = s[2], u = s[3], v = s[4], r = s[5];
    const double au = fabs(u), av = fabs(v), ar = fabs(r);
    double d11, d13, d22, d23, d31, d32, d33, c13, c23, b[3], y[3];
    int i, k;

    d11 = p[VR_X_U] + p[VR_X_UU] * au + p[VR_X_RU] * ar;
    d13 = p[VR_X_R] + p[VR_X_RR] * ar + p[VR_X_UR] * au;
    d22 = p[VR_Y_V] + p[VR_Y_VV] * av + p[VR_Y_RV] * ar;
    d23 = p[VR_Y_R] + p[VR_Y_VR] * av + p[VR_Y_RR] * ar;
    d31 = p[VR_N_U] + p[VR_N_UU] * au + p[VR_N_VU] * av + p[VR_N_RU] * ar;
    d32 = p[VR_N_V] + p[VR_N_VV] * av + p[VR_N_RV] * ar + p[VR_N_UV] * au;
    d33 = p[VR_N_R] + p[VR_N_VR] * av + p[VR_N_RR] * ar + p[VR_N_UR] * au;

    c13 = -p[VR_M22] * v - p[VR_M23] * r;
    c23 = p[VR_M11] * u + inst->s23 * p[VR_M13] * r;

    /* b = tau + f - C(nu) nu - D(nu) nu */
    b[0] = F[0] - c13 * r - (d11 * u + d13 * r);
    b[1] = F[1] - c23 * r - (d22 * v + d23 * r);
    b[2] = F[2] + c13 * u + c23 * v - (d31 * u + d32 * v + d33 * r);

    /* M nu_dot = b with M = L L^T: forward then backward substitution */
    for (i = 0; i < 3; i++) {
        y[i] = b[i];
        for (k = 0; k < i; k++) y[i] -= inst->L[i][k] * y[k];
        y[i] /= inst->L[i][i];
    }
    for (i = 2; i >= 0; i--) {
        for (k = i + 1; k < 3; k++) y[i] -= inst->L[k][i] * y[k];
        y[i] /= inst->L[i][i];
    }

    ds[0] = cos(psi) * u - sin(psi) * v;
    ds[1] = sin(psi) * u + cos(psi) * v;
    ds[2] = r;
    ds[3] = y[0];
    ds[4] = y[1];
    ds[5] = y[2];
}

static double saturate(double value, double limit)
{
    if (value > limit) return limit;
    if (value < -limit) return -limit;
    return value;
}

/* ------------------------------------------------------------------------------------------------
 * FMI 2.0 common functions
 * ---------------------------------------------------------------------------------------------- */
const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }

const char *fmi2GetVersion(void) { return fmi2Version; }

fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean loggingOn, size_t nCategories,
                               const fmi2String categories[])
{
    Instance *inst = (Instance *)c;
    size_t i;
    int k;
    if (inst == NULL) return fmi2Error;
    if (!mode_allowed(inst, "fmi2SetDebugLogging", ANY_MODE)) return fmi2Error;
    inst->logging_on = loggingOn ? 1 : 0;
    if (nCategories == 0) {
        for (k = 0; k < NUM_LOG_CATEGORIES; k++) inst->log_enabled[k] = loggingOn ? 1 : 0;
        return fmi2OK;
    }
    for (i = 0; i < nCategories; i++) {
        int found = 0;
        for (k = 0; k < NUM_LOG_CATEGORIES; k++) {
            if (categories[i] != NULL && strcmp(categories[i], LOG_CATEGORY[k]) == 0) {
                inst->log_enabled[k] = loggingOn ? 1 : 0;
                found = 1;
            }
        }
        if (!found)
            return refuse(inst, "fmi2SetDebugLogging: unknown log category '%s' (known: logAll, "
                          "logStatusWarning, logStatusError)", categories[i] ? categories[i] : "(null)");
    }
    return fmi2OK;
}

fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String fmuGUID,
                              fmi2String fmuResourceLocation, const fmi2CallbackFunctions *functions,
                              fmi2Boolean visible, fmi2Boolean loggingOn)
{
    Instance tmp, *inst;
    size_t len;
    int k;
    (void)fmuResourceLocation; /* the FMU needs no resources: the vehicle data are compiled in */
    (void)visible;

    if (functions == NULL) return NULL;
    memset(&tmp, 0, sizeof tmp);
    tmp.cb = *functions;
    tmp.instance_name = (char *)(instanceName ? instanceName : "?");
    tmp.logging_on = 1;
    for (k = 0; k < NUM_LOG_CATEGORIES; k++) tmp.log_enabled[k] = 1;

    if (instanceName == NULL || instanceName[0] == '\0') {
        refuse(&tmp, "fmi2Instantiate: an instance name is required");
        return NULL;
    }
    if (fmuType != fmi2CoSimulation) {
        refuse(&tmp, "fmi2Instantiate: this FMU supports co-simulation only (fmuType = %d)", (int)fmuType);
        return NULL;
    }
    if (fmuGUID == NULL || strcmp(fmuGUID, VESSEL_GUID) != 0) {
        refuse(&tmp, "fmi2Instantiate: GUID mismatch: the master passed '%s', the binary is '%s' "
               "(modelDescription.xml and binary from different builds?)", fmuGUID ? fmuGUID : "(null)",
               VESSEL_GUID);
        return NULL;
    }

    inst = (Instance *)allocate(functions, 1, sizeof *inst);
    if (inst == NULL) {
        refuse(&tmp, "fmi2Instantiate: out of memory");
        return NULL;
    }
    memset(inst, 0, sizeof *inst);
    inst->cb = *functions;
    len = strlen(instanceName);
    inst->instance_name = (char *)allocate(functions, len + 1, 1);
    if (inst->instance_name == NULL) {
        release(functions, inst);
        refuse(&tmp, "fmi2Instantiate: out of memory");
        return NULL;
    }
    memcpy(inst->instance_name, instanceName, len + 1);
    inst->logging_on = loggingOn ? 1 : 0;
    for (k = 0; k < NUM_LOG_CATEGORIES; k++) inst->log_enabled[k] = 1;
    inst->mode = MODE_INSTANTIATED;
    load_defaults(inst);
    start_from_parameters(inst);
    publish_state(inst);
    log_info(inst, "fmi2Instantiate: 3-DOF vessel '%s', GUID %s", VESSEL_VEHICLE, VESSEL_GUID);
    return (fmi2Component)inst;
}

void fmi2FreeInstance(fmi2Component c)
{
    Instance *inst = (Instance *)c;
    fmi2CallbackFunctions cb;
    if (inst == NULL) return;
    cb = inst->cb;
    release(&cb, inst->instance_name);
    release(&cb, inst);
}

fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean toleranceDefined, fmi2Real tolerance,
                               fmi2Real startTime, fmi2Boolean stopTimeDefined, fmi2Real stopTime)
{
    Instance *inst = (Instance *)c;
    (void)toleranceDefined; /* fixed-step RK4: no tolerance */
    (void)tolerance;
    if (inst == NULL) return fmi2Error;
    if (!mode_allowed(inst, "fmi2SetupExperiment", IN(MODE_INSTANTIATED))) return fmi2Error;
    if (!isfinite(startTime)) return fail(inst, "fmi2SetupExperiment: startTime = %g is not finite", startTime);
    if (stopTimeDefined && !(stopTime >= startTime))
        return fail(inst, "fmi2SetupExperiment: stopTime = %g is before startTime = %g", stopTime, startTime);
    inst->time = startTime;
    inst->stop_time_defined = stopTimeDefined ? 1 : 0;
    inst->stop_time = stopTime;
    return fmi2OK;
}

fmi2Status fmi2EnterInitializationMode(fmi2Component c)
{
    Instance *inst = (Instance *)c;
    if (inst == NULL) return fmi2Error;
    if (!mode_allowed(inst, "fmi2EnterInitializationMode", IN(MODE_INSTANTIATED))) return fmi2Error;
    inst->mode = MODE_INITIALIZATION;
    start_from_parameters(inst);
    publish_state(inst);
    return fmi2OK;
}

fmi2Status fmi2ExitInitializationMode(fmi2Component c)
{
    Instance *inst = (Instance *)c;
    fmi2Status status;
    if (inst == NULL) return fmi2Error;
    if (!mode_allowed(inst, "fmi2ExitInitializationMode", IN(MODE_INITIALIZATION))) return fmi2Error;
    status = prepare_model(inst);
    if (status != fmi2OK) return status;
    start_from_parameters(inst);
    publish_state(inst);
    inst->mode = MODE_STEP;
    log_info(inst, "fmi2ExitInitializationMode: N3 = m33 - m13^2/m11 - m23^2/m22 = %.6g, n_substeps = %d, "
             "s23 = %d", inst->L[2][2] * inst->L[2][2], (int)inst->integer[VR_N_SUBSTEPS],
             (int)inst->integer[VR_S23]);
    return fmi2OK;
}

fmi2Status fmi2Terminate(fmi2Component c)
{
    Instance *inst = (Instance *)c;
    if (inst == NULL) return fmi2Error;
    if (!mode_allowed(inst, "fmi2Terminate", IN(MODE_INITIALIZATION) | IN(MODE_STEP) | IN(MODE_ERROR)))
        return fmi2Error;
    if (inst->mode != MODE_ERROR) inst->mode = MODE_TERMINATED;
    return fmi2OK;
}

fmi2Status fmi2Reset(fmi2Component c)
{
    Instance *inst = (Instance *)c;
    if (inst == NULL) return fmi2Error;
    inst->mode = MODE_INSTANTIATED;
    inst->time = 0.0;
    inst->stop_time_defined = 0;
    load_defaults(inst);
    start_from_parameters(inst);
    publish_state(inst);
    return fmi2OK;
}

/* ------------------------------------------------------------------------------------------------
 * Getters and setters
 * ---------------------------------------------------------------------------------------------- */
fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Real value[])
{
    Instance *inst = (Instance *)c;
    size_t i;
    if (inst == NULL) return fmi2Error;
    if (nvr > 0 && (vr == NULL || value == NULL)) return refuse(inst, "fmi2GetReal: NULL array");
    for (i = 0; i < nvr; i++) {
        if (vr[i] >= NUM_REALS) return refuse(inst, "fmi2GetReal: no Real variable has value reference %u", vr[i]);
        value[i] = inst->real[vr[i]];
    }
    return fmi2OK;
}

fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Integer value[])
{
    Instance *inst = (Instance *)c;
    size_t i;
    if (inst == NULL) return fmi2Error;
    if (nvr > 0 && (vr == NULL || value == NULL)) return refuse(inst, "fmi2GetInteger: NULL array");
    for (i = 0; i < nvr; i++) {
        if (vr[i] >= NUM_INTEGERS)
            return refuse(inst, "fmi2GetInteger: no Integer variable has value reference %u", vr[i]);
        value[i] = inst->integer[vr[i]];
    }
    return fmi2OK;
}

fmi2Status fmi2GetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Boolean value[])
{
    Instance *inst = (Instance *)c;
    (void)value;
    if (inst == NULL) return fmi2Error;
    if (nvr == 0) return fmi2OK;
    return refuse(inst, "fmi2GetBoolean: this FMU has no Boolean variables (value reference %u)", vr ? vr[0] : 0u);
}

fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2String value[])
{
    Instance *inst = (Instance *)c;
    (void)value;
    if (inst == NULL) return fmi2Error;
    if (nvr == 0) return fmi2OK;
    return refuse(inst, "fmi2GetString: this FMU has no String variables (value reference %u)", vr ? vr[0] : 0u);
}

fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Real value[])
{
    Instance *inst = (Instance *)c;
    size_t i;
    if (inst == NULL) return fmi2Error;
    if (!mode_allowed(inst, "fmi2SetReal", IN(MODE_INSTANTIATED) | IN(MODE_INITIALIZATION) | IN(MODE_STEP)))
        return fmi2Error;
    if (nvr > 0 && (vr == NULL || value == NULL)) return refuse(inst, "fmi2SetReal: NULL array");
    for (i = 0; i < nvr; i++) {
        const fmi2ValueReference r = vr[i];
        if (r >= NUM_REALS) return refuse(inst, "fmi2SetReal: no Real variable has value reference %u", r);
        if (r <= LAST_OUTPUT) return refuse(inst, "fmi2SetReal: %s is an output and cannot be set", REAL_NAME[r]);
        if (r >= FIRST_PARAMETER && inst->mode == MODE_STEP)
            return refuse(inst, "fmi2SetReal: %s is a fixed parameter; it can only be set before "
                          "fmi2ExitInitializationMode", REAL_NAME[r]);
        if (!isfinite(value[i])) {
            if (r <= LAST_INPUT)
                return fail(inst, "fmi2SetReal: input %s = %g is not finite", REAL_NAME[r], value[i]);
            return fail(inst, "fmi2SetReal: parameter %s = %g is not finite", REAL_NAME[r], value[i]);
        }
        inst->real[r] = value[i];
        if (r >= VR_INIT_N && r <= VR_INIT_R && inst->mode != MODE_STEP) {
            start_from_parameters(inst); /* outputs in Initialization Mode follow the initial state */
            publish_state(inst);
        }
    }
    return fmi2OK;
}

fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Integer value[])
{
    Instance *inst = (Instance *)c;
    size_t i;
    if (inst == NULL) return fmi2Error;
    if (!mode_allowed(inst, "fmi2SetInteger", IN(MODE_INSTANTIATED) | IN(MODE_INITIALIZATION) | IN(MODE_STEP)))
        return fmi2Error;
    if (nvr > 0 && (vr == NULL || value == NULL)) return refuse(inst, "fmi2SetInteger: NULL array");
    for (i = 0; i < nvr; i++) {
        if (vr[i] >= NUM_INTEGERS)
            return refuse(inst, "fmi2SetInteger: no Integer variable has value reference %u", vr[i]);
        if (inst->mode == MODE_STEP)
            return refuse(inst, "fmi2SetInteger: %s is a fixed parameter; it can only be set before "
                          "fmi2ExitInitializationMode", INTEGER_NAME[vr[i]]);
        inst->integer[vr[i]] = value[i];
    }
    return fmi2OK;
}

fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Boolean value[])
{
    Instance *inst = (Instance *)c;
    (void)value;
    if (inst == NULL) return fmi2Error;
    if (nvr == 0) return fmi2OK;
    return refuse(inst, "fmi2SetBoolean: this FMU has no Boolean variables (value reference %u)", vr ? vr[0] : 0u);
}

fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2String value[])
{
    Instance *inst = (Instance *)c;
    (void)value;
    if (inst == NULL) return fmi2Error;
    if (nvr == 0) return fmi2OK;
    return refuse(inst, "fmi2SetString: this FMU has no String variables (value reference %u)", vr ? vr[0] : 0u);
}

/* ------------------------------------------------------------------------------------------------
 * Unsupported optional features (canGetAndSetFMUstate="false", providesDirectionalDerivative="false",
 * maxOutputDerivativeOrder="0", canRunAsynchronuously="false")
 * ---------------------------------------------------------------------------------------------- */
static fmi2Status unsupported(fmi2Component c, const char *function)
{
    Instance *inst = (Instance *)c;
    if (inst == NULL) return fmi2Error;
    return refuse(inst, "%s is not supported by this FMU", function);
}

fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *FMUstate)
{
    (void)FMUstate;
    return unsupported(c, "fmi2GetFMUstate");
}

fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate FMUstate)
{
    (void)FMUstate;
    return unsupported(c, "fmi2SetFMUstate");
}

fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *FMUstate)
{
    (void)FMUstate;
    return unsupported(c, "fmi2FreeFMUstate");
}

fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate FMUstate, size_t *size)
{
    (void)FMUstate;
    (void)size;
    return unsupported(c, "fmi2SerializedFMUstateSize");
}

fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate FMUstate, fmi2Byte serializedState[],
                                 size_t size)
{
    (void)FMUstate;
    (void)serializedState;
    (void)size;
    return unsupported(c, "fmi2SerializeFMUstate");
}

fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte serializedState[], size_t size,
                                   fmi2FMUstate *FMUstate)
{
    (void)serializedState;
    (void)size;
    (void)FMUstate;
    return unsupported(c, "fmi2DeSerializeFMUstate");
}

fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference vUnknown_ref[],
                                        size_t nUnknown, const fmi2ValueReference vKnown_ref[], size_t nKnown,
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
 * Co-simulation: the step
 * ---------------------------------------------------------------------------------------------- */
static const char *const STATE_LABEL[6] = {"position[1] (north)", "position[2] (east)", "position[3] (heading)",
                                           "velocity[1] (surge)", "velocity[2] (sway)", "velocity[3] (yaw rate)"};

fmi2Status fmi2DoStep(fmi2Component c, fmi2Real currentCommunicationPoint, fmi2Real communicationStepSize,
                      fmi2Boolean noSetFMUStatePriorToCurrentPoint)
{
    Instance *inst = (Instance *)c;
    const fmi2Real t = currentCommunicationPoint, h = communicationStepSize;
    double s[6], k1[6], k2[6], k3[6], k4[6], tmp[6], F[3], tu, tr, dt;
    int n, i, j;
    (void)noSetFMUStatePriorToCurrentPoint;

    if (inst == NULL) return fmi2Error;
    if (inst->mode == MODE_ERROR)
        return refuse(inst, "fmi2DoStep: the instance is in the error state after an earlier error; "
                      "call fmi2Reset or fmi2FreeInstance");
    if (!mode_allowed(inst, "fmi2DoStep", IN(MODE_STEP))) return fmi2Error;
    if (!(h > 0.0) || !isfinite(h))
        return fail(inst, "fmi2DoStep: communication step size %g must be > 0 and finite", h);
    if (!isfinite(t) || fabs(t - inst->time) > 1e-9 * (1.0 + fabs(t)))
        return fail(inst, "fmi2DoStep: currentCommunicationPoint = %.17g differs from the FMU's time %.17g "
                    "(steps must be contiguous; this FMU cannot roll back)", t, inst->time);
    if (inst->stop_time_defined && t + h > inst->stop_time + 1e-9 * (1.0 + fabs(inst->stop_time)))
        return fail(inst, "fmi2DoStep: the step to t = %.17g goes beyond stopTime = %.17g", t + h,
                    inst->stop_time);
    for (i = FIRST_INPUT; i <= LAST_INPUT; i++) {
        if (!isfinite(inst->real[i]))
            return fail(inst, "fmi2DoStep: input %s = %g is not finite", REAL_NAME[i], inst->real[i]);
    }
    if (inst->real[VR_FORCE_V] != 0.0 && !inst->warned_sway_force) {
        inst->warned_sway_force = 1;
        log_warning(inst, "force[2] = %g is ignored: the vessel is underactuated (no sway thrust); "
                    "use disturbance[2] for an external sway force", inst->real[VR_FORCE_V]);
    }

    tu = saturate(inst->real[VR_FORCE_U], inst->real[VR_TAU_U_MAX]);
    tr = saturate(inst->real[VR_FORCE_R], inst->real[VR_TAU_R_MAX]);
    F[0] = tu + inst->real[VR_DIST_U];
    F[1] = inst->real[VR_DIST_V];
    F[2] = tr + inst->real[VR_DIST_R];

    n = (int)inst->integer[VR_N_SUBSTEPS];
    dt = h / n;
    memcpy(s, inst->state, sizeof s);
    for (j = 0; j < n; j++) {
        rhs(inst, s, F, k1);
        for (i = 0; i < 6; i++) tmp[i] = s[i] + 0.5 * dt * k1[i];
        rhs(inst, tmp, F, k2);
        for (i = 0; i < 6; i++) tmp[i] = s[i] + 0.5 * dt * k2[i];
        rhs(inst, tmp, F, k3);
        for (i = 0; i < 6; i++) tmp[i] = s[i] + dt * k3[i];
        rhs(inst, tmp, F, k4);
        for (i = 0; i < 6; i++) s[i] += dt / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]);
    }
    for (j = 0; j < 6; j++) {
        i = (j + 3) % 6; /* velocities first: they blow up first and drag the positions along */
        if (!isfinite(s[i]))
            return fail(inst, "fmi2DoStep: state %s became %g in the step from t = %g s (the model blew up; "
                        "the last finite state is kept)", STATE_LABEL[i], s[i], t);
    }
    memcpy(inst->state, s, sizeof s);
    inst->time = t + h;
    inst->real[VR_APPLIED_U] = tu;
    inst->real[VR_APPLIED_R] = tr;
    publish_state(inst);
    return fmi2OK;
}

/* ------------------------------------------------------------------------------------------------
 * Status inquiry (synchronous slave: only fmi2LastSuccessfulTime and fmi2Terminated are meaningful)
 * ---------------------------------------------------------------------------------------------- */
fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind s, fmi2Status *value)
{
    (void)s;
    (void)value;
    return unsupported(c, "fmi2GetStatus");
}

fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind s, fmi2Real *value)
{
    Instance *inst = (Instance *)c;
    if (inst == NULL) return fmi2Error;
    if (s == fmi2LastSuccessfulTime && value != NULL) {
        *value = inst->time;
        return fmi2OK;
    }
    return refuse(inst, "fmi2GetRealStatus: status kind %d is not supported", (int)s);
}

fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind s, fmi2Integer *value)
{
    (void)s;
    (void)value;
    return unsupported(c, "fmi2GetIntegerStatus");
}

fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind s, fmi2Boolean *value)
{
    Instance *inst = (Instance *)c;
    if (inst == NULL) return fmi2Error;
    if (s == fmi2Terminated && value != NULL) {
        *value = fmi2False;
        return fmi2OK;
    }
    return refuse(inst, "fmi2GetBooleanStatus: status kind %d is not supported", (int)s);
}

fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind s, fmi2String *value)
{
    (void)s;
    (void)value;
    return unsupported(c, "fmi2GetStringStatus");
}
