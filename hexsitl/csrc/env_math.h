/* Scalar maths of the hexsitl env core (included by env_core.c): the counter RNG of
 * hexsitl/env/rng.py, and the small maths of the numpy reference in its operation order (sums
 * of squares in index order, left-to-right products; compiled with -ffp-contract=off), plus a
 * vectorisable atan2/asin for the observation's Euler angles.
 */
#ifndef HEXSITL_ENV_MATH_H
#define HEXSITL_ENV_MATH_H
#include <math.h>
#include <stdint.h>
#include <string.h>

/* ---- counter-based RNG (hexsitl/env/rng.py) ------------------------------------------------ */
static inline uint64_t hxe_splitmix64(uint64_t z)
{
    z += 0x9E3779B97F4A7C15ULL;
    z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ULL;
    z = (z ^ (z >> 27)) * 0x94D049BB133111EBULL;
    return z ^ (z >> 31);
}

static inline double hxe_uniform(uint64_t seed, uint64_t env, uint64_t episode, uint64_t draw)
{
    uint64_t key = hxe_splitmix64(seed);
    key = hxe_splitmix64(key ^ env);
    key = hxe_splitmix64(key ^ episode);
    key = hxe_splitmix64(key ^ draw);
    return (double)(key >> 11) * (1.0 / 9007199254740992.0);
}

/* ---- small maths in the numpy reference's operation order ---------------------------------- */
static inline double hxe_norm3(double a, double b, double c) { return sqrt((a * a + b * b) + c * c); }

/* numpy: pi - mod(pi - a, 2 pi), with numpy's mod (result takes the divisor's sign, +0 for 0);
   fmod(v, 2 pi) is v itself for |v| < 2 pi, the common case, so it is skipped there */
static inline double hxe_wrap_pi(double a)
{
    const double pi = 3.141592653589793, two_pi = 6.283185307179586;
    const double v = pi - a;
    double m = fabs(v) < two_pi ? v : fmod(v, two_pi);
    if (m != 0.0) {
        if (m < 0.0) m += two_pi;
    } else {
        m = 0.0;
    }
    return pi - m;
}

/* atan(t) for t in [0, 1]: around the nearest centre c = k/8, atan(t) = atan(c) + atan(u) with
   u = (t - c) / (1 + t c), |u| <= 1/16, and atan(u) by its Taylor series to u^15 (truncation
   below 1e-20 relative). atan(k/8) are the correctly rounded values. */
static const double hxe_atan_centre[9] = {
    0.0, 0.12435499454676144, 0.24497866312686414, 0.35877067027057225, 0.4636476090008061,
    0.5585993153435624, 0.6435011087932844, 0.7188299996216245, 0.7853981633974483};

static inline double hxe_atan01(double t)
{
    double kd = t * 8.0 + 0.5;
    kd = kd >= 0.0 ? kd : 0.0; /* NaN -> 0: never an index outside the table */
    kd = kd <= 8.0 ? kd : 8.0;
    const int k = (int)kd;
    const double c = 0.125 * floor(kd); /* = k / 8 (0.125 * k stops GCC 12 vectorising) */
    const double u = (t - c) / (1.0 + t * c);
    const double z = u * u;
    const double p = -1.0 / 3 + z * (1.0 / 5 + z * (-1.0 / 7 + z * (1.0 / 9 + z * (-1.0 / 11
                     + z * (1.0 / 13 + z * (-1.0 / 15))))));
    return hxe_atan_centre[k] + (u + u * z * p);
}

/* atan2 within 2 ulp (checked against mpmath), several times faster than the C library's
   (which dominated the step) and branch-free so that loops over envs vectorise. Zeros,
   infinities and NaN follow C's atan2. numpy's own arctan2 (SIMD) differs from both in the last
   bit for some inputs. */
static inline double hxe_atan2(double y, double x)
{
    const double pio2_hi = 1.5707963267948966, pio2_lo = 6.123233995736766e-17;
    const double pi_hi = 3.141592653589793, pi_lo = 1.2246467991473532e-16;
    const double ax = fabs(x), ay = fabs(y);
    const int swap = ay > ax;
    const double num = swap ? ax : ay, den = swap ? ay : ax;
    double t = num / den;
    t = num == den ? 1.0 : t; /* inf / inf */
    t = den == 0.0 ? 0.0 : t; /* 0 / 0 */
    /* atan2(|y|, x) = a, pi - a, pi/2 - a or pi/2 + a with a = atan(t), the constant in two parts */
    const int neg = copysign(1.0, x) < 0.0; /* signbit(x), which does not vectorise */
    const double a = hxe_atan01(t);
    const double hi = swap ? pio2_hi : (neg ? pi_hi : 0.0), lo = swap ? pio2_lo : (neg ? pi_lo : 0.0);
    const double r = copysign((hi + (swap != neg ? -a : a)) + lo, y);
    return (x == x && y == y) ? r : x + y;
}

/* asin(s) for s in [-1, 1] as atan2(s, sqrt((1 - s)(1 + s))) */
static inline double hxe_asin(double s) { return hxe_atan2(s, sqrt((1.0 - s) * (1.0 + s))); }

static inline double hxe_finite_or_zero(double v) { return isfinite(v) ? v : 0.0; }

/* whether all n values are finite (exponent bits not all ones), as one vectorisable OR */
static inline int hxe_all_finite(const double* v, int64_t n)
{
    const uint64_t exponent = 0x7FF0000000000000ULL;
    uint64_t bad = 0;
    for (int64_t k = 0; k < n; ++k) {
        uint64_t bits;
        memcpy(&bits, v + k, sizeof bits);
        bad |= (uint64_t)((bits & exponent) == exponent);
    }
    return bad == 0;
}

/* ZYX Euler angles -> quaternion (w, x, y, z), as starts.euler_to_quat */
static inline void hxe_euler_to_quat(double roll, double pitch, double yaw, double q[4])
{
    const double cr = cos(roll / 2.0), sr = sin(roll / 2.0);
    const double cp = cos(pitch / 2.0), sp = sin(pitch / 2.0);
    const double cy = cos(yaw / 2.0), sy = sin(yaw / 2.0);
    q[0] = cr * cp * cy + sr * sp * sy;
    q[1] = sr * cp * cy - cr * sp * sy;
    q[2] = cr * sp * cy + sr * cp * sy;
    q[3] = cr * cp * sy - sr * sp * cy;
}

/* Hamilton product o = a b, as starts.quat_mul */
static inline void hxe_quat_mul(const double a[4], const double b[4], double o[4])
{
    o[0] = a[0] * b[0] - a[1] * b[1] - a[2] * b[2] - a[3] * b[3];
    o[1] = a[0] * b[1] + a[1] * b[0] + a[2] * b[3] - a[3] * b[2];
    o[2] = a[0] * b[2] - a[1] * b[3] + a[2] * b[0] + a[3] * b[1];
    o[3] = a[0] * b[3] + a[1] * b[2] - a[2] * b[1] + a[3] * b[0];
}

#endif
