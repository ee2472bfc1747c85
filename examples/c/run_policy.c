/* Fly-loop sketch for a microcontroller: observation builder + exported policy header.
 * Build: hexsitl export onnx RUN --format c-header --out hexsitl_policy.h
 *        gcc -O2 -I. examples/c/run_policy.c -lm -o run_policy
 * Reads 13 doubles per line on stdin (x y z vx vy vz roll pitch yaw p q r) plus the target gate
 * (gx gy gz gyaw) and next gate (nx ny nz nyaw) and prints the motor commands. */
#include <stdio.h>
#include "hexsitl_policy.h"

int main(void) {
    double s[12], g[4], n[4];
    while (1) {
        for (int i = 0; i < 12; ++i) if (scanf("%lf", &s[i]) != 1) return 0;
        for (int i = 0; i < 4; ++i) if (scanf("%lf", &g[i]) != 1) return 0;
        for (int i = 0; i < 4; ++i) if (scanf("%lf", &n[i]) != 1) return 0;
        float obs[16], u[HEXSITL_N_ACT];
        hexsitl_observation(s, s + 3, s + 6, s + 9, g, g[3], n, n[3], 1, obs);
        hexsitl_policy(obs, u);
        for (int i = 0; i < HEXSITL_N_ACT; ++i) printf("%.9g%c", u[i], i + 1 < HEXSITL_N_ACT ? ' ' : '\n');
    }
}
