"""Use a generated model from your own Python code: only numpy (and scipy for the integrator).

    python examples/use_python.py            # after `bgc compile models/shunt_motor.bg`
"""

import sys

from scipy.integrate import solve_ivp

sys.path.insert(0, "generated/shunt_motor")  # the directory bgc compile wrote
import shunt_motor as motor  # noqa: E402  (a plain module: bgc need not be installed)

p = motor.default_parameters()
p[motor.PARAMETER_NAMES.index("M_load")] = 0.0  # idle run-up, no load step
modes = motor.initial_modes()
u = motor.default_inputs(0.0, p)  # the inputs u (INPUT_NAMES); the shunt motor has none
run = solve_ivp(motor.rhs, (0.0, 20.0), motor.x0(p), args=(u, p, modes), jac=motor.jacobian,
                method="LSODA", rtol=1e-10, atol=1e-10)
omega, i_a = motor.outputs(20.0, run.y[:, -1], u, p, modes)[:2]
print(f"omega = {omega:.4f} rad/s, i_a = {i_a:.4f} A")  # Borutzky eq. 12.16: 172.4 1/s, 9.257 A
