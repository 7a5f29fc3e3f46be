/* Direct feedthrough: r_out = k r_in + c, i_out = i_in + di, b_out = b_in xor invert. */
#define MODEL_GUID "{std-feedthrough-1}"
#define NR 4 /* r_in, r_out, k, c */
#define NI 3 /* i_in, i_out, di */
#define NB 3 /* b_in, b_out, invert */
static const double R0[NR] = {0.0, 0.0, 1.0, 0.0};
static const int I0[NI] = {0, 0, 0};
static const int B0[NB] = {0, 0, 0};
static void model_outputs(double *r, int *i, int *b, double t) {
    (void)t;
    r[1] = r[2] * r[0] + r[3];
    i[1] = i[0] + i[2];
    b[1] = (b[0] != 0) != (b[2] != 0);
}
static int model_step(double *r, int *i, int *b, double t, double h, double *stopped) {
    (void)r; (void)i; (void)b; (void)t; (void)h; (void)stopped;
    return 0;
}
