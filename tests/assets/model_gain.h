/* A proportional controller without states: u = Kp (r - y). */
#define MODEL_NAME "gain"
#define MODEL_NV 5
#define MODEL_NX 0
#define MODEL_NZ 0

enum { VR_TIME = 0, VR_YM = 1, VR_U = 2, VR_KP = 3, VR_R = 4 };

static const unsigned model_state_vr[1] = { 0 };
static const double model_start[MODEL_NV] = { 0.0, 0.0, 0.0, 2.0, 1.0 };

static const char *model_check(const double *v)
{
    if (!isfinite(v[VR_KP])) return "Kp must be finite";
    return NULL;
}

static void model_outputs(ModelData *m)
{
    m->v[VR_U] = m->v[VR_KP] * (m->v[VR_R] - m->v[VR_YM]);
}

static void model_indicators(ModelData *m, double *z)
{
    (void)m;
    (void)z;
}

static void model_event(ModelData *m)
{
    m->states_changed = 0;
    m->next_time = INFINITY;
}
