/*
 * shim_fmi2.c -- the FMI 2.0 binary of our PythonFMU FMUs, in front of PythonFMU's export library
 * (binaries/linux64/<id>.pythonfmu.so).  What it does and why: shim_core.h.
 *
 * fmi2GetTypesPlatform and fmi2GetVersion answer without loading anything; fmi2Instantiate loads
 * Python and the export library (once per process) and returns NULL after one logged line when it
 * cannot; fmi2FreeInstance(NULL) does nothing; every other function forwards to the export library
 * (fmi2Error without an instance).
 *
 * Built by orchestrator/build/shim.py: cc -O2 -std=c99 -fPIC -shared -fvisibility=hidden
 *   -I<FMPy's c-code> -I<Python include> shim_fmi2.c -ldl -pthread -Wl,-z,nodelete -Wl,--no-undefined
 */
#include "shim_core.h"
#include "fmi2Functions.h"

#define FMI2_FUNCS(X)                                                                                 \
    X(Instantiate) X(FreeInstance) X(SetDebugLogging) X(SetupExperiment) X(EnterInitializationMode) \
    X(ExitInitializationMode) X(Terminate) X(Reset) X(GetReal) X(GetInteger) X(GetBoolean)          \
    X(GetString) X(SetReal) X(SetInteger) X(SetBoolean) X(SetString) X(GetFMUstate) X(SetFMUstate)  \
    X(FreeFMUstate) X(SerializedFMUstateSize) X(SerializeFMUstate) X(DeSerializeFMUstate)           \
    X(GetDirectionalDerivative) X(SetRealInputDerivatives) X(GetRealOutputDerivatives) X(DoStep)    \
    X(CancelStep) X(GetStatus) X(GetRealStatus) X(GetIntegerStatus) X(GetBooleanStatus)             \
    X(GetStringStatus)

static struct {
#define X(name) fmi2##name##TYPE *name;
    FMI2_FUNCS(X)
#undef X
    int loaded;
} be;

static int bind_fmi2(void *h, char *err)
{
#define X(name)                                                                  \
    be.name = (fmi2##name##TYPE *)dlsym(h, "fmi2" #name);                        \
    if (be.name == NULL) {                                                       \
        shim_fail(err, "the PythonFMU library does not export fmi2" #name);      \
        return 0;                                                                \
    }
    FMI2_FUNCS(X)
#undef X
    be.loaded = 1;
    return 1;
}

const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
const char *fmi2GetVersion(void) { return fmi2Version; }

fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String fmuGUID,
                              fmi2String fmuResourceLocation, const fmi2CallbackFunctions *functions,
                              fmi2Boolean visible, fmi2Boolean loggingOn)
{
    char msg[SHIM_MSG_LEN];
    if (shim_ensure_loaded(fmuResourceLocation, bind_fmi2, msg) == NULL) {
        if (functions && functions->logger)
            functions->logger(functions->componentEnvironment, instanceName ? instanceName : "?", fmi2Error,
                              "logStatusError", "%s", msg);
        else
            fprintf(stderr, "%s: fmi2Instantiate failed: %s\n", instanceName ? instanceName : "?", msg);
        return NULL;
    }
    return be.Instantiate(instanceName, fmuType, fmuGUID, fmuResourceLocation, functions, visible, loggingOn);
}

void fmi2FreeInstance(fmi2Component c)
{
    if (be.loaded && c) be.FreeInstance(c);
}

#define FWD(name, params, args) \
    fmi2Status fmi2##name params { return (be.loaded && c) ? be.name args : fmi2Error; }

FWD(SetDebugLogging, (fmi2Component c, fmi2Boolean on, size_t n, const fmi2String cat[]), (c, on, n, cat))
FWD(SetupExperiment, (fmi2Component c, fmi2Boolean tol_defined, fmi2Real tol, fmi2Real t0, fmi2Boolean stop_defined,
                      fmi2Real t1), (c, tol_defined, tol, t0, stop_defined, t1))
FWD(EnterInitializationMode, (fmi2Component c), (c))
FWD(ExitInitializationMode, (fmi2Component c), (c))
FWD(Terminate, (fmi2Component c), (c))
FWD(Reset, (fmi2Component c), (c))
FWD(GetReal, (fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Real v[]), (c, vr, n, v))
FWD(GetInteger, (fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Integer v[]), (c, vr, n, v))
FWD(GetBoolean, (fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Boolean v[]), (c, vr, n, v))
FWD(GetString, (fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2String v[]), (c, vr, n, v))
FWD(SetReal, (fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Real v[]), (c, vr, n, v))
FWD(SetInteger, (fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Integer v[]), (c, vr, n, v))
FWD(SetBoolean, (fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Boolean v[]), (c, vr, n, v))
FWD(SetString, (fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2String v[]), (c, vr, n, v))
FWD(GetFMUstate, (fmi2Component c, fmi2FMUstate *s), (c, s))
FWD(SetFMUstate, (fmi2Component c, fmi2FMUstate s), (c, s))
FWD(FreeFMUstate, (fmi2Component c, fmi2FMUstate *s), (c, s))
FWD(SerializedFMUstateSize, (fmi2Component c, fmi2FMUstate s, size_t *n), (c, s, n))
FWD(SerializeFMUstate, (fmi2Component c, fmi2FMUstate s, fmi2Byte b[], size_t n), (c, s, b, n))
FWD(DeSerializeFMUstate, (fmi2Component c, const fmi2Byte b[], size_t n, fmi2FMUstate *s), (c, b, n, s))
FWD(GetDirectionalDerivative, (fmi2Component c, const fmi2ValueReference u[], size_t nu, const fmi2ValueReference z[],
                               size_t nz, const fmi2Real dv[], fmi2Real dz[]), (c, u, nu, z, nz, dv, dz))
FWD(SetRealInputDerivatives, (fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Integer o[],
                              const fmi2Real v[]), (c, vr, n, o, v))
FWD(GetRealOutputDerivatives, (fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Integer o[],
                               fmi2Real v[]), (c, vr, n, o, v))
FWD(DoStep, (fmi2Component c, fmi2Real t, fmi2Real h, fmi2Boolean no_prior), (c, t, h, no_prior))
FWD(CancelStep, (fmi2Component c), (c))
FWD(GetStatus, (fmi2Component c, const fmi2StatusKind k, fmi2Status *v), (c, k, v))
FWD(GetRealStatus, (fmi2Component c, const fmi2StatusKind k, fmi2Real *v), (c, k, v))
FWD(GetIntegerStatus, (fmi2Component c, const fmi2StatusKind k, fmi2Integer *v), (c, k, v))
FWD(GetBooleanStatus, (fmi2Component c, const fmi2StatusKind k, fmi2Boolean *v), (c, k, v))
FWD(GetStringStatus, (fmi2Component c, const fmi2StatusKind k, fmi2String *v), (c, k, v))
