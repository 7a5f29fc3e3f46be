/* A counter that ends at stop_at: y = time, count = steps done; a step passing stop_at
 * goes to stop_at and returns fmi2Discard with fmi2Terminated = terminate. */
#define MODEL_GUID "{std-stopper-1}"
#define NR 2 /* y, stop_at */
#define NI 1 /* count */
#define NB 1 /* terminate */
static const double R0[NR] = {0.0, 0.95};
static const int I0[NI] = {0};
static const int B0[NB] = {1};
static void model_outputs(double *r, int *i, int *b, double t) {
    (void)i; (void)b;
    r[0] = t;
}
static int model_step(double *r, int *i, int *b, double t, double h, double *stopped) {
    if (t + h > r[1] * (1.0 + 1e-12)) {
        *stopped = r[1];
        return b[0] ? 1 : 2;
    }
    i[0] += 1;
    return 0;
}
