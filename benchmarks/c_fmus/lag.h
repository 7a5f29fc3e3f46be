/* First-order lag, y' = (u - y) / T, exact for u held over the step. vr: u, y, T, y_start */
#define MODEL_GUID "{robocosim-bench-lag}"
#define N_REAL 4
static const double START[N_REAL] = {0.0, 0.0, 0.05, 1.0};
static int model_check(const double *r, char *msg, size_t n) {
    if (!(r[2] > 0.0)) { snprintf(msg, n, "parameter T = %g must be > 0", r[2]); return 1; }
    return 0;
}
static int model_init(double *r) { r[1] = r[3]; return 0; }
static int model_step(double *r, double t, double h, char *msg, size_t n) {
    (void)t; (void)msg; (void)n;
    r[1] = r[0] + (r[1] - r[0]) * exp(-h / r[2]);
    return 0;
}
