/* An integrator y' = u that misbehaves on purpose, for the supervisor's tests
 * (tests/test_supervisor.py). vr: u, y, mode, at. From t >= at, fmi2DoStep does
 * mode 1: a segfault, 2: abort(), 3: exit(0), 4: sleep for ever, 5: spin for ever;
 * mode 6: a segfault in fmi2FreeInstance after a complete run; 7: fmi2Terminate
 * returns fmi2Error; 8: fmi2GetReal returns fmi2Error from t >= at on. Mode 0: a
 * well-behaved integrator. */
#include <unistd.h>
#define MODEL_GUID "{robocosim-test-misbehave}"
#define N_REAL 4
#define MODEL_TERMINATE
#define MODEL_FREE
#define MODEL_GET_FAILS
static const double START[N_REAL] = {1.0, 0.0, 0.0, 0.0};
static int model_check(const double *r, char *msg, size_t n) { (void)r; (void)msg; (void)n; return 0; }
static int model_init(double *r) { (void)r; return 0; }
static int model_step(double *r, double t, double h, char *msg, size_t n) {
    int mode = (int)r[2];
    (void)msg; (void)n;
    if (t >= r[3] - 1e-12) {
        if (mode == 1) *(volatile int *)0 = 1;
        if (mode == 2) abort();
        if (mode == 3) exit(0);
        if (mode == 4) for (;;) sleep(1000);
        if (mode == 5) { volatile unsigned long spin = 0; for (;;) spin++; }
        if (mode == 8) r[2] = 108; /* its outputs are refused from now on */
    }
    r[1] += h * r[0];
    return 0;
}
static int model_terminate(const double *r, char *msg, size_t n) {
    if ((int)r[2] != 7) return 0;
    snprintf(msg, n, "terminate refused on purpose (mode 7)");
    return 1;
}
static void model_free(const double *r) {
    if ((int)r[2] == 6) *(volatile int *)0 = 1;
}
static int model_get_fails(const double *r) { return (int)r[2] == 108; }
