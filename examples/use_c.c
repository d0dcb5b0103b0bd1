/* Use a generated model from your own C code: include the header, link the model's .c and -lm.
 *
 *   cc -std=c99 -O2 -Igenerated/shunt_motor examples/use_c.c generated/shunt_motor/shunt_motor.c -lm
 *
 * A fixed-step classical Runge-Kutta integrator over the generated right-hand side: the idle
 * run-up of the shunt motor (load torque set to zero), printed at t = 20 s. */
#include <stdio.h>

#include "shunt_motor.h"

static void step_rk4(double t, double h, double *x, const double *u, const double *p, const double *modes) {
    double k[4][SHUNT_MOTOR_N_STATES], y[SHUNT_MOTOR_N_STATES];
    const double c[4] = {0.0, 0.5, 0.5, 1.0};
    int s, i;
    for (s = 0; s < 4; ++s) {
        for (i = 0; i < SHUNT_MOTOR_N_STATES; ++i) {
            y[i] = x[i] + (s ? c[s] * h * k[s - 1][i] : 0.0);
        }
        shunt_motor_rhs(t + c[s] * h, y, u, p, modes, k[s]);
    }
    for (i = 0; i < SHUNT_MOTOR_N_STATES; ++i) {
        x[i] += h / 6.0 * (k[0][i] + 2.0 * k[1][i] + 2.0 * k[2][i] + k[3][i]);
    }
}

int main(void) {
    double p[SHUNT_MOTOR_N_PARAMETERS], x[SHUNT_MOTOR_N_STATES], y[SHUNT_MOTOR_N_OUTPUTS];
    double modes[SHUNT_MOTOR_N_MODES + 1]; /* +1: a model without modes still gets a valid array */
    double u[SHUNT_MOTOR_N_INPUTS + 1];    /* the inputs (the shunt motor has none) */
    const double h = 1e-3;
    int n;
    shunt_motor_default_parameters(p);
    shunt_motor_initial_modes(modes);
    p[SHUNT_MOTOR_P_M_load] = 0.0;
    shunt_motor_x0(p, x);
    shunt_motor_default_inputs(0.0, p, u);
    for (n = 0; n < 20000; ++n) {
        step_rk4(n * h, h, x, u, p, modes);
    }
    shunt_motor_outputs(20.0, x, u, p, modes, y);
    printf("omega = %.4f rad/s, i_a = %.4f A\n", y[SHUNT_MOTOR_Y_omega], y[SHUNT_MOTOR_Y_i_a]);
    return 0;
}
