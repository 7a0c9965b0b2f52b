/* Bouncing ball (a state event): h' = v, v' = -g while in flight; when h falls through 0 the speed
 * reverses and shrinks, v := -e v, and the time of the bounce is recorded in t_bounce.  Below a speed
 * of v_min the ball comes to rest (h = v = 0 for good), so the bounces do not pile up (Zeno).
 * Analytic answer: first bounce at sqrt(2 h0 / g), the next ones 2 e^k sqrt(2 g h0) / g apart. */
#define MODEL_NAME "ball"
#define MODEL_NV 12
#define MODEL_NX 2
#define MODEL_NZ 1

enum { VR_TIME = 0, VR_H = 1, VR_DER_H = 2, VR_V = 3, VR_DER_V = 4, VR_G = 5, VR_E = 6, VR_V_MIN = 7,
       VR_T_BOUNCE = 8, VR_BOUNCES = 9, VR_RESTING = 10, VR_Z = 11 };

static const unsigned model_state_vr[MODEL_NX] = { VR_H, VR_V };
static const double model_start[MODEL_NV] = { 0.0, 1.0, 0.0, 0.0, 0.0, 9.81, 0.7, 1.0, -1.0, 0.0, 0.0, 1.0 };

static const char *model_check(const double *v)
{
    if (!(v[VR_G] > 0.0)) return "g must be positive";
    if (!(v[VR_E] >= 0.0 && v[VR_E] < 1.0)) return "e must be in [0, 1)";
    if (!(v[VR_V_MIN] >= 0.0)) return "v_min must not be negative";
    return NULL;
}

static void model_outputs(ModelData *m)
{
    double *v = m->v;
    v[VR_DER_H] = v[VR_V];
    v[VR_DER_V] = v[VR_RESTING] != 0.0 ? 0.0 : -v[VR_G];
    v[VR_Z] = v[VR_RESTING] != 0.0 ? 1.0 : v[VR_H];
}

static void model_indicators(ModelData *m, double *z)
{
    z[0] = m->v[VR_Z];
}

static void model_event(ModelData *m)
{
    double *v = m->v;
    m->states_changed = 0;
    m->next_time = INFINITY;
    if (v[VR_RESTING] == 0.0 && v[VR_H] <= 0.0 && v[VR_V] < 0.0) {
        v[VR_H] = 0.0;
        v[VR_V] = -v[VR_E] * v[VR_V];
        v[VR_T_BOUNCE] = m->time;
        v[VR_BOUNCES] += 1.0;
        if (v[VR_V] < v[VR_V_MIN]) {
            v[VR_V] = 0.0;
            v[VR_RESTING] = 1.0;
        }
        m->states_changed = 1;
    }
}
