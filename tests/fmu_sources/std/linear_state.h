/* dx/dt = -a x + b u, solved exactly over a step with u held:
 * x(t + h) = x_inf + (x(t) - x_inf) exp(-a h), x_inf = b u / a. Output x (no feedthrough). */
#define MODEL_GUID "{std-linear-state-1}"
#define NR 5 /* u, x, a, b, x0 */
#define NI 1
#define NB 1
static const double R0[NR] = {0.0, 1.0, 2.0, 1.0, 1.0};
static const int I0[NI] = {0};
static const int B0[NB] = {0};
static void model_outputs(double *r, int *i, int *b, double t) {
    (void)r; (void)i; (void)b; (void)t;
}
static int model_step(double *r, int *i, int *b, double t, double h, double *stopped) {
    double x_inf = r[3] * r[0] / r[2];
    (void)i; (void)b; (void)t; (void)stopped;
    r[1] = x_inf + (r[1] - x_inf) * exp(-r[2] * h);
    return 0;
}
