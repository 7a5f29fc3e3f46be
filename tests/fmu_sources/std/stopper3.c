/* An FMI 3.0 co-simulation FMU that ends at stop_at (FMI 3.0 section 4.2.1, fmi3DoStep):
 * y = time; a step that passes stop_at stops there and returns fmi3OK with earlyReturn
 * true, lastSuccessfulTime = stop_at and terminateSimulation = terminate.
 * Written from the standard for robocosim's tests. Only the functions a co-simulation
 * master calls here are implemented; every other FMI 3.0 symbol (fmpy binds all of them
 * when it loads the library) returns fmi3Error and is never called.
 * Value references: 0 time, 1 y, 2 stop_at (Float64); 3 terminate (Boolean); 4 count
 * (Int32 output: the steps done). */
#include <stdbool.h>
#include <stdlib.h>
#include <string.h>

#include "fmi3PlatformTypes.h"

typedef enum { OK = 0, ERROR = 3 } Status;
typedef struct { double t, y, stop_at; bool terminate, ended; int count; } Instance;

const char *fmi3GetVersion(void) { return "3.0"; }
int fmi3SetDebugLogging(void *c, bool on, size_t n, const char *const k[]) {
    (void)c; (void)on; (void)n; (void)k; return OK; }

void *fmi3InstantiateCoSimulation(const char *name, const char *token, const char *res,
                                  bool visible, bool logging, bool event_mode, bool early,
                                  const unsigned *req, size_t nreq, void *env, void *log,
                                  void *intermediate) {
    Instance *x;
    (void)name; (void)res; (void)visible; (void)logging; (void)event_mode; (void)early;
    (void)req; (void)nreq; (void)env; (void)log; (void)intermediate;
    if (strcmp(token, "{std-stopper3-1}") != 0) return NULL;
    x = (Instance *)calloc(1, sizeof(Instance));
    if (x) { x->stop_at = 0.95; x->terminate = true; }
    return x;
}
void fmi3FreeInstance(void *c) { free(c); }
int fmi3EnterInitializationMode(void *c, bool td, double tol, double t0, bool sd, double t1) {
    (void)td; (void)tol; (void)sd; (void)t1;
    ((Instance *)c)->t = ((Instance *)c)->y = t0;
    return OK;
}
int fmi3ExitInitializationMode(void *c) { (void)c; return OK; }
int fmi3Terminate(void *c) { (void)c; return OK; }
int fmi3Reset(void *c) { (void)c; return ERROR; }

int fmi3GetFloat64(void *c, const unsigned vr[], size_t n, double v[], size_t nv) {
    Instance *x = (Instance *)c;
    size_t k;
    (void)nv;
    for (k = 0; k < n; k++) {
        if (vr[k] == 0) v[k] = x->t;
        else if (vr[k] == 1) v[k] = x->y;
        else if (vr[k] == 2) v[k] = x->stop_at;
        else return ERROR;
    }
    return OK;
}
int fmi3SetFloat64(void *c, const unsigned vr[], size_t n, const double v[], size_t nv) {
    size_t k;
    (void)nv;
    for (k = 0; k < n; k++) {
        if (vr[k] != 2) return ERROR;
        ((Instance *)c)->stop_at = v[k];
    }
    return OK;
}
int fmi3GetBoolean(void *c, const unsigned vr[], size_t n, bool v[], size_t nv) {
    size_t k;
    (void)nv;
    for (k = 0; k < n; k++) {
        if (vr[k] != 3) return ERROR;
        v[k] = ((Instance *)c)->terminate;
    }
    return OK;
}
int fmi3SetBoolean(void *c, const unsigned vr[], size_t n, const bool v[], size_t nv) {
    size_t k;
    (void)nv;
    for (k = 0; k < n; k++) {
        if (vr[k] != 3) return ERROR;
        ((Instance *)c)->terminate = v[k];
    }
    return OK;
}

int fmi3GetInt32(void *c, const unsigned vr[], size_t n, int v[], size_t nv) {
    size_t k;
    (void)nv;
    for (k = 0; k < n; k++) {
        if (vr[k] != 4) return ERROR;
        v[k] = ((Instance *)c)->count;
    }
    return OK;
}

int fmi3DoStep(void *c, double t, double h, bool nsp, bool *event, bool *terminate,
               bool *early, double *last) {
    Instance *x = (Instance *)c;
    (void)nsp;
    *event = false;
    *terminate = false;
    *early = false;
    if (x->ended) return ERROR;
    if (t + h > x->stop_at * (1.0 + 1e-12)) {
        x->t = x->y = x->stop_at;
        x->ended = true;
        *early = true;
        *terminate = x->terminate;
        *last = x->stop_at;
        return OK;
    }
    x->t = x->y = t + h;
    x->count += 1;
    *last = x->t;
    return OK;
}

/* the rest of FMI 3.0's functions: never called here (see the top) */
int fmi3ActivateModelPartition(void) { return ERROR; }
int fmi3CompletedIntegratorStep(void) { return ERROR; }
int fmi3DeserializeFMUState(void) { return ERROR; }
int fmi3EnterConfigurationMode(void) { return ERROR; }
int fmi3EnterContinuousTimeMode(void) { return ERROR; }
int fmi3EnterEventMode(void) { return ERROR; }
int fmi3EnterStepMode(void) { return ERROR; }
int fmi3EvaluateDiscreteStates(void) { return ERROR; }
int fmi3ExitConfigurationMode(void) { return ERROR; }
int fmi3FreeFMUState(void) { return ERROR; }
int fmi3GetAdjointDerivative(void) { return ERROR; }
int fmi3GetBinary(void) { return ERROR; }
int fmi3GetClock(void) { return ERROR; }
int fmi3GetContinuousStateDerivatives(void) { return ERROR; }
int fmi3GetContinuousStates(void) { return ERROR; }
int fmi3GetDirectionalDerivative(void) { return ERROR; }
int fmi3GetEventIndicators(void) { return ERROR; }
int fmi3GetFMUState(void) { return ERROR; }
int fmi3GetFloat32(void) { return ERROR; }
int fmi3GetInt16(void) { return ERROR; }
int fmi3GetInt64(void) { return ERROR; }
int fmi3GetInt8(void) { return ERROR; }
int fmi3GetIntervalDecimal(void) { return ERROR; }
int fmi3GetIntervalFraction(void) { return ERROR; }
int fmi3GetNominalsOfContinuousStates(void) { return ERROR; }
int fmi3GetNumberOfContinuousStates(void) { return ERROR; }
int fmi3GetNumberOfEventIndicators(void) { return ERROR; }
int fmi3GetNumberOfVariableDependencies(void) { return ERROR; }
int fmi3GetOutputDerivatives(void) { return ERROR; }
int fmi3GetShiftDecimal(void) { return ERROR; }
int fmi3GetShiftFraction(void) { return ERROR; }
int fmi3GetString(void) { return ERROR; }
int fmi3GetUInt16(void) { return ERROR; }
int fmi3GetUInt32(void) { return ERROR; }
int fmi3GetUInt64(void) { return ERROR; }
int fmi3GetUInt8(void) { return ERROR; }
int fmi3GetVariableDependencies(void) { return ERROR; }
int fmi3InstantiateModelExchange(void) { return ERROR; }
int fmi3InstantiateScheduledExecution(void) { return ERROR; }
int fmi3SerializeFMUState(void) { return ERROR; }
int fmi3SerializedFMUStateSize(void) { return ERROR; }
int fmi3SetBinary(void) { return ERROR; }
int fmi3SetClock(void) { return ERROR; }
int fmi3SetContinuousStates(void) { return ERROR; }
int fmi3SetFMUState(void) { return ERROR; }
int fmi3SetFloat32(void) { return ERROR; }
int fmi3SetInt16(void) { return ERROR; }
int fmi3SetInt32(void) { return ERROR; }
int fmi3SetInt64(void) { return ERROR; }
int fmi3SetInt8(void) { return ERROR; }
int fmi3SetIntervalDecimal(void) { return ERROR; }
int fmi3SetIntervalFraction(void) { return ERROR; }
int fmi3SetShiftDecimal(void) { return ERROR; }
int fmi3SetShiftFraction(void) { return ERROR; }
int fmi3SetString(void) { return ERROR; }
int fmi3SetTime(void) { return ERROR; }
int fmi3SetUInt16(void) { return ERROR; }
int fmi3SetUInt32(void) { return ERROR; }
int fmi3SetUInt64(void) { return ERROR; }
int fmi3SetUInt8(void) { return ERROR; }
int fmi3UpdateDiscreteStates(void) { return ERROR; }
