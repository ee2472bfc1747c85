/* Batched racing-env step of hexsitl in C: the compiled twin of hexsitl/env/core.py.
 *
 * One call of HXE(step) advances every env of a batch: action mapping, the physics step (the
 * batch function generated from the CasADi model by hexsitl/cbuild/codegen.py, passed in as a function
 * pointer), gate passing, lap bookkeeping, reward, termination (out of bounds, non-finite),
 * truncation, terminal observation and auto-reset with start states drawn from the same
 * splitmix64 counter RNG and formulas as hexsitl/env/starts.py, then the observation.
 *
 * Every floating-point expression repeats the numpy reference's operation order (left to right,
 * sums of squares accumulated in index order) and this file is compiled with
 * -ffp-contract=off, so that with the same physics kernel the env state is bit-identical to
 * NumpyRaceCore. Only the Euler angles of the realistic observation differ, by at most a few
 * units in the last place: they use env_math.h's atan2/asin (within 2 ulp, vectorisable; the C
 * library's atan2 alone took longer than the physics), numpy its own SIMD versions (within 1
 * ulp). They do not feed back into the state.
 *
 * hexsitl/env/ccore.py prepends `#define HXE_PREFIX hexsitl_env_<hash>_` and builds this file
 * with env_math.h, env_fields.h and pool.c beside it (hexsitl.cbuild). The struct hxe_env is
 * declared from env_fields.h, the one description that hexsitl/env/cstruct.py also turns into its
 * ctypes mirror; HXE(fields) reports the compiled layout so that cstruct.py can check the two field by
 * field. Settings and constants of the Python side (crash reasons, RNG draw indices, the
 * divergence limit) travel through the struct; nothing here copies them. Threads come from
 * pool.c (passive waiting), the same pool as the simulator's batch loop. Only HXE(step),
 * HXE(reset), HXE(observe), HXE(euler), HXE(fields) and HXE(constants) are exported
 * (-fvisibility=hidden).
 * Layouts: states (N, nx), actions (N, nu), obs (N, 16), all row-major float64; parameters
 * packed per physics chunk (hexsitl.simulator.pack_params).
 */
#include <math.h>
#include <stddef.h>
#include <stdint.h>

#include "env_math.h"

#define HXE_EXPORT __attribute__((visibility("default")))
#define HXE_CAT2(a, b) a##b
#define HXE_CAT(a, b) HXE_CAT2(a, b)
#define HXE(s) HXE_CAT(HXE_PREFIX, s)
#define HX_NAME(s) HXE(s) /* the worker pool's symbols carry this library's prefix */
#include "pool.c"
#define HXE_OBS 16
#define HXE_BLOCK 128 /* envs per block of the step: a multiple of the physics chunk */

/* the generated batch with packed parameters: x (N, nx), u (N, nu), packed (ceil(N / chunk),
   np, chunk) -> x_out (N, nx), invalid (N,) (hexsitl/csrc/batch.c, HX_NAME(batch_packed)) */
typedef void (*hxe_physics_fn)(const double*, const double*, const double*, double*,
                               unsigned char*, long, int);

/* C type of each kind of env_fields.h */
#define HXE_TYPE_I64 int64_t
#define HXE_TYPE_U64 uint64_t
#define HXE_TYPE_F64 double
#define HXE_TYPE_CF64P const double*
#define HXE_TYPE_F64P double*
#define HXE_TYPE_I64P int64_t*
#define HXE_TYPE_U8P unsigned char*
#define HXE_TYPE_VOIDP void*

typedef struct {
#define HXE_FIELD(kind, name) HXE_TYPE_##kind name;
#define HXE_ARRAY(kind, name, count) HXE_TYPE_##kind name[count];
#include "env_fields.h"
#undef HXE_FIELD
#undef HXE_ARRAY
} hxe_env;

/* ---- observation (hexsitl/observation.py), nan/inf replaced by 0 ---------------------------- */

/* atan2 arguments of roll, pitch (asin argument) and yaw of a unit quaternion (w, x, y, z), as
   observation.quat_to_euler */
static inline void hxe_euler_args(const double* q, double a[5])
{
    const double qw = q[0], qx = q[1], qy = q[2], qz = q[3];
    double sp = 2.0 * (qw * qy - qz * qx);
    a[0] = 2.0 * (qw * qx + qy * qz);
    a[1] = 1.0 - 2.0 * (qx * qx + qy * qy);
    a[2] = sp < -1.0 ? -1.0 : (sp > 1.0 ? 1.0 : sp);
    a[3] = 2.0 * (qw * qz + qx * qy);
    a[4] = 1.0 - 2.0 * (qy * qy + qz * qz);
}

/* observation of env i into o (16), given its Euler angles (rad) */
static inline void hxe_observe_with(const hxe_env* e, long i, double roll, double pitch,
                                    double head, double* o)
{
    const double* x = e->states + i * e->nx;
    const double* w = x + (e->paper ? 9 : 10);
    const int64_t g = e->target[i];
    const double* gp = e->gate_pos + 3 * g;
    const double* nxt = e->gate_next + 4 * g;
    const double c = e->gate_cos[g], s = e->gate_sin[g];
    const double dx = x[0] - gp[0], dy = x[1] - gp[1];
    /* each value goes through hxe_finite_or_zero as it is stored (a separate pass reading the
       row back stalls on store forwarding) */
    o[0] = hxe_finite_or_zero(c * dx + s * dy);
    o[1] = hxe_finite_or_zero(-s * dx + c * dy);
    o[2] = hxe_finite_or_zero(x[2] - gp[2]);
    o[3] = hxe_finite_or_zero(c * x[3] + s * x[4]);
    o[4] = hxe_finite_or_zero(-s * x[3] + c * x[4]);
    o[5] = hxe_finite_or_zero(x[5]);
    o[6] = hxe_finite_or_zero(hxe_wrap_pi(roll));
    o[7] = hxe_finite_or_zero(hxe_wrap_pi(pitch));
    o[8] = hxe_finite_or_zero(hxe_wrap_pi(head - e->gate_yaw[g]));
    o[9] = hxe_finite_or_zero(w[0]);
    o[10] = hxe_finite_or_zero(w[1]);
    o[11] = hxe_finite_or_zero(w[2]);
    o[12] = nxt[0], o[13] = nxt[1], o[14] = nxt[2], o[15] = nxt[3]; /* finite: track data */
}

/* observation of env i into o (16) */
static void hxe_observe_env(const hxe_env* e, long i, double* o)
{
    const double* x = e->states + i * e->nx;
    if (e->paper) {
        hxe_observe_with(e, i, x[6], x[7], x[8], o);
    } else {
        double a[5];
        hxe_euler_args(x + 6, a);
        hxe_observe_with(e, i, hxe_atan2(a[0], a[1]), hxe_asin(a[2]), hxe_atan2(a[3], a[4]), o);
    }
}

/* observations of envs [i0, i1) (at most HXE_BLOCK) into out (N, 16); in realistic physics the
   Euler angles are computed for the whole block in one loop that vectorises across envs */
static void hxe_observe_block(const hxe_env* e, long i0, long i1, double* out)
{
    if (e->paper) {
        for (long i = i0; i < i1; ++i) hxe_observe_env(e, i, out + HXE_OBS * i);
        return;
    }
    double args[5][HXE_BLOCK] __attribute__((aligned(64)));
    double angles[3][HXE_BLOCK] __attribute__((aligned(64)));
    const long m = i1 - i0;
    for (long j = 0; j < m; ++j) {
        double a[5];
        hxe_euler_args(e->states + (i0 + j) * e->nx + 6, a);
        for (int k = 0; k < 5; ++k) args[k][j] = a[k];
    }
#pragma omp simd
    for (long j = 0; j < m; ++j) {
        angles[0][j] = hxe_atan2(args[0][j], args[1][j]);
        angles[1][j] = hxe_asin(args[2][j]);
        angles[2][j] = hxe_atan2(args[3][j], args[4][j]);
    }
    for (long j = 0; j < m; ++j)
        hxe_observe_with(e, i0 + j, angles[0][j], angles[1][j], angles[2][j], out + HXE_OBS * (i0 + j));
}

/* ---- episode start (hexsitl/env/starts.py) --------------------------------------------------- */
static void hxe_start_env(const hxe_env* e, long i)
{
    const int64_t G = e->n_gates;
    double pos[3] = {e->start_pos[0], e->start_pos[1], e->start_pos[2]};
    double yaw = e->start_yaw, vel[3] = {0, 0, 0}, att[3] = {0, 0, 0}, rates[3] = {0, 0, 0};
    int64_t target = 0;
    if (e->randomise) {
        const uint64_t env = (uint64_t)i, ep = (uint64_t)e->episode[i], seed = e->seed;
#define HXE_U(k) hxe_uniform(seed, env, ep, (uint64_t)(k))
#define HXE_SYM(k, width) ((2.0 * HXE_U(k) - 1.0) * (width))
        const int at_gate = HXE_U(e->draw_gate) < e->random_gate;
        int64_t k = (int64_t)(HXE_U(e->draw_gate_pick) * (double)G);
        if (k > G - 1) k = G - 1;
        if (at_gate) { /* start_offset before gate k, against its normal, aimed at it */
            for (int a = 0; a < 3; ++a)
                pos[a] = e->gate_pos[3 * k + a] - e->start_offset * e->gate_normal[3 * k + a];
            yaw = e->gate_yaw[k];
            target = k;
        }
        for (int a = 0; a < 3; ++a) {
            pos[a] = pos[a] + HXE_SYM(e->draw_pos + a, e->pos_w[a]);
            vel[a] = HXE_SYM(e->draw_vel + a, e->vel_w[a]);
            att[a] = HXE_SYM(e->draw_att + a, e->att_w[a]);
            rates[a] = HXE_SYM(e->draw_rates + a, e->rate_w[a]);
        }
#undef HXE_SYM
#undef HXE_U
    }
    double* x = e->states + i * e->nx;
    for (int64_t k = 0; k < e->nx; ++k) x[k] = 0.0;
    for (int a = 0; a < 3; ++a) x[a] = pos[a], x[3 + a] = vel[a];
    if (e->paper) {
        x[6] = att[0];
        x[7] = att[1];
        x[8] = yaw + att[2];
        for (int a = 0; a < 3; ++a) x[9 + a] = rates[a];
    } else {
        double q_yaw[4], q_tilt[4], q1[4], q[4];
        static const double level[4] = {1.0, 0.0, 0.0, 0.0};
        const double* base = e->hover_start ? e->hover_quat + 4 * i : level;
        hxe_euler_to_quat(0.0, 0.0, yaw + att[2], q_yaw);
        hxe_euler_to_quat(att[0], att[1], 0.0, q_tilt);
        hxe_quat_mul(q_yaw, q_tilt, q1);
        hxe_quat_mul(q1, base, q);
        const double n = sqrt(((q[0] * q[0] + q[1] * q[1]) + q[2] * q[2]) + q[3] * q[3]);
        for (int a = 0; a < 4; ++a) x[6 + a] = q[a] / n;
        for (int a = 0; a < 3; ++a) x[10 + a] = rates[a];
        for (int64_t k = 0; k < e->nu; ++k)
            x[13 + k] = e->hover_start ? e->hover_omega[i * e->nu + k] : 0.0;
    }
    e->target[i] = target;
    e->t[i] = e->gates[i] = e->lap_start[i] = e->laps[i] = 0;
    e->ep_return[i] = e->lap_time_sum[i] = 0.0;
    const double* g = e->gate_pos + 3 * target;
    e->d_prev[i] = hxe_norm3(x[0] - g[0], x[1] - g[1], x[2] - g[2]);
}

/* ---- after the physics step, for env i (all but its observation); returns whether it ended - */
static int hxe_finish_env(const hxe_env* e, long i)
{
    double* x = e->states + i * e->nx;
    const double* pp = e->prev_pos + 3 * i;
    const int64_t G = e->n_gates, tgt = e->target[i];
    const int64_t t = ++e->t[i];
    const double* g = e->gate_pos + 3 * tgt;
    const double* nrm = e->gate_normal + 3 * tgt;
    const double half = e->gate_half[tgt];
    const double r0 = x[0] - g[0], r1 = x[1] - g[1], r2 = x[2] - g[2];
    const double d = hxe_norm3(r0, r1, r2);
    const double* w = x + (e->paper ? 9 : 10);
    double reward = (e->d_prev[i] - d) - e->rate_penalty * hxe_norm3(w[0], w[1], w[2]);

    const double p0 = pp[0] - g[0], p1 = pp[1] - g[1], p2 = pp[2] - g[2];
    const double s_prev = (p0 * nrm[0] + p1 * nrm[1]) + p2 * nrm[2];
    const double s_new = (r0 * nrm[0] + r1 * nrm[1]) + r2 * nrm[2];
    const int passed = s_prev < 0.0 && s_new > 0.0 && fabs(r0) < half && fabs(r1) < half
                       && fabs(r2) < half;
    e->gates[i] += passed;
    if (passed && e->gates[i] % G == 0) {
        e->lap_time_sum[i] += (double)(t - e->lap_start[i]) * e->dt;
        e->laps[i] += 1;
        e->lap_start[i] = t;
    }
    const int finished = passed && !e->loop && tgt == G - 1;
    const int64_t target = (passed && !finished) ? (tgt + 1) % G : tgt;
    e->target[i] = target;

    /* diverged: non-finite, or any state entry beyond e->diverged (a tumbling explicit-Euler
     * body can spin up without bound and overflow float32 observations) */
    int finite = !e->invalid[i] && hxe_all_finite(x, e->nx);
    for (int64_t k = 0; finite && k < e->nx; ++k) finite = fabs(x[k]) < e->diverged;
    int oob = 0;
    for (int a = 0; a < 3; ++a) oob = oob || x[a] < e->lo[a] || x[a] > e->hi[a];
    const int crash = !finite || oob;
    if (crash || !isfinite(reward)) reward = e->crash_reward;
    const int terminated = crash || finished;
    const int truncated = t >= e->episode_steps && !terminated;
    e->ep_return[i] += reward;
    const double* gn = e->gate_pos + 3 * target;
    e->d_prev[i] = hxe_norm3(x[0] - gn[0], x[1] - gn[1], x[2] - gn[2]);

    e->reward[i] = reward;
    e->terminated[i] = (unsigned char)terminated;
    e->truncated[i] = (unsigned char)truncated;
    e->done[i] = (unsigned char)(terminated || truncated);
    if (terminated || truncated) {
        int64_t reason = truncated ? e->reason_timeout : e->reason_none;
        if (finished) reason = e->reason_finished;
        if (oob && finite) reason = e->reason_oob;
        if (!finite) reason = e->reason_nonfinite;
        hxe_observe_env(e, i, e->terminal_obs + HXE_OBS * i);
        const int64_t laps = e->laps[i];
        e->out_return[i] = e->ep_return[i];
        e->out_length[i] = t;
        e->out_gates[i] = e->gates[i];
        e->out_laps[i] = laps;
        e->out_lap_time[i] = laps > 0 ? e->lap_time_sum[i] / (double)laps : NAN;
        e->out_crash[i] = reason;
        e->episode[i] += 1;
        hxe_start_env(e, i);
    }
    return terminated || truncated;
}

/* ---- exported entry points -------------------------------------------------------------------- */

static void hxe_map_actions(const hxe_env* e, const double* actions, long i0, long i1)
{
    const long nu = (long)e->nu;
    for (long i = i0; i < i1; ++i) {
        for (long k = 0; k < nu; ++k) {
            double u = (actions[i * nu + k] + 1.0) / 2.0;
            u = u < 0.0 ? 0.0 : u;
            e->commands[i * nu + k] = u > 1.0 ? 1.0 : u;
        }
        for (int a = 0; a < 3; ++a) e->prev_pos[3 * i + a] = e->states[i * e->nx + a];
    }
}

/* envs [i0, i1) through the whole step, in blocks that stay in cache; returns how many ended */
static long hxe_step_range(const hxe_env* e, const double* actions, long i0, long i1)
{
    const long nx = (long)e->nx, nu = (long)e->nu, np = (long)e->n_params;
    const hxe_physics_fn physics = (hxe_physics_fn)e->physics;
    long ended = 0;
    for (long b0 = i0; b0 < i1; b0 += HXE_BLOCK) {
        const long b1 = b0 + HXE_BLOCK < i1 ? b0 + HXE_BLOCK : i1;
        hxe_map_actions(e, actions, b0, b1);
        physics(e->states + b0 * nx, e->commands + b0 * nu, e->params + b0 * np, /* b0 / chunk
                chunks of np * chunk values */
                e->states + b0 * nx, e->invalid + b0, b1 - b0, 1);
        for (long i = b0; i < b1; ++i) ended += hxe_finish_env(e, i);
        hxe_observe_block(e, b0, b1, e->obs);
    }
    return ended;
}

/* one step of a threaded call: the actions and the count of envs that ended */
typedef struct {
    const hxe_env* e;
    const double* actions;
    atomic_long ended;
} hxe_step_job;

/* block b (HXE_BLOCK envs) of a threaded step; run by the pool (pool.c) */
static void HXE(step_block)(const void* arg, long b)
{
    hxe_step_job* job = (hxe_step_job*)arg; /* the job lives on the caller's stack, writable */
    const long n = (long)job->e->n_envs, i0 = b * HXE_BLOCK;
    const long i1 = i0 + HXE_BLOCK < n ? i0 + HXE_BLOCK : n;
    const long ended = hxe_step_range(job->e, job->actions, i0, i1);
    if (ended) atomic_fetch_add(&job->ended, ended);
}

/* Advance every env by one control step with actions (N, nu) in [-1, 1]; returns how many
   envs ended (their flags in done, their results in out_* and terminal_obs). With threads > 1
   the blocks of envs are claimed by the caller and the pool's workers, each block going through
   the whole step (envs are independent, so the results do not depend on who ran a block). */
HXE_EXPORT long HXE(step)(const hxe_env* e, const double* actions)
{
    const long n = (long)e->n_envs;
    const long blocks = (n + HXE_BLOCK - 1) / HXE_BLOCK;
    const int threads = e->threads > 1 ? (int)e->threads : 1;
    if (threads > 1 && blocks > 1) {
        hxe_step_job job = {e, actions, 0};
        HXE(parallel)(HXE(step_block), &job, blocks, threads);
        return atomic_load(&job.ended);
    }
    return hxe_step_range(e, actions, 0, n);
}

/* Start every env's first episode (episode counters restart at 0) and write the observations. */
HXE_EXPORT void HXE(reset)(const hxe_env* e)
{
    for (long i = 0; i < (long)e->n_envs; ++i) {
        e->episode[i] = 0;
        hxe_start_env(e, i);
        hxe_observe_env(e, i, e->obs + HXE_OBS * i);
    }
}

/* Observations (N, 16) of the current states into out. */
HXE_EXPORT void HXE(observe)(const hxe_env* e, double* out)
{
    for (long i = 0; i < (long)e->n_envs; ++i) hxe_observe_env(e, i, out + HXE_OBS * i);
}

/* ZYX Euler angles out (n, 3) of quaternions q (n, 4) as the observation computes them (tests) */
HXE_EXPORT void HXE(euler)(const double* q, double* out, long n)
{
    for (long i = 0; i < n; ++i) {
        double a[5];
        hxe_euler_args(q + 4 * i, a);
        out[3 * i] = hxe_atan2(a[0], a[1]);
        out[3 * i + 1] = hxe_asin(a[2]);
        out[3 * i + 2] = hxe_atan2(a[3], a[4]);
    }
}

/* ---- layout for the ctypes mirror (hexsitl/env/cstruct.py) ------------------------------------ */

/* C type of an expression as the mirror names it; "?" for a type env_fields.h has no kind for */
#define HXE_CTYPE(v) _Generic((v), int64_t: "i64", uint64_t: "u64", double: "f64", \
    int32_t: "i32", uint32_t: "u32", float: "f32", const double*: "const double*", \
    double*: "double*", int64_t*: "int64_t*", unsigned char*: "unsigned char*", \
    void*: "void*", default: "?")

typedef struct {
    const char* name;
    const char* type; /* of one element */
    int64_t offset, size, count; /* bytes, bytes of the whole field, elements */
} hxe_field_info;

#define HXE_MEMBER(name) (((hxe_env*)0)->name)
static const hxe_field_info hxe_fields[] = {
#define HXE_FIELD(kind, name) \
    {#name, HXE_CTYPE(HXE_MEMBER(name)), offsetof(hxe_env, name), sizeof(HXE_MEMBER(name)), 1},
#define HXE_ARRAY(kind, name, count) {#name, HXE_CTYPE(HXE_MEMBER(name)[0]), \
    offsetof(hxe_env, name), sizeof(HXE_MEMBER(name)), sizeof(HXE_MEMBER(name)) / sizeof(HXE_MEMBER(name)[0])},
#include "env_fields.h"
#undef HXE_FIELD
#undef HXE_ARRAY
};

/* The compiled layout of hxe_env: *out = its fields in declaration order; returns their count. */
HXE_EXPORT long HXE(fields)(const hxe_field_info** out)
{
    *out = hxe_fields;
    return (long)(sizeof(hxe_fields) / sizeof(hxe_fields[0]));
}

/* Constants of this file: sizeof(hxe_env), HXE_BLOCK, HXE_OBS. */
HXE_EXPORT void HXE(constants)(int64_t* out)
{
    out[0] = (int64_t)sizeof(hxe_env);
    out[1] = HXE_BLOCK;
    out[2] = HXE_OBS;
}
