/* First-order lag with a time event: T x' = k u + w - x, y = x, where the internal set-point w
 * switches from 0 to a at t = t_on (a time event announced in advance).  With u held constant:
 * x(t) = k u + w + (x(t0) - k u - w) exp(-(t - t0) / T) between events. */
#define MODEL_NAME "lag"
#define MODEL_NV 10
#define MODEL_NX 1
#define MODEL_NZ 0

enum { VR_TIME = 0, VR_X = 1, VR_DER_X = 2, VR_U = 3, VR_W = 4, VR_T = 5, VR_K = 6, VR_T_ON = 7, VR_A = 8,
       VR_Y = 9 };

static const unsigned model_state_vr[MODEL_NX] = { VR_X };
static const double model_start[MODEL_NV] = { 0.0, 0.0, 0.0, 0.0, 0.0, 0.5, 1.0, 0.33, 1.0, 0.0 };

static const char *model_check(const double *v)
{
    if (!(v[VR_T] > 0.0)) return "T must be positive";
    return NULL;
}

static void model_outputs(ModelData *m)
{
    double *v = m->v;
    v[VR_DER_X] = (v[VR_K] * v[VR_U] + v[VR_W] - v[VR_X]) / v[VR_T];
    v[VR_Y] = v[VR_X];
}

static void model_indicators(ModelData *m, double *z)
{
    (void)m;
    (void)z;
}

static void model_event(ModelData *m)
{
    double *v = m->v;
    m->states_changed = 0;
    if (m->time >= v[VR_T_ON]) {
        v[VR_W] = v[VR_A];
        m->next_time = INFINITY;
    } else {
        v[VR_W] = 0.0;
        m->next_time = v[VR_T_ON];
    }
}
