/* A discrete PI speed controller around a generated model, in C: the plant is the generated C.
 *
 *   bgc compile examples/shunt_motor_drive.bg -o build/drive --target c
 *   cc -std=c99 -O2 -Ibuild/drive examples/closed_loop.c build/drive/shunt_motor_drive.c -lm -o closed_loop
 *
 * The same loop as examples/closed_loop.py: the shunt motor, loaded with -100 N m, held at 150 rad/s
 * by a PI controller sampled every 10 ms that sets the supply voltage E, its input (held between
 * samples, limited to [0, 400] V, the integrator frozen at a limit); the plant is integrated
 * between samples by the classical Runge-Kutta method with 100 steps of 0.1 ms. */
#include <math.h>
#include <stdio.h>

#include "shunt_motor_drive.h"

#define SET_POINT 150.0 /* rad/s */
#define PERIOD 0.01     /* s, the controller's sample period */
#define STEPS 100       /* Runge-Kutta steps per sample period */
#define KP 2.0          /* V per rad/s */
#define KI 20.0         /* V per rad */
#define E_MIN 0.0
#define E_MAX 400.0

static void step_rk4(double t, double h, double *x, const double *u, const double *p, const double *modes) {
    double k[4][SHUNT_MOTOR_DRIVE_N_STATES], y[SHUNT_MOTOR_DRIVE_N_STATES];
    const double c[4] = {0.0, 0.5, 0.5, 1.0};
    int s, i;
    for (s = 0; s < 4; ++s) {
        for (i = 0; i < SHUNT_MOTOR_DRIVE_N_STATES; ++i) {
            y[i] = x[i] + (s ? c[s] * h * k[s - 1][i] : 0.0);
        }
        shunt_motor_drive_rhs(t + c[s] * h, y, u, p, modes, k[s]);
    }
    for (i = 0; i < SHUNT_MOTOR_DRIVE_N_STATES; ++i) {
        x[i] += h / 6.0 * (k[0][i] + 2.0 * k[1][i] + 2.0 * k[2][i] + k[3][i]);
    }
}

/* E holding omega at a steady state (examples/shunt_motor_drive.bg's header). */
static double steady_voltage(const double *p, double omega) {
    const double k = p[SHUNT_MOTOR_DRIVE_P_K] / p[SHUNT_MOTOR_DRIVE_P_R_f];
    return sqrt(p[SHUNT_MOTOR_DRIVE_P_R_a] * (p[SHUNT_MOTOR_DRIVE_P_R_m] * omega - p[SHUNT_MOTOR_DRIVE_P_M_load])
                / (k * (1.0 - k * omega)));
}

int main(void) {
    double p[SHUNT_MOTOR_DRIVE_N_PARAMETERS], x[SHUNT_MOTOR_DRIVE_N_STATES], y[SHUNT_MOTOR_DRIVE_N_OUTPUTS];
    double u[SHUNT_MOTOR_DRIVE_N_INPUTS], modes[SHUNT_MOTOR_DRIVE_N_MODES + 1];
    double integral = 220.0, t = 0.0; /* the integrator starts at the nominal supply voltage */
    int sample, n;
    shunt_motor_drive_default_parameters(p);
    shunt_motor_drive_initial_modes(modes);
    shunt_motor_drive_default_inputs(0.0, p, u);
    shunt_motor_drive_x0(p, x);
    for (sample = 0; sample < 2000; ++sample) { /* 20 s */
        double error, command;
        shunt_motor_drive_outputs(t, x, u, p, modes, y);
        error = SET_POINT - y[SHUNT_MOTOR_DRIVE_Y_omega];
        command = KP * error + integral;
        u[SHUNT_MOTOR_DRIVE_U_E] = fmin(fmax(command, E_MIN), E_MAX);
        if (command > E_MIN && command < E_MAX) { /* anti-windup */
            integral += KI * PERIOD * error;
        }
        for (n = 0; n < STEPS; ++n) {
            step_rk4(t + n * (PERIOD / STEPS), PERIOD / STEPS, x, u, p, modes);
        }
        t = (sample + 1) * PERIOD;
    }
    shunt_motor_drive_outputs(t, x, u, p, modes, y);
    printf("omega = %.6f rad/s, E = %.6f V (steady state for %g rad/s: %.6f V)\n", y[SHUNT_MOTOR_DRIVE_Y_omega],
           u[SHUNT_MOTOR_DRIVE_U_E], SET_POINT, steady_voltage(p, SET_POINT));
    return 0;
}
