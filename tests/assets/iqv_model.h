/* The shape of the test models (model_*.h) and the generic parts both FMI wrappers share.
 *
 * A model keeps every Real variable in v[] by value reference; the derivative of the state with
 * value reference r has value reference r + 1.  It provides model_start[], model_state_vr[],
 * model_check(), model_outputs() (derivatives and outputs from the states, inputs and time),
 * model_indicators() and model_event() (the discrete update at m->time, which also sets the next
 * time event).  The wrapper includes this file, then the model (MODEL_FILE), then defines
 * IQV_MODEL_GENERIC before including this file again.  The wrappers add one variable after the
 * model's: value reference MODEL_NV counts the calls of CompletedIntegratorStep (read-only). */
#ifndef IQV_MODEL_H
#define IQV_MODEL_H
#include <math.h>
#include <string.h>

#define IQV_MAX_VARS 32
#define IQV_CS_SUBSTEPS 10

typedef struct {
    double time;
    double v[IQV_MAX_VARS];
    double next_time;     /* INFINITY: no time event */
    int states_changed;   /* set by model_event */
} ModelData;
#endif

#if defined(IQV_MODEL_GENERIC) && !defined(IQV_MODEL_GENERIC_DONE)
#define IQV_MODEL_GENERIC_DONE
#define VR_COMPLETED_STEPS MODEL_NV

#ifndef MODEL_HAS_STEP_EVENT
/* a model that never asks for Event Mode from CompletedIntegratorStep */
static int model_step_event(ModelData *m)
{
    (void)m;
    return 0;
}
#endif

static void model_init(ModelData *m, double t0)
{
    memset(m, 0, sizeof(*m));
    memcpy(m->v, model_start, sizeof(model_start));
    m->time = t0;
    m->next_time = INFINITY;
}

static void model_get_states(const ModelData *m, double *x)
{
    for (int i = 0; i < MODEL_NX; i++) x[i] = m->v[model_state_vr[i]];
}

static void model_set_states(ModelData *m, const double *x)
{
    for (int i = 0; i < MODEL_NX; i++) m->v[model_state_vr[i]] = x[i];
}

static void model_derivatives(ModelData *m, double *dx)
{
    model_outputs(m);
    for (int i = 0; i < MODEL_NX; i++) dx[i] = m->v[model_state_vr[i] + 1];
}

/* one classical Runge-Kutta step of length dt from m->time (co-simulation only) */
static void model_rk4(ModelData *m, double dt)
{
    double x0[IQV_MAX_VARS], x[IQV_MAX_VARS], k1[IQV_MAX_VARS], k2[IQV_MAX_VARS], k3[IQV_MAX_VARS],
        k4[IQV_MAX_VARS];
    double t = m->time;
    model_get_states(m, x0);
    model_derivatives(m, k1);
    for (int i = 0; i < MODEL_NX; i++) x[i] = x0[i] + 0.5 * dt * k1[i];
    m->time = t + 0.5 * dt;
    model_set_states(m, x);
    model_derivatives(m, k2);
    for (int i = 0; i < MODEL_NX; i++) x[i] = x0[i] + 0.5 * dt * k2[i];
    model_set_states(m, x);
    model_derivatives(m, k3);
    for (int i = 0; i < MODEL_NX; i++) x[i] = x0[i] + dt * k3[i];
    m->time = t + dt;
    model_set_states(m, x);
    model_derivatives(m, k4);
    for (int i = 0; i < MODEL_NX; i++) x[i] = x0[i] + dt / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]);
    model_set_states(m, x);
    model_outputs(m);
}

static int model_crossed(const double *z0, const double *z1)
{
    for (int i = 0; i < MODEL_NZ; i++)
        if ((z0[i] < 0.0 && z1[i] >= 0.0) || (z0[i] > 0.0 && z1[i] <= 0.0)) return 1;
    return 0;
}

/* The co-simulation step [t, t + h]: IQV_CS_SUBSTEPS RK4 steps, time events hit exactly, state events
 * handled at the end of the internal step in which they occur (not located). */
static void model_cs_step(ModelData *m, double t, double h)
{
    double t_end = t + h, dt = h / IQV_CS_SUBSTEPS, eps = 1e-12 * fmax(1.0, fabs(t_end));
    double z0[IQV_MAX_VARS], z1[IQV_MAX_VARS];
    int i = 1;
    model_outputs(m);
    model_indicators(m, z0);
    while (t_end - m->time > eps) {
        double grid = i < IQV_CS_SUBSTEPS ? t + i * dt : t_end;
        double target = grid;
        if (m->next_time <= target + eps) target = fmax(m->next_time, m->time);
        if (target - m->time > eps) model_rk4(m, target - m->time);
        m->time = target;
        if (target >= grid - eps) i++;
        model_outputs(m);
        model_indicators(m, z1);
        if (model_crossed(z0, z1) || m->next_time <= m->time + eps || model_step_event(m)) {
            model_event(m);
            model_outputs(m);
            model_indicators(m, z0);
        } else {
            memcpy(z0, z1, sizeof(z0));
        }
    }
    m->time = t_end;
    model_outputs(m);
}
#endif
