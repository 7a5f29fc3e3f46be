/* "Vendor" motor FMU: the same two PM DC motors of eq. (1) as Motor.fmu, written in C
 * with another vendor's names and units, as a real vendor FMU would come:
 *   inputs  V_a1, V_a2 [V] armature voltages; n_1, n_2 [rpm] shaft speeds
 *   outputs I_a1, I_a2 [mA] armature currents; T_m1, T_m2 [N.m] torques
 *   params  L_a, R_a [per motor], k_e (back-emf, V.s/rad), k_t (N.m/A), fault_time [s]
 * Exact solution of L di/dt + R i + k_e w = u for inputs held over the step.
 * fault_time: doStep returns fmi2Error once t + h exceeds it (to test error handling).
 * Input derivatives (fmi2SetRealInputDerivatives, order 1) of V_a and n make the inputs
 * ramps over the step, solved exactly (canInterpolateInputs = true). */
#define HAS_INPUT_DERIVATIVES 1
#define MODEL_GUID "{robocosim-vendor-motor-1}"
#define N_REAL 17
enum { V1, V2, N1, N2, I1, I2, T1, T2, L1, L2, R1, R2, KE1, KE2, KT1, KT2, FAULT };
static const double START[N_REAL] = {0, 0, 0, 0, 0, 0, 0, 0, 0.025, 0.025, 1.0, 1.0,
                                     1.0, 1.0, 10.0, 10.0, 1e300};
static const double RPM = 0.10471975511965977; /* rad/s per rpm: 2 pi / 60 */

static int model_check(const double *r, char *msg, size_t n) {
    int k;
    for (k = 0; k < 2; k++) {
        if (!(r[L1 + k] > 0)) { snprintf(msg, n, "parameter L_a%d = %g must be > 0", k + 1, r[L1 + k]); return 1; }
        if (!(r[R1 + k] > 0)) { snprintf(msg, n, "parameter R_a%d = %g must be > 0", k + 1, r[R1 + k]); return 1; }
    }
    return 0;
}

static int model_init(double *r) {
    r[T1] = r[KT1] * 1e-3 * r[I1];
    r[T2] = r[KT2] * 1e-3 * r[I2];
    return 0;
}

static int model_step(double *r, double t, double h, char *msg, size_t n) {
    int k;
    if (t + h > r[FAULT]) {
        snprintf(msg, n, "winding temperature sensor fault at t = %g s", t + h);
        return 1;
    }
    for (k = 0; k < 2; k++) {
        double i = 1e-3 * r[I1 + k];                      /* mA -> A */
        double w = RPM * r[N1 + k];                       /* rpm -> rad/s */
        double dw = RPM * model_der[N1 + k], du = model_der[V1 + k];
        double L = r[L1 + k], R = r[R1 + k], ke = r[KE1 + k];
        double a = R / L, e = exp(-a * h);
        double f0 = (r[V1 + k] - ke * w) / L, f1 = (du - ke * dw) / L;
        /* i(h) = i0 e^{-ah} + f0 (1 - e^{-ah})/a + f1 (h/a - (1 - e^{-ah})/a^2) */
        i = i * e + f0 * (1.0 - e) / a + f1 * (h / a - (1.0 - e) / (a * a));
        r[I1 + k] = 1e3 * i;
        r[T1 + k] = r[KT1 + k] * i;
        r[V1 + k] += du * h;                              /* inputs at the end of the ramp */
        r[N1 + k] += model_der[N1 + k] * h;
    }
    return 0;
}
