/* hexsitl racing observation (16 floats) from a vehicle state and the target/next gates.
 * Dependency-free C99 (math.h only). Same definition as hexsitl.observation.gate_observation:
 *   0-2  drone position minus target gate, rotated by -gate_yaw about z (z a plain difference), m
 *   3-5  world (NED) velocity rotated the same way, m/s
 *   6-8  roll, pitch, yaw - gate_yaw wrapped to (-pi, pi], rad
 *   9-11 body rates p, q, r, rad/s
 *   12-14 next gate minus target gate, rotated the same way, m (zeros when has_next == 0)
 *   15   next gate yaw minus target gate yaw, wrapped, rad (zero when has_next == 0)
 */
#ifndef HEXSITL_OBSERVATION_H
#define HEXSITL_OBSERVATION_H
#include <math.h>

static double hexsitl_wrap_pi(double a) {
    const double two_pi = 6.283185307179586;
    const double pi = 3.141592653589793;
    return pi - fmod(fmod(pi - a, two_pi) + two_pi, two_pi);
}

/* Euler angles (roll, pitch, yaw) of a unit quaternion q = (w, x, y, z), body to world. */
static void hexsitl_quat_to_euler(const double q[4], double euler[3]) {
    double w = q[0], x = q[1], y = q[2], z = q[3];
    double s = 2.0 * (w * y - z * x);
    s = s > 1.0 ? 1.0 : (s < -1.0 ? -1.0 : s);
    euler[0] = atan2(2.0 * (w * x + y * z), 1.0 - 2.0 * (x * x + y * y));
    euler[1] = asin(s);
    euler[2] = atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z));
}

/* pos, vel (NED, m and m/s), euler (rad), rates (rad/s); gates: position (3) and yaw (rad). */
static void hexsitl_observation(const double pos[3], const double vel[3], const double euler[3],
                                const double rates[3], const double gate_pos[3], double gate_yaw,
                                const double next_pos[3], double next_yaw, int has_next,
                                float obs[16]) {
    double c = cos(gate_yaw), s = sin(gate_yaw);
    double dx = pos[0] - gate_pos[0], dy = pos[1] - gate_pos[1];
    obs[0] = (float)(c * dx + s * dy);
    obs[1] = (float)(-s * dx + c * dy);
    obs[2] = (float)(pos[2] - gate_pos[2]);
    obs[3] = (float)(c * vel[0] + s * vel[1]);
    obs[4] = (float)(-s * vel[0] + c * vel[1]);
    obs[5] = (float)vel[2];
    obs[6] = (float)hexsitl_wrap_pi(euler[0]);
    obs[7] = (float)hexsitl_wrap_pi(euler[1]);
    obs[8] = (float)hexsitl_wrap_pi(euler[2] - gate_yaw);
    obs[9] = (float)rates[0];
    obs[10] = (float)rates[1];
    obs[11] = (float)rates[2];
    if (has_next) {
        double nx = next_pos[0] - gate_pos[0], ny = next_pos[1] - gate_pos[1];
        obs[12] = (float)(c * nx + s * ny);
        obs[13] = (float)(-s * nx + c * ny);
        obs[14] = (float)(next_pos[2] - gate_pos[2]);
        obs[15] = (float)hexsitl_wrap_pi(next_yaw - gate_yaw);
    } else {
        obs[12] = obs[13] = obs[14] = obs[15] = 0.0f;
    }
}
#endif
