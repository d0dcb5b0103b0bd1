/* The mass-spring-damper chain of benchmarks/families.py chain(n), written by hand: the baseline
 * the generated <model>_rhs is timed against (benchmarks/rhs_speed.py).
 *
 * Same state order and parameters as the generated code: x[2i] is the momentum p of mass i+1,
 * x[2i+1] the displacement q of spring i+1; p = {m, k, d, F}.  Cell i (1-based) has the velocity
 * v_i = p_i/m and the spring force e_i = k q_i; the force F pushes the first mass, a wall holds
 * the last spring (v_{n+1} = 0):
 *     dp_i/dt = e_{i-1} - d v_i - e_i   (e_0 = F),      dq_i/dt = v_i - v_{i+1}.
 */

void chain_rhs_by_hand(int n, const double *x, const double *p, double *out);

void chain_rhs_by_hand(int n, const double *x, const double *p, double *out)
{
    const double m = p[0], k = p[1], d = p[2], F = p[3];
    double e_before = F;
    double v = x[0] / m;
    for (int i = 0; i < n; ++i) {
        const double e = k * x[2 * i + 1];
        const double v_next = i + 1 < n ? x[2 * i + 2] / m : 0.0;
        out[2 * i] = e_before - d * v - e;
        out[2 * i + 1] = v - v_next;
        e_before = e;
        v = v_next;
    }
}
