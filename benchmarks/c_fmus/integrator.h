/* Integrator with gain, y' = -k u. vr: u, y, k, y_start */
#define MODEL_GUID "{robocosim-bench-integrator}"
#define N_REAL 4
static const double START[N_REAL] = {0.0, 0.0, 20.0, 0.0};
static int model_check(const double *r, char *msg, size_t n) { (void)r; (void)msg; (void)n; return 0; }
static int model_init(double *r) { r[1] = r[3]; return 0; }
static int model_step(double *r, double t, double h, char *msg, size_t n) {
    (void)t; (void)msg; (void)n;
    r[1] -= r[2] * r[0] * h;
    return 0;
}
