/* A step event: T x' = w - x, y = x, with w = 1 until the FMU sees x >= x_switch after a completed
 * integrator step; it then asks for Event Mode (CompletedIntegratorStep's enterEventMode), where w
 * drops to 0 and the time is recorded in t_switch.  The switch therefore happens at the end of the
 * first integrator step that ends past the crossing time -T ln(1 - x_switch). */
#define MODEL_NAME "switch"
#define MODEL_NV 8
#define MODEL_NX 1
#define MODEL_NZ 0
#define MODEL_HAS_STEP_EVENT

enum { VR_TIME = 0, VR_X = 1, VR_DER_X = 2, VR_W = 3, VR_T = 4, VR_X_SWITCH = 5, VR_T_SWITCH = 6, VR_Y = 7 };

static const unsigned model_state_vr[MODEL_NX] = { VR_X };
static const double model_start[MODEL_NV] = { 0.0, 0.0, 0.0, 1.0, 0.5, 0.5, -1.0, 0.0 };

static const char *model_check(const double *v)
{
    if (!(v[VR_T] > 0.0)) return "T must be positive";
    return NULL;
}

static void model_outputs(ModelData *m)
{
    double *v = m->v;
    v[VR_DER_X] = (v[VR_W] - v[VR_X]) / v[VR_T];
    v[VR_Y] = v[VR_X];
}

static void model_indicators(ModelData *m, double *z)
{
    (void)m;
    (void)z;
}

static int model_step_event(ModelData *m)
{
    return m->v[VR_W] != 0.0 && m->v[VR_X] >= m->v[VR_X_SWITCH];
}

static void model_event(ModelData *m)
{
    double *v = m->v;
    m->states_changed = 0;
    m->next_time = INFINITY;
    if (model_step_event(m)) {
        v[VR_W] = 0.0;
        v[VR_T_SWITCH] = m->time;
    }
}
