"""A discrete PI speed controller around a generated model: the plant is plain generated Python.

    bgc compile examples/shunt_motor_drive.bg -o build/drive
    python examples/closed_loop.py build/drive

The shunt motor of examples/shunt_motor_drive.bg, loaded with -100 N m from the start, is held at
150 rad/s by a PI controller sampled every 10 ms that sets its input, the supply voltage E (held
between samples, limited to [0, 400] V, the integrator frozen while the output is at a limit).
Between two samples scipy integrates the generated rhs with the input constant.  At the end the
speed is the set point and E the voltage the steady-state equations give for it.
"""

import math
import sys

from scipy.integrate import solve_ivp

sys.path.insert(0, sys.argv[1] if len(sys.argv) > 1 else "build/drive")
import shunt_motor_drive as motor  # noqa: E402  (a plain module: bgc need not be installed)

SET_POINT = 150.0  # rad/s
PERIOD = 0.01  # s, the controller's sample period
KP, KI = 2.0, 20.0  # V per rad/s, V per rad
E_MIN, E_MAX = 0.0, 400.0


def run(t_end: float = 20.0) -> tuple[float, float]:
    """omega and E at t_end under PI control."""
    p, modes = motor.default_parameters(), motor.initial_modes()
    x = motor.x0(p)
    omega_index = motor.OUTPUT_NAMES.index("omega")
    integral, t = 220.0, 0.0  # the integrator starts at the nominal supply voltage
    for _ in range(round(t_end / PERIOD)):
        omega = motor.outputs(t, x, [0.0], p, modes)[omega_index]
        error = SET_POINT - omega
        command = KP * error + integral
        u = [min(max(command, E_MIN), E_MAX)]
        if E_MIN < command < E_MAX:  # anti-windup: integrate only while the output is not limited
            integral += KI * PERIOD * error
        step = solve_ivp(motor.rhs, (t, t + PERIOD), x, args=(u, p, modes), jac=motor.jacobian,
                         method="LSODA", rtol=1e-10, atol=1e-10)
        x, t = step.y[:, -1], t + PERIOD
    return motor.outputs(t, x, u, p, modes)[omega_index], u[0]


def steady_voltage(omega: float) -> float:
    """E holding omega at a steady state (examples/shunt_motor_drive.bg's header)."""
    value = dict(zip(motor.PARAMETER_NAMES, motor.default_parameters(), strict=True))
    k = value["K"] / value["R_f"]
    return math.sqrt(value["R_a"] * (value["R_m"] * omega - value["M_load"]) / (k * (1.0 - k * omega)))


if __name__ == "__main__":
    omega, voltage = run()
    print(f"omega = {omega:.6f} rad/s, E = {voltage:.6f} V (steady state for {SET_POINT:g} rad/s: "
          f"{steady_voltage(SET_POINT):.6f} V)")
