/* robocosim's native stepper: the exchange-and-step loop of orchestrator/algorithm.py in C.
 *
 * The Python master builds the plan (ports, transfers, recorder layout) once and calls
 * rc_run() for a stretch of steps between controller samples. The arithmetic is the
 * Python stepper's, operation for operation (t = t0 + k h, dst = src * factor + offset,
 * finiteness of the sum of a port's outputs), so both give identical results; compile
 * with -ffp-contract=off so no multiply-add is fused.
 */
#include <math.h>
#include <stddef.h>

typedef int (*get_fn)(void *, const unsigned *, size_t, double *);
typedef int (*set_fn)(void *, const unsigned *, size_t, const double *);
typedef int (*step_fn)(void *, double, double, int);

typedef struct {
    void *comp;
    get_fn get;
    set_fn set;
    step_fn step;
    const unsigned *out_vrs;
    double *out;
    long n_out;
    const unsigned *in_vrs;
    double *in;
    long n_in;
    long tr_begin, tr_end; /* Gauss-Seidel: this port's transfers */
} rc_port;

typedef struct {
    double *dst;
    const double *src;
    double factor, offset;
} rc_transfer;

typedef struct {
    double *data;     /* rows of width doubles: time, then the groups */
    long width, every, row, capacity;
    long n_groups;
    double **groups;
    long *sizes;
} rc_recorder;

enum { CALL_GET = 0, CALL_SET = 1, CALL_STEP = 2, CALL_NONFINITE = 3 };

/* The failing call, or (status -1) the last call begun: written before each call, so
 * that a supervising process that shares this struct (supervisor.py) can name the FMU
 * and call that crashed or hung; two stores a call. */
typedef struct {
    long port;
    int call;
    int status;
    double t;
} rc_failure;

#define BEGIN(index, which) (fail->port = (index), fail->call = (which), fail->status = -1)

static int read_outputs(rc_port *p, long index, rc_failure *fail) {
    long j;
    double sum = 0.0;
    int status;
    if (p->n_out == 0) return 0;
    BEGIN(index, CALL_GET);
    status = p->get(p->comp, p->out_vrs, (size_t)p->n_out, p->out);
    if (status > 1) {
        fail->port = index; fail->call = CALL_GET; fail->status = status;
        return 1;
    }
    for (j = 0; j < p->n_out; j++) sum += p->out[j];
    if (!isfinite(sum)) {
        fail->port = index; fail->call = CALL_NONFINITE; fail->status = 0;
        return 1;
    }
    return 0;
}

static int set_inputs(rc_port *p, long index, rc_failure *fail) {
    int status;
    if (p->n_in == 0) return 0;
    BEGIN(index, CALL_SET);
    status = p->set(p->comp, p->in_vrs, (size_t)p->n_in, p->in);
    if (status > 1) {
        fail->port = index; fail->call = CALL_SET; fail->status = status;
        return 1;
    }
    return 0;
}

static int do_step(rc_port *p, long index, double t, double h, rc_failure *fail) {
    int status;
    BEGIN(index, CALL_STEP);
    status = p->step(p->comp, t, h, 1);
    if (status > 1) {
        fail->port = index; fail->call = CALL_STEP; fail->status = status;
        return 1;
    }
    return 0;
}

static void record(rc_recorder *rec, long k, double t) {
    long g, j, c;
    double *row;
    if (!rec || k % rec->every || rec->row >= rec->capacity) return;
    row = rec->data + rec->row * rec->width;
    row[0] = t;
    c = 1;
    for (g = 0; g < rec->n_groups; g++)
        for (j = 0; j < rec->sizes[g]; j++) row[c++] = rec->groups[g][j];
    rec->row++;
}

/* Steps k0 .. k0 + n - 1 (algorithm 0: Jacobi, 1: Gauss-Seidel in port order), recording
 * each point k before its step. Returns the steps completed; on failure fills *fail. */
long rc_run(int algorithm, rc_port *ports, long np, rc_transfer *tr, long nt, double t0,
            double h, long k0, long n, rc_recorder *rec, rc_failure *fail) {
    long s, i, j;
    for (s = 0; s < n; s++) {
        long k = k0 + s;
        double t = t0 + k * h;
        fail->t = t;
        record(rec, k, t);
        if (algorithm == 0) {
            for (j = 0; j < nt; j++) *tr[j].dst = *tr[j].src * tr[j].factor + tr[j].offset;
            for (i = 0; i < np; i++) if (set_inputs(&ports[i], i, fail)) return s;
            for (i = 0; i < np; i++) if (do_step(&ports[i], i, t, h, fail)) return s;
            for (i = 0; i < np; i++) if (read_outputs(&ports[i], i, fail)) return s;
        } else {
            for (i = 0; i < np; i++) {
                rc_port *p = &ports[i];
                for (j = p->tr_begin; j < p->tr_end; j++)
                    *tr[j].dst = *tr[j].src * tr[j].factor + tr[j].offset;
                if (set_inputs(p, i, fail) || do_step(p, i, t, h, fail)
                    || read_outputs(p, i, fail)) return s;
            }
        }
    }
    return n;
}

/* One call's worth of arguments, so that Python converts a single pointer per call. */
typedef struct {
    int algorithm;
    rc_port *ports;
    long np;
    rc_transfer *tr;
    long nt;
    double t0, h;
    long k0, n;
    rc_recorder *rec;
    rc_failure *fail;
} rc_call;

long rc_run_call(rc_call *c) {
    return rc_run(c->algorithm, c->ports, c->np, c->tr, c->nt, c->t0, c->h, c->k0, c->n,
                  c->rec, c->fail);
}

/* results.csv rows: each value as printf's "%.16g" (Python's '%.16g' % x writes the same
 * digits; NaN always "nan", as Python writes it), comma-separated, one line per row.
 * Returns the bytes written into out (cap must hold rows * width * 25 bytes). */
#include <stdio.h>

long rc_format_csv(const double *data, long rows, long width, char *out, long cap) {
    long r, c, n = 0;
    for (r = 0; r < rows; r++) {
        for (c = 0; c < width; c++) {
            double v = data[r * width + c];
            if (cap - n < 32) return -1;
            if (isnan(v)) {
                out[n++] = 'n'; out[n++] = 'a'; out[n++] = 'n';
            } else {
                n += snprintf(out + n, (size_t)(cap - n), "%.16g", v);
            }
            out[n++] = c + 1 < width ? ',' : '\n';
        }
    }
    return n;
}
