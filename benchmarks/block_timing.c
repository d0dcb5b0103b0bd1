/* Times the rhs of two generated models of one ladder against each other: the algebraic loop torn
 * into a numeric block (banded LU) and solved symbolically.
 *
 * Built by benchmarks/loops.py with the two models named by macros:
 *     cc -std=c99 -O2 -DTORN_HEADER='"ladder_3_torn.h"' -DTORN_RHS=ladder_3_torn_rhs
 *        -DTORN_DEFAULTS=ladder_3_torn_default_parameters -DSYMBOLIC_HEADER=... -DSYMBOLIC_RHS=...
 *        -DSYMBOLIC_DEFAULTS=... -DN_PARAMETERS=... block_timing.c ladder_3_torn.c ladder_3_symbolic.c -lm
 * Each model is its own translation unit, so no call is inlined into the timing loop.
 *
 *     block_timing check                 prints both derivatives at q = 0.3 ("torn symbolic")
 *     block_timing time SECONDS REPEATS  prints REPEATS lines "torn_ns symbolic_ns", the two loops
 *                                        alternating so that a change of machine load hits both.
 */
#define _POSIX_C_SOURCE 199309L
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include TORN_HEADER
#include SYMBOLIC_HEADER

static double x[1], p_torn[N_PARAMETERS], p_symbolic[N_PARAMETERS], modes[1], out_torn[1], out_symbolic[1];
static volatile double sink;

static double now(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

static void call_torn(void) { (void)TORN_RHS(0.0, x, modes, p_torn, modes, out_torn); }  /* no inputs: u unread */
static void call_symbolic(void) { (void)SYMBOLIC_RHS(0.0, x, modes, p_symbolic, modes, out_symbolic); }

static double per_call(void (*fn)(void), long calls)
{
    double start = now();
    for (long i = 0; i < calls; ++i) {
        x[0] = 0.3 + 1e-9 * (double)(i & 7);  /* a state that changes, so no call is a repeat */
        fn();
    }
    double seconds = (now() - start) / (double)calls;
    sink = out_torn[0] + out_symbolic[0];
    return seconds;
}

static long calls_for(void (*fn)(void), double budget)
{
    long calls = 1;
    while (per_call(fn, calls) * (double)calls < budget / 10.0 && calls < (1L << 40))
        calls *= 2;
    return (long)((double)calls * budget / (per_call(fn, calls) * (double)calls)) + 1;
}

int main(int argc, char **argv)
{
    TORN_DEFAULTS(p_torn);
    SYMBOLIC_DEFAULTS(p_symbolic);
    x[0] = 0.3;
    if (argc >= 2 && strcmp(argv[1], "check") == 0) {
        call_torn();
        call_symbolic();
        printf("%.17g %.17g\n", out_torn[0], out_symbolic[0]);
        return 0;
    }
    if (argc >= 4 && strcmp(argv[1], "time") == 0) {
        double budget = atof(argv[2]);
        int repeats = atoi(argv[3]);
        long torn_calls = calls_for(call_torn, budget), symbolic_calls = calls_for(call_symbolic, budget);
        for (int r = 0; r < repeats; ++r) {
            double torn = per_call(call_torn, torn_calls);
            double symbolic = per_call(call_symbolic, symbolic_calls);
            printf("%.6g %.6g\n", 1e9 * torn, 1e9 * symbolic);
        }
        return 0;
    }
    fprintf(stderr, "usage: %s check | time SECONDS REPEATS\n", argv[0]);
    return 2;
}
