/* Times a generated <model>_rhs against the hand-written chain_rhs_by_hand (chain_by_hand.c).
 *
 * Built by benchmarks/rhs_speed.py with the model named by macros:
 *     cc -std=c99 -O2 -DBENCH_HEADER='"chain_10.h"' -DBENCH_RHS=chain_10_rhs
 *        -DBENCH_DEFAULTS=chain_10_default_parameters -DBENCH_N_STATES=CHAIN_10_N_STATES
 *        -DBENCH_N_PARAMETERS=CHAIN_10_N_PARAMETERS rhs_timing.c chain_by_hand.c chain_10.c -lm
 * The three files are separate translation units (no LTO), so neither function can be inlined
 * into the timing loop or hoisted out of it: each call is a real call, as from an integrator.
 *
 * The state x is read from stdin (BENCH_N_STATES numbers).  Then
 *     rhs_timing check                 prints both right-hand sides at x, one "generated hand" pair a line;
 *     rhs_timing time SECONDS REPEATS  prints REPEATS lines "generated_ns hand_ns": nanoseconds per
 *                                      call, each the mean of a loop of about SECONDS, the two loops
 *                                      alternating so that a change of machine load hits both.
 */
#define _POSIX_C_SOURCE 199309L
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include BENCH_HEADER

void chain_rhs_by_hand(int n, const double *x, const double *p, double *out);

enum { N = BENCH_N_STATES, CELLS = BENCH_N_STATES / 2 };

static double x[N], p[BENCH_N_PARAMETERS], modes[1], out_generated[N], out_hand[N];
static volatile double sink;

static double now(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

static void call_generated(void) { BENCH_RHS(0.0, x, modes, p, modes, out_generated); }  /* no inputs: u unread */
static void call_hand(void) { chain_rhs_by_hand(CELLS, x, p, out_hand); }

/* Seconds per call of fn over `calls` calls. */
static double per_call(void (*fn)(void), long calls)
{
    double start = now();
    for (long i = 0; i < calls; ++i)
        fn();
    double seconds = (now() - start) / (double)calls;
    sink = out_generated[0] + out_hand[0];
    return seconds;
}

/* How many calls of fn fill about `budget` seconds (at least one). */
static long calls_for(void (*fn)(void), double budget)
{
    long calls = 1;
    while (calls < (1L << 40)) {
        double start = now();
        for (long i = 0; i < calls; ++i)
            fn();
        double elapsed = now() - start;
        if (elapsed >= 0.01 || elapsed * 100.0 >= budget)
            return elapsed > 0 ? (long)(budget / (elapsed / (double)calls)) + 1 : calls;
        calls *= 4;
    }
    return calls;
}

int main(int argc, char **argv)
{
    if (argc < 2) {
        fprintf(stderr, "usage: rhs_timing check | rhs_timing time SECONDS REPEATS  (state on stdin)\n");
        return 2;
    }
    for (int i = 0; i < N; ++i) {
        if (scanf("%lf", &x[i]) != 1) {
            fprintf(stderr, "rhs_timing: expected %d state values on stdin\n", N);
            return 2;
        }
    }
    BENCH_DEFAULTS(p);
    if (strcmp(argv[1], "check") == 0) {
        call_generated();
        call_hand();
        for (int i = 0; i < N; ++i)
            printf("%.17g %.17g\n", out_generated[i], out_hand[i]);
        return 0;
    }
    if (strcmp(argv[1], "time") == 0 && argc == 4) {
        double budget = atof(argv[2]);
        int repeats = atoi(argv[3]);
        long generated_calls = calls_for(call_generated, budget);
        long hand_calls = calls_for(call_hand, budget);
        for (int r = 0; r < repeats; ++r) {
            double generated = per_call(call_generated, generated_calls);
            double hand = per_call(call_hand, hand_calls);
            printf("%.6g %.6g\n", 1e9 * generated, 1e9 * hand);
        }
        return 0;
    }
    fprintf(stderr, "rhs_timing: unknown command '%s'\n", argv[1]);
    return 2;
}
