"""Scalable model families for the benchmarks, written as .bg text.

``chain(n)``: n mass-spring-damper cells (a 1-junction with I and R, a 0-junction with C, per cell);
``rc_ladder(n)``: n RC stages; ``tanks(n)``: a cascade of n tanks joined by orifice valves.
"""

from __future__ import annotations


def chain(n: int) -> str:
    lines = [f"model chain_{n}", "  param m = 1 [kg]; param k = 100 [N/m]; param d = 0.5 [N*s/m]; param F = 1 [N]",
             "  Se force = F"]
    for i in range(1, n + 1):
        lines += [f"  1 v{i}; I mass{i} = m; R damp{i} = d; 0 s{i}; C spring{i} = 1/k",
                  f"  bond v{i} -> mass{i}; bond v{i} -> damp{i}; bond v{i} -> s{i}; bond s{i} -> spring{i}"]
        if i < n:
            lines.append(f"  bond s{i} -> v{i + 1}")
    lines += ["  Sf wall = 0", f"  bond s{n} -> wall" if n else "", "  bond force -> v1", "end", ""]
    return "\n".join(lines)


def rc_ladder(n: int) -> str:
    lines = [f"model rc_{n}", "  param R = 1 [Ohm]; param C = 1e-3 [F]; param U = 1 [V]", "  Se source = U", "  0 n0",
             "  bond source -> n0"]
    for i in range(1, n + 1):
        lines += [f"  1 i{i}; R r{i} = R; 0 n{i}; C c{i} = C",
                  f"  bond n{i - 1} -> i{i}; bond i{i} -> r{i}; bond i{i} -> n{i}; bond n{i} -> c{i}"]
    return "\n".join(lines + ["end", ""])


def tanks(n: int) -> str:
    lines = [f"model tanks_{n}", "  param A = 1 [m^2]; param a = 0.01 [m^2]; param rho = 1000 [kg/m^3]",
             "  param g = 9.81 [m/s^2]; param Q = 0.01 [m^3/s]", "  Sf pump = Q", "  bond pump -> p1"]
    for i in range(1, n + 1):
        lines += [f"  0 p{i}; C tank{i} = A/(rho*g); bond p{i} -> tank{i}",
                  f"  1 q{i}; R valve{i}: f = a*sign(e)*sqrt(2/rho*abs(e)); bond p{i} -> q{i}; bond q{i} -> valve{i}"]
        lines.append(f"  bond q{i} -> p{i + 1}" if i < n else f"  Se outside = 0; bond outside -> q{i}")
    return "\n".join(lines + ["end", ""])
