/* robocosim's controller loop in C: execution.py's stepping loop for the points where
 * nothing unusual happens, as a CPython extension (built beside stepper.c).
 *
 * For k = k_begin .. k_end - 1: at a controller sample (k % decimation == 0) the
 * measurements become a tuple of floats (src * factor + offset, as bus.measurement_reader),
 * the controller is called, its commands and signals go into the held buffers and the
 * commands to their targets (u * factor + offset, as bus.command_writer); then the native
 * stepper runs to the next sample. The arithmetic is the Python loop's, operation for
 * operation (compile with -ffp-contract=off). Anything else goes back to the Python loop,
 * which then handles point k itself: a stop request, a controller result that is not two
 * sequences of finite floats of the right lengths (commands and signals both) (handed back as is, the controller is
 * not called again), an exception (k left in call->k0), a failing FMU call.
 *
 * The energy meter (energy.py's EnergyMeter.exchange, operation for operation) runs here
 * too after each step when state["meter_n"] > 0: its bonds' values are read from the bus
 * and its totals kept in state["meter_acc"] (energy.py copies them in and out).
 *
 * run(state, k_begin, k_end) -> (k, status, payload); state["after"]: see below
 *   status 0: reached k_end, or a stop request was seen before point k
 *   status 1: the native stepper failed at point k (its failure record says how)
 *   status 2: the controller's result at point k is payload; the Python loop checks it
 */
#define PY_SSIZE_T_CLEAN
#include <Python.h>
#include <math.h>

typedef long (*run_fn)(void *);

typedef struct { /* the native stepper's rc_call, as stepper.c declares it */
    int algorithm;
    void *ports;
    long np;
    void *tr;
    long nt;
    double t0, h;
    long k0, n;
    void *rec;
    void *fail;
} rc_call;

/* One exchange of the power bonds after a step of length hx (energy.py _compile_powers and
 * EnergyMeter.exchange): value = k v (if k != 1) + o (if o != 0); per bond
 * x = e_X f_held, r = e_held f_Y - x; sums left to right as Python's a + b + c.
 * src/fk/fo hold 4 entries a bond: effort_out, flow_in, effort_in, flow_out.
 * acc: abs_total, net_total, transferred, max_step, exchanges. */
static void meter_exchange(long n, double **src, const double *fk, const double *fo,
                           double *acc, double hx) {
    double step_abs = 0.0, net = 0.0, transferred = 0.0;
    for (long j = 0; j < n; j++) {
        double v[4];
        for (int s = 0; s < 4; s++) {
            long m = 4 * j + s;
            double x = *src[m];
            if (fk[m] != 1.0) x = fk[m] * x;
            if (fo[m] != 0.0) x = x + fo[m];
            v[s] = x;
        }
        double x = v[0] * v[1];
        double r = v[2] * v[3] - x;
        if (j == 0) {
            step_abs = fabs(r); net = r; transferred = fabs(x);
        } else {
            step_abs += fabs(r); net += r; transferred += fabs(x);
        }
    }
    step_abs *= hx;
    acc[0] += step_abs;
    acc[1] += net * hx;
    acc[2] += transferred * hx;
    if (step_abs > acc[3]) acc[3] = step_abs;
    acc[4] += 1.0;
}

static int as_long(PyObject *o, const char *key, long *out) {
    PyObject *v = PyDict_GetItemString(o, key);
    if (!v) { PyErr_Format(PyExc_KeyError, "%s", key); return -1; }
    *out = PyLong_AsLong(v);
    return PyErr_Occurred() ? -1 : 0;
}

static void *as_pointer(PyObject *o, const char *key) {
    PyObject *v = PyDict_GetItemString(o, key);
    if (!v) { PyErr_Format(PyExc_KeyError, "%s", key); return NULL; }
    return PyLong_AsVoidPtr(v);
}

/* state: a dict of addresses and counts made by execution.py (see _fast_loop there) */
static PyObject *run(PyObject *self, PyObject *args) {
    PyObject *state, *control, *stop;
    long k, k_end, decimation, n_meas, n_u, n_sig, n_targets, release, convert, meter_n;
    if (!PyArg_ParseTuple(args, "Oll", &state, &k, &k_end)) return NULL;
    rc_call *call = (rc_call *)as_pointer(state, "call");
    run_fn run_native = (run_fn)as_pointer(state, "run");
    double **meas_src = (double **)as_pointer(state, "meas_src");
    double *meas_f = (double *)as_pointer(state, "meas_factor");
    double *meas_o = (double *)as_pointer(state, "meas_offset");
    double *commands = (double *)as_pointer(state, "commands");
    double *signals = (double *)as_pointer(state, "signals");
    long *tgt_j = (long *)as_pointer(state, "target_index");
    double **tgt_dst = (double **)as_pointer(state, "target_dst");
    double *tgt_f = (double *)as_pointer(state, "target_factor");
    double *tgt_o = (double *)as_pointer(state, "target_offset");
    if (PyErr_Occurred()) return NULL;
    if (as_long(state, "decimation", &decimation) || as_long(state, "n_meas", &n_meas)
        || as_long(state, "n_u", &n_u) || as_long(state, "n_sig", &n_sig)
        || as_long(state, "n_targets", &n_targets) || as_long(state, "release_gil", &release)
        || as_long(state, "meas_convert", &convert) || as_long(state, "meter_n", &meter_n))
        return NULL;
    double **meter_src = NULL, *meter_k = NULL, *meter_o = NULL, *meter_acc = NULL;
    if (meter_n > 0) {
        meter_src = (double **)as_pointer(state, "meter_src");
        meter_k = (double *)as_pointer(state, "meter_factor");
        meter_o = (double *)as_pointer(state, "meter_offset");
        meter_acc = (double *)as_pointer(state, "meter_acc");
        if (PyErr_Occurred()) return NULL;
        if (decimation != 1) { /* it meters exchanges of one step only (energy.py) */
            PyErr_SetString(PyExc_ValueError, "meter_n > 0 needs decimation 1");
            return NULL;
        }
    }
    control = PyDict_GetItemString(state, "control");
    stop = PyDict_GetItemString(state, "stop");
    /* after(k, t) at every point the native stepper reaches: observers that must see every
       step (the energy meter); None: no call. Their step_complete is idempotent for a point
       seen twice (the Python loop calls it again where the C loop hands over). */
    PyObject *after = PyDict_GetItemString(state, "after");
    if (!control || !stop || !after) {
        PyErr_SetString(PyExc_KeyError, "control, stop, after");
        return NULL;
    }
    const double t0 = call->t0, h = call->h;

    while (k < k_end) {
        call->k0 = k; /* where an exception leaves the loop */
        if (PyErr_CheckSignals() < 0) return NULL;
        PyObject *signum = PyObject_GetAttrString(stop, "signum");
        if (!signum) return NULL;
        int stopping = signum != Py_None;
        Py_DECREF(signum);
        if (stopping) return Py_BuildValue("(liO)", k, 0, Py_None);
        double t = t0 + k * h;
        if (k % decimation == 0) {
            PyObject *y = PyTuple_New(n_meas);
            if (!y) return NULL;
            for (long i = 0; i < n_meas; i++) {
                double v = *meas_src[i];
                if (convert) v = v * meas_f[i] + meas_o[i]; /* all or none, as the reader */
                PyObject *f = PyFloat_FromDouble(v);
                if (!f) { Py_DECREF(y); return NULL; }
                PyTuple_SET_ITEM(y, i, f);
            }
            PyObject *tf = PyFloat_FromDouble(t);
            if (!tf) { Py_DECREF(y); return NULL; }
            PyObject *res = PyObject_CallFunctionObjArgs(control, tf, y, NULL);
            Py_DECREF(tf);
            Py_DECREF(y);
            if (!res) return NULL;
            /* (u, sig): two tuples or lists of finite floats of the right lengths */
            int clean = PyTuple_Check(res) && PyTuple_GET_SIZE(res) == 2;
            PyObject *u = clean ? PyTuple_GET_ITEM(res, 0) : NULL;
            PyObject *sig = clean ? PyTuple_GET_ITEM(res, 1) : NULL;
            clean = clean && (PyTuple_Check(u) || PyList_Check(u))
                    && (PyTuple_Check(sig) || PyList_Check(sig))
                    && PySequence_Fast_GET_SIZE(u) == n_u
                    && PySequence_Fast_GET_SIZE(sig) == n_sig;
            if (clean) {
                PyObject **items = PySequence_Fast_ITEMS(u);
                for (long j = 0; j < n_u && clean; j++) {
                    if (!PyFloat_CheckExact(items[j])) { clean = 0; break; }
                    double v = PyFloat_AS_DOUBLE(items[j]);
                    if (!isfinite(v)) clean = 0;
                }
                items = PySequence_Fast_ITEMS(sig);
                for (long j = 0; j < n_sig && clean; j++)
                    if (!PyFloat_CheckExact(items[j]) || !isfinite(PyFloat_AS_DOUBLE(items[j])))
                        clean = 0;  /* a NaN signal is recorded: the metrics read it */
            }
            if (!clean) { /* the Python loop checks it and says what is wrong */
                PyObject *out = Py_BuildValue("(liO)", k, 2, res);
                Py_DECREF(res);
                return out;
            }
            PyObject **uu = PySequence_Fast_ITEMS(u), **ss = PySequence_Fast_ITEMS(sig);
            for (long j = 0; j < n_u; j++) commands[j] = PyFloat_AS_DOUBLE(uu[j]);
            for (long j = 0; j < n_sig; j++) signals[j] = PyFloat_AS_DOUBLE(ss[j]);
            for (long m = 0; m < n_targets; m++)
                *tgt_dst[m] = commands[tgt_j[m]] * tgt_f[m] + tgt_o[m];
            Py_DECREF(res);
        }
        long chunk = decimation - k % decimation;
        if (chunk > k_end - k) chunk = k_end - k;
        call->k0 = k;
        call->n = chunk;
        long done;
        if (release) {
            Py_BEGIN_ALLOW_THREADS
            done = run_native(call);
            Py_END_ALLOW_THREADS
        } else {
            done = run_native(call);
        }
        if (done < chunk) {
            call->k0 = k + done;
            return Py_BuildValue("(liO)", k + done, 1, Py_None);
        }
        k += chunk;
        if (meter_n > 0) /* chunk is 1: the step from t_k-1 to t_k, as the observer's t - t0 */
            meter_exchange(meter_n, meter_src, meter_k, meter_o, meter_acc,
                           (t0 + k * h) - (t0 + (k - 1) * h));
        if (after != Py_None) {
            PyObject *r = PyObject_CallFunction(after, "ld", k, t0 + k * h);
            if (!r) return NULL;
            Py_DECREF(r);
        }
    }
    call->k0 = k;
    return Py_BuildValue("(liO)", k, 0, Py_None);
}

static PyMethodDef methods[] = {
    {"run", run, METH_VARARGS, "run(state, k_begin, k_end) -> (k, status, payload)"},
    {NULL, NULL, 0, NULL}};

static struct PyModuleDef module = {PyModuleDef_HEAD_INIT, "_rcloop", NULL, -1, methods};

PyMODINIT_FUNC PyInit__rcloop(void) { return PyModule_Create(&module); }
