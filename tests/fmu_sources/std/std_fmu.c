/* An FMI 2.0 co-simulation FMU with Real, Integer and Boolean variables, written from the
 * standard for robocosim's tests (independent of the master: no robocosim code in it).
 *
 * The model header (-DMODEL_FILE='"name.h"') defines MODEL_GUID, NR, NI, NB (at least 1
 * each), the start arrays R0[NR], I0[NI], B0[NB] and
 *   static void model_outputs(double *r, int *i, int *b, double t)   outputs from inputs
 *   static int model_step(double *r, int *i, int *b, double t, double h, double *stopped)
 *       0 = step done; 1 = the model ends at *stopped (fmi2Discard, fmi2Terminated true);
 *       2 = the step cannot be done past *stopped (fmi2Discard, fmi2Terminated false).
 * Outputs are computed from the current inputs on every get (direct feedthrough, FMI 2.0
 * section 4.2.4: a get after a set returns values consistent with the new inputs).
 */
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2Functions.h"

#include MODEL_FILE

typedef struct {
    double r[NR];
    int i[NI];
    int b[NB];
    double t, last;
    int terminated;
    fmi2CallbackFunctions cb;
} Instance;

static void init_values(Instance *x) {
    memcpy(x->r, R0, sizeof R0);
    memcpy(x->i, I0, sizeof I0);
    memcpy(x->b, B0, sizeof B0);
    x->t = x->last = 0.0;
    x->terminated = 0;
}

const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
const char *fmi2GetVersion(void) { return fmi2Version; }
fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean on, size_t n, const fmi2String k[]) {
    (void)c; (void)on; (void)n; (void)k; return fmi2OK; }

fmi2Component fmi2Instantiate(fmi2String name, fmi2Type type, fmi2String guid, fmi2String res,
                              const fmi2CallbackFunctions *cb, fmi2Boolean vis, fmi2Boolean log) {
    Instance *x;
    (void)name; (void)res; (void)vis; (void)log;
    if (type != fmi2CoSimulation || strcmp(guid, MODEL_GUID) != 0) return NULL;
    x = (Instance *)calloc(1, sizeof(Instance));
    if (!x) return NULL;
    x->cb = *cb;
    init_values(x);
    return x;
}
void fmi2FreeInstance(fmi2Component c) { free(c); }
fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean td, fmi2Real tol, fmi2Real t0,
                               fmi2Boolean sd, fmi2Real t1) {
    (void)td; (void)tol; (void)sd; (void)t1;
    ((Instance *)c)->t = ((Instance *)c)->last = t0;
    return fmi2OK;
}
fmi2Status fmi2EnterInitializationMode(fmi2Component c) { (void)c; return fmi2OK; }
fmi2Status fmi2ExitInitializationMode(fmi2Component c) { (void)c; return fmi2OK; }
fmi2Status fmi2Terminate(fmi2Component c) { (void)c; return fmi2OK; }
fmi2Status fmi2Reset(fmi2Component c) { init_values((Instance *)c); return fmi2OK; }

#define GETTER(NAME, T, ARR, N)                                                        \
fmi2Status NAME(fmi2Component c, const fmi2ValueReference vr[], size_t n, T v[]) {     \
    Instance *x = (Instance *)c; size_t k;                                             \
    model_outputs(x->r, x->i, x->b, x->t);                                             \
    for (k = 0; k < n; k++) { if (vr[k] >= N) return fmi2Error; v[k] = x->ARR[vr[k]]; } \
    return fmi2OK; }
#define SETTER(NAME, T, ARR, N)                                                        \
fmi2Status NAME(fmi2Component c, const fmi2ValueReference vr[], size_t n, const T v[]) { \
    Instance *x = (Instance *)c; size_t k;                                             \
    for (k = 0; k < n; k++) { if (vr[k] >= N) return fmi2Error; x->ARR[vr[k]] = v[k]; } \
    return fmi2OK; }
GETTER(fmi2GetReal, fmi2Real, r, NR)
GETTER(fmi2GetInteger, fmi2Integer, i, NI)
GETTER(fmi2GetBoolean, fmi2Boolean, b, NB)
SETTER(fmi2SetReal, fmi2Real, r, NR)
SETTER(fmi2SetInteger, fmi2Integer, i, NI)
SETTER(fmi2SetBoolean, fmi2Boolean, b, NB)

fmi2Status fmi2DoStep(fmi2Component c, fmi2Real t, fmi2Real h, fmi2Boolean nsp) {
    Instance *x = (Instance *)c;
    double stopped = t;
    int rc;
    (void)nsp;
    if (x->terminated) return fmi2Error;
    model_outputs(x->r, x->i, x->b, t);
    rc = model_step(x->r, x->i, x->b, t, h, &stopped);
    if (rc != 0) {  /* FMI 2.0 section 4.2.3: discard, then the status queries say why */
        x->t = x->last = stopped;
        x->terminated = rc == 1;
        model_outputs(x->r, x->i, x->b, x->t);
        return fmi2Discard;
    }
    x->t = x->last = t + h;
    model_outputs(x->r, x->i, x->b, x->t);
    return fmi2OK;
}

fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind s, fmi2Real *v) {
    if (s != fmi2LastSuccessfulTime) return fmi2Error;
    *v = ((Instance *)c)->last;
    return fmi2OK;
}
fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind s, fmi2Boolean *v) {
    if (s != fmi2Terminated) return fmi2Error;
    *v = ((Instance *)c)->terminated;
    return fmi2OK;
}
fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind s, fmi2Status *v) {
    (void)c; (void)s; *v = fmi2OK; return fmi2Error; }
fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind s, fmi2Integer *v) {
    (void)c; (void)s; (void)v; return fmi2Error; }
fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind s, fmi2String *v) {
    (void)c; (void)s; (void)v; return fmi2Error; }

/* the state: a copy of the instance (implicit coupling repeats steps from it) */
fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *s) {
    Instance *copy = (Instance *)malloc(sizeof(Instance));
    if (!copy) return fmi2Error;
    memcpy(copy, c, sizeof(Instance));
    *s = copy;
    return fmi2OK;
}
fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate s) {
    memcpy(c, s, sizeof(Instance)); return fmi2OK; }
fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *s) {
    (void)c; free(*s); *s = NULL; return fmi2OK; }

#define UNSUPPORTED { return fmi2Error; }
fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                         fmi2String v[]) { (void)c; (void)vr; (void)n; (void)v; UNSUPPORTED }
fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                         const fmi2String v[]) { (void)c; (void)vr; (void)n; (void)v; UNSUPPORTED }
fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate s, size_t *n) {
    (void)c; (void)s; (void)n; UNSUPPORTED }
fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate s, fmi2Byte b[], size_t n) {
    (void)c; (void)s; (void)b; (void)n; UNSUPPORTED }
fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte b[], size_t n,
                                   fmi2FMUstate *s) { (void)c; (void)b; (void)n; (void)s; UNSUPPORTED }
fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference u[], size_t nu,
                                        const fmi2ValueReference k[], size_t nk,
                                        const fmi2Real dk[], fmi2Real du[]) {
    (void)c; (void)u; (void)nu; (void)k; (void)nk; (void)dk; (void)du; UNSUPPORTED }
fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                                       const fmi2Integer o[], const fmi2Real v[]) {
    (void)c; (void)vr; (void)n; (void)o; (void)v; UNSUPPORTED }
fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                                        const fmi2Integer o[], fmi2Real v[]) {
    (void)c; (void)vr; (void)n; (void)o; (void)v; UNSUPPORTED }
fmi2Status fmi2CancelStep(fmi2Component c) { (void)c; UNSUPPORTED }
