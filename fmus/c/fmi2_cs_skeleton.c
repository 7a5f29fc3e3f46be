/* A minimal FMI 2.0 co-simulation FMU around a model of plain double variables.
 *
 * The model file (compiled in with -DMODEL_FILE='"name.h"') defines:
 *   N_REAL                       number of Real variables (value references 0..N_REAL-1)
 *   static const double START[N_REAL]
 *   static int model_check(const double *r, char *msg, size_t n)   0 = parameters valid
 *   static int model_init(double *r)                               after initialization
 *   static int model_step(double *r, double t, double h, char *msg, size_t n)  0 = ok
 * and may define MODEL_TERMINATE (then static int model_terminate(const double *r, char *msg,
 * size_t n), nonzero = fmi2Error) and MODEL_FREE (static void model_free(const double *r),
 * called by fmi2FreeInstance), MODEL_GET_FAILS (static int model_get_fails(const double *r),
 * nonzero: fmi2GetReal returns fmi2Error), and HAS_INPUT_DERIVATIVES: then fmi2SetRealInputDerivatives (order 1) stores
 * d/dt of inputs in the array der[N_REAL] the model reads as `model_der`, reset to zero
 * after each step (FMI 2.0: derivatives apply to the next step only).
 * Used by robocosim for the vendor-style motor FMU and the benchmark FMUs.
 */
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2Functions.h"

static double model_der[4096]; /* input derivatives of the instance being stepped */

#include MODEL_FILE

typedef struct {
    double r[N_REAL];
    double der[N_REAL];
    fmi2CallbackFunctions cb;
    char name[256];
    int logging;
    int initialized;
    int terminated;
    int failed;
} Instance;

static void logmsg(Instance *c, fmi2Status s, const char *category, const char *fmt, ...) {
    char buf[512];
    va_list ap;
    if (!c->cb.logger) return;
    if (s == fmi2OK && !c->logging) return;
    va_start(ap, fmt);
    vsnprintf(buf, sizeof buf, fmt, ap);
    va_end(ap);
    c->cb.logger(c->cb.componentEnvironment, c->name, s, category, "%s", buf);
}

const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
const char *fmi2GetVersion(void) { return fmi2Version; }

fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean on, size_t n, const fmi2String cat[]) {
    (void)n; (void)cat;
    ((Instance *)c)->logging = on;
    return fmi2OK;
}

fmi2Component fmi2Instantiate(fmi2String name, fmi2Type type, fmi2String guid, fmi2String res,
                              const fmi2CallbackFunctions *cb, fmi2Boolean visible,
                              fmi2Boolean logging) {
    Instance *c;
    (void)res; (void)visible;
    if (type != fmi2CoSimulation || !cb) return NULL;
    if (strcmp(guid, MODEL_GUID) != 0) {
        if (cb->logger) cb->logger(cb->componentEnvironment, name, fmi2Error, "logStatusError",
                                   "wrong GUID %s", guid);
        return NULL;
    }
    c = (Instance *)calloc(1, sizeof(Instance));
    if (!c) return NULL;
    c->cb = *cb;
    strncpy(c->name, name ? name : "?", sizeof c->name - 1);
    c->logging = logging;
    memcpy(c->r, START, sizeof START);
    return c;
}

void fmi2FreeInstance(fmi2Component c) {
#ifdef MODEL_FREE
    if (c) model_free(((Instance *)c)->r);
#endif
    free(c);
}

fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean td, fmi2Real tol, fmi2Real t0,
                               fmi2Boolean sd, fmi2Real t1) {
    (void)c; (void)td; (void)tol; (void)t0; (void)sd; (void)t1;
    return fmi2OK;
}

fmi2Status fmi2EnterInitializationMode(fmi2Component c) { (void)c; return fmi2OK; }

fmi2Status fmi2ExitInitializationMode(fmi2Component c) {
    Instance *x = (Instance *)c;
    char msg[256] = "";
    if (model_check(x->r, msg, sizeof msg) != 0) {
        logmsg(x, fmi2Error, "logStatusError", "%s", msg);
        return fmi2Error;
    }
    model_init(x->r);
    x->initialized = 1;
    return fmi2OK;
}

fmi2Status fmi2Terminate(fmi2Component c) {
    Instance *x = (Instance *)c;
    x->terminated = 1;
#ifdef MODEL_TERMINATE
    {
        char msg[256] = "";
        if (model_terminate(x->r, msg, sizeof msg) != 0) {
            logmsg(x, fmi2Error, "logStatusError", "%s", msg);
            return fmi2Error;
        }
    }
#endif
    return fmi2OK;
}

fmi2Status fmi2Reset(fmi2Component c) {
    Instance *x = (Instance *)c;
    memcpy(x->r, START, sizeof START);
    x->initialized = x->terminated = x->failed = 0;
    return fmi2OK;
}

fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Real v[]) {
    Instance *x = (Instance *)c;
    size_t k;
#ifdef MODEL_GET_FAILS
    if (model_get_fails(x->r)) {
        logmsg(x, fmi2Error, "logStatusError", "outputs refused on purpose");
        return fmi2Error;
    }
#endif
    for (k = 0; k < n; k++) {
        if (vr[k] >= N_REAL) return fmi2Error;
        v[k] = x->r[vr[k]];
    }
    return fmi2OK;
}

fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                       const fmi2Real v[]) {
    Instance *x = (Instance *)c;
    size_t k;
    for (k = 0; k < n; k++) {
        if (vr[k] >= N_REAL) return fmi2Error;
        if (!isfinite(v[k])) {
            logmsg(x, fmi2Error, "logStatusError", "non-finite value for valueReference %u",
                   (unsigned)vr[k]);
            return fmi2Error;
        }
        x->r[vr[k]] = v[k];
    }
    return fmi2OK;
}

fmi2Status fmi2DoStep(fmi2Component c, fmi2Real t, fmi2Real h, fmi2Boolean nsp) {
    Instance *x = (Instance *)c;
    char msg[256] = "";
    (void)nsp;
    int rc;
    if (x->failed) return fmi2Error;
    memcpy(model_der, x->der, sizeof x->der);
    rc = model_step(x->r, t, h, msg, sizeof msg);
    memset(x->der, 0, sizeof x->der);
    if (rc != 0) {
        x->failed = 1;
        logmsg(x, fmi2Error, "logStatusError", "%s", msg);
        return fmi2Error;
    }
    return fmi2OK;
}

fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                                       const fmi2Integer order[], const fmi2Real v[]) {
#ifdef HAS_INPUT_DERIVATIVES
    Instance *x = (Instance *)c;
    size_t k;
    for (k = 0; k < n; k++) {
        if (vr[k] >= N_REAL || order[k] != 1 || !isfinite(v[k])) return fmi2Error;
        x->der[vr[k]] = v[k];
    }
    return fmi2OK;
#else
    (void)c; (void)vr; (void)n; (void)order; (void)v;
    return fmi2Error;
#endif
}

/* -- what this FMU does not offer ------------------------------------------------ */
#define UNSUPPORTED(x) { (void)x; return fmi2Error; }
fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                          fmi2Integer v[]) { (void)vr; (void)n; (void)v; UNSUPPORTED(c) }
fmi2Status fmi2GetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                          fmi2Boolean v[]) { (void)vr; (void)n; (void)v; UNSUPPORTED(c) }
fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                         fmi2String v[]) { (void)vr; (void)n; (void)v; UNSUPPORTED(c) }
fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                          const fmi2Integer v[]) { (void)vr; (void)n; (void)v; UNSUPPORTED(c) }
fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                          const fmi2Boolean v[]) { (void)vr; (void)n; (void)v; UNSUPPORTED(c) }
fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                         const fmi2String v[]) { (void)vr; (void)n; (void)v; UNSUPPORTED(c) }
fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *s) { (void)s; UNSUPPORTED(c) }
fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate s) { (void)s; UNSUPPORTED(c) }
fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *s) { (void)s; UNSUPPORTED(c) }
fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate s, size_t *n) {
    (void)s; (void)n; UNSUPPORTED(c) }
fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate s, fmi2Byte b[], size_t n) {
    (void)s; (void)b; (void)n; UNSUPPORTED(c) }
fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte b[], size_t n,
                                   fmi2FMUstate *s) { (void)b; (void)n; (void)s; UNSUPPORTED(c) }
fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference u[], size_t nu,
                                        const fmi2ValueReference k[], size_t nk,
                                        const fmi2Real dk[], fmi2Real du[]) {
    (void)u; (void)nu; (void)k; (void)nk; (void)dk; (void)du; UNSUPPORTED(c) }
fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                                        const fmi2Integer o[], fmi2Real v[]) {
    (void)vr; (void)n; (void)o; (void)v; UNSUPPORTED(c) }
fmi2Status fmi2CancelStep(fmi2Component c) { UNSUPPORTED(c) }
fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind s, fmi2Status *v) {
    (void)s; (void)v; UNSUPPORTED(c) }
fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind s, fmi2Real *v) {
    (void)s; (void)v; UNSUPPORTED(c) }
fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind s, fmi2Integer *v) {
    (void)s; (void)v; UNSUPPORTED(c) }
fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind s, fmi2Boolean *v) {
    (void)s; (void)v; UNSUPPORTED(c) }
fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind s, fmi2String *v) {
    (void)s; (void)v; UNSUPPORTED(c) }
