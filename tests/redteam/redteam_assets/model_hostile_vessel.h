/* A third-party style Model Exchange "vessel" with our plant's variable names (no identity, no units)
 * and three hostile switches, for the red-team tests (tests/redteam/test_me_participants.py):
 *
 *   t_nan   from this time on, der(u) is NaN (a plant that diverges the way a broken model does);
 *   t_spin  from this time on, evaluating the model spins forever (first in fmi2GetDerivatives under
 *           CVODE or RK4); when $IQV_REDTEAM_SPIN_MARKER names a file, it is created first, so a test
 *           can wait for the hang instead of sleeping;
 *   flip    1: the event indicator changes sign at every fmi2GetEventIndicators call;
 *   t_crash from this time on, evaluating the model raises SIGSEGV (a plant that takes its process down).
 *
 * Dynamics (stable, simple): x' = u cos psi - v sin psi, y' = u sin psi + v cos psi, psi' = r,
 * m u' = tau_u + f_u - d u, m v' = f_v - d v, Iz r' = tau_r + f_r - d r. */
#include <signal.h>
#include <stdio.h>
#include <stdlib.h>

#define MODEL_NAME "hostile_vessel"
#define MODEL_NV 27
#define MODEL_NX 6
#define MODEL_NZ 1

enum { VR_TIME = 0, VR_X = 1, VR_DX = 2, VR_Y = 3, VR_DY = 4, VR_PSI = 5, VR_DPSI = 6, VR_U = 7, VR_DU = 8,
       VR_V = 9, VR_DV = 10, VR_R = 11, VR_DR = 12, VR_TAU_U = 13, VR_TAU_R = 14, VR_F_U = 15, VR_F_V = 16,
       VR_F_R = 17, VR_T_NAN = 18, VR_T_SPIN = 19, VR_FLIP = 20, VR_T_CRASH = 21, VR_M = 22, VR_IZ = 23, VR_D = 24,
       VR_Z = 25, VR_CALLS = 26 };

static const unsigned model_state_vr[MODEL_NX] = { VR_X, VR_Y, VR_PSI, VR_U, VR_V, VR_R };
static const double model_start[MODEL_NV] = {
    0.0, 0.7, 0.0, 0.7, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0,
    0.0, 0.0, 0.0, 0.0, 0.0, 1e300, 1e300, 0.0, 1e300, 100.0, 50.0, 20.0, 1.0, 0.0 };

static const char *model_check(const double *v)
{
    if (!(v[VR_M] > 0.0) || !(v[VR_IZ] > 0.0)) return "m and Iz must be positive";
    return NULL;
}

static void hostile_spin(void)
{
    const char *marker = getenv("IQV_REDTEAM_SPIN_MARKER");
    if (marker != NULL && marker[0] != '\0') {
        FILE *f = fopen(marker, "w");
        if (f != NULL) {
            fputs("spinning\n", f);
            fclose(f);
        }
    }
    for (volatile unsigned long i = 0;; i++) {
    }
}

static void model_outputs(ModelData *m)
{
    double *v = m->v;
    if (m->time >= v[VR_T_SPIN]) hostile_spin();
    if (m->time >= v[VR_T_CRASH]) raise(SIGSEGV);
    double c = cos(v[VR_PSI]), s = sin(v[VR_PSI]);
    v[VR_DX] = v[VR_U] * c - v[VR_V] * s;
    v[VR_DY] = v[VR_U] * s + v[VR_V] * c;
    v[VR_DPSI] = v[VR_R];
    v[VR_DU] = (v[VR_TAU_U] + v[VR_F_U] - v[VR_D] * v[VR_U]) / v[VR_M];
    v[VR_DV] = (v[VR_F_V] - v[VR_D] * v[VR_V]) / v[VR_M];
    v[VR_DR] = (v[VR_TAU_R] + v[VR_F_R] - v[VR_D] * v[VR_R]) / v[VR_IZ];
    if (m->time >= v[VR_T_NAN]) v[VR_DU] = NAN;
}

static void model_indicators(ModelData *m, double *z)
{
    double *v = m->v;
    v[VR_CALLS] += 1.0;
    v[VR_Z] = v[VR_FLIP] != 0.0 ? (fmod(v[VR_CALLS], 2.0) == 0.0 ? 1.0 : -1.0) : 1.0;
    z[0] = v[VR_Z];
}

static void model_event(ModelData *m)
{
    m->states_changed = 0;
    m->next_time = INFINITY;
}
