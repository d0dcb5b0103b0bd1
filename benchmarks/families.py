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


def ladder(n: int) -> str:
    """A voltage source driving n series/shunt resistor stages into one capacitor (every value a param).

    Stage i: a 1-junction ``s_i`` with the series resistor ``rs_i``, then a 0-junction ``p_i`` with
    the shunt resistor ``rp_i``.  The only storage element is the capacitor at the end, so the
    resistive network between the source and it is one algebraic loop (all of it)."""
    lines = [f"model ladder_{n}"]
    for i in range(1, n + 1):
        lines.append(f"  param Rs{i} = {1 + 0.1 * (i % 7):.1f}; param Rp{i} = {2 + 0.07 * (i % 11):.2f}")
    lines += ["  param Cl = 0.5; param U = 1", "  Se src = U", "  C cap = Cl"]
    for i in range(1, n + 1):
        previous = "src" if i == 1 else f"p{i - 1}"
        lines += [f"  1 s{i}; R rs{i} = Rs{i}; 0 p{i}; R rp{i} = Rp{i}",
                  f"  bond {previous} -> s{i}; bond s{i} -> rs{i}; bond s{i} -> p{i}; bond p{i} -> rp{i}"]
    lines += [f"  bond p{n} -> cap", "  output u = cap.e", "end", ""]
    return "\n".join(lines)


def grid(n: int) -> str:
    """An n x n resistive grid: node (i, j) a 0-junction, neighbours joined through a 1-junction with
    a resistor, a C to ground at each of the four corners, a voltage source into node (1, 1)
    through a resistor (n >= 2)."""
    lines = [f"model grid_{n}", "  param R = 1; param Rin = 0.5; param Cc = 0.1; param U = 1", "  Se src = U",
             "  1 feed; R rin = Rin; bond src -> feed; bond feed -> rin; bond feed -> n1_1"]
    for i in range(1, n + 1):
        for j in range(1, n + 1):
            lines.append(f"  0 n{i}_{j}")
            for di, dj, tag in ((0, 1, "h"), (1, 0, "v")):
                a, b = i + di, j + dj
                if a <= n and b <= n:
                    link = f"{tag}{i}_{j}"
                    lines.append(f"  1 {link}; R r{link} = R; bond n{i}_{j} -> {link}; bond {link} -> r{link}; "
                                 f"bond {link} -> n{a}_{b}")
    for i, j in ((1, 1), (1, n), (n, 1), (n, n)):
        lines.append(f"  C c{i}_{j} = Cc; bond n{i}_{j} -> c{i}_{j}")
    lines += [f"  output u = c{n}_{n}.e", "end", ""]
    return "\n".join(lines)
