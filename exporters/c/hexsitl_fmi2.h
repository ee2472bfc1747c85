/* hexsitl FMI 2.0 wrapper, shared part: instance, state machine checks, logging, model evaluation.
 *
 * Written for hexsitl (not generated): hexsitl_fmi2.c (common functions, values, FMU state) and
 * hexsitl_fmi2_steps.c (Co-Simulation and Model Exchange) include it. Two generated files go
 * with them:
 *   hexsitl_model.h        model tables (sizes, value-reference blocks, start values, GUID)
 *   <prefix>dynamics.c/.h  CasADi C of step(x,u,p,w), deriv(x,u,p,w) and outputs(x)
 * Build: cc -shared -fPIC -O2 -fvisibility=hidden -I<FMI 2.0 headers> -I. *.c -lm
 *
 * Value references are indices into blocks (see hexsitl_model.h): states, derived outputs,
 * commands u, wind, parameters, state derivatives. Every entry point checks the instance, the
 * FMI state machine and every value it is given; a rejected call changes nothing, logs one
 * message and returns fmi2Error (or fmi2Discard for out-of-range commands). Only the fmi2*
 * functions are exported; everything else is static or carries the model's unique prefix.
 */
#ifndef HEXSITL_FMI2_H
#define HEXSITL_FMI2_H
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <string.h>

#include "fmi2Functions.h"
#include "hexsitl_model.h"

#define HX_CAT2(a, b) a##b
#define HX_CAT(a, b) HX_CAT2(a, b)
#define HX_FN(name) HX_CAT(HX_PREFIX, name)
#define HX_MAX(a, b) ((a) > (b) ? (a) : (b))
#if defined(__GNUC__)
#define HX_HELPER static __attribute__((unused)) /* shared helpers: each file uses some */
#else
#define HX_HELPER static
#endif
#define HX_SZ_ARG HX_MAX(HX_MAX(HX_FN(step_SZ_ARG), HX_FN(deriv_SZ_ARG)), HX_MAX(HX_FN(outputs_SZ_ARG), 4))
#define HX_SZ_RES HX_MAX(HX_MAX(HX_FN(step_SZ_RES), HX_FN(deriv_SZ_RES)), HX_MAX(HX_FN(outputs_SZ_RES), 1))
#define HX_SZ_IW HX_MAX(HX_MAX(HX_FN(step_SZ_IW), HX_FN(deriv_SZ_IW)), HX_MAX(HX_FN(outputs_SZ_IW), 1))
#define HX_SZ_W HX_MAX(HX_MAX(HX_FN(step_SZ_W), HX_FN(deriv_SZ_W)), HX_MAX(HX_FN(outputs_SZ_W), 1))

#define HX_MAGIC 0x48585349u       /* "HXSI": a live instance */
#define HX_STATE_MAGIC 0x48585354u /* "HXST": a saved FMU state */

enum { S_INSTANTIATED = 1, S_INIT = 2, S_STEP = 4, S_EVENT = 8, S_CONT = 16, S_TERMINATED = 32, S_ERROR = 64 };
#define S_ANY (S_INSTANTIATED | S_INIT | S_STEP | S_EVENT | S_CONT | S_TERMINATED | S_ERROR)
#define S_RUNNING (S_STEP | S_EVENT | S_CONT)

/* Everything fmi2GetFMUstate saves: plain values, so a state serialises with memcpy. */
typedef struct {
    unsigned magic;
    int state;
    int inertia_dirty;
    int stop_defined;
    long long steps;             /* Co-Simulation steps of HX_DT since start_time */
    double time, start_time, stop_time;
    double x[HX_NX];             /* model state */
    double u[HX_NU];             /* motor commands in [0, 1] */
    double w[3];                 /* wind NED (m/s), zero without wind inputs */
    double p[HX_NP];             /* parameter vector of models/dynamics.py ParamLayout */
} Values;

typedef struct {
    unsigned magic;
    fmi2Type type;
    char name[128];
    fmi2CallbackFunctions cb;
    int logging_on;
    Values v;
    const double *arg[HX_SZ_ARG];
    double *res[HX_SZ_RES];
    long long iw[HX_SZ_IW];
    double work[HX_SZ_W];
    double tmp[HX_NX > HX_NOUT ? HX_NX : HX_NOUT];
} Instance;

HX_HELPER const char *state_name(int s) {
    switch (s) {
    case S_INSTANTIATED: return "instantiated";
    case S_INIT: return "initialization mode";
    case S_STEP: return "step mode";
    case S_EVENT: return "event mode";
    case S_CONT: return "continuous-time mode";
    case S_TERMINATED: return "terminated";
    default: return "error";
    }
}

HX_HELPER void hx_log(Instance *c, fmi2Status status, const char *fmt, ...) {
    char buf[512];
    const char *category = status == fmi2Error ? "logStatusError"
                         : status == fmi2Discard ? "logStatusDiscard"
                         : status == fmi2Warning ? "logStatusWarning" : "logInfo";
    va_list ap;
    size_t i;
    if (c == NULL || c->cb.logger == NULL) return;
    if (status == fmi2OK && !c->logging_on) return;
    va_start(ap, fmt);
    vsnprintf(buf, sizeof buf, fmt, ap);
    va_end(ap);
    for (i = 0; buf[i]; i++) if (buf[i] == '%') buf[i] = ' '; /* hosts may printf the message */
    c->cb.logger(c->cb.componentEnvironment, c->name, status, category, buf);
}

/* The instance behind c if it is live and the call is allowed in its state, else NULL. */
HX_HELPER Instance *checked(fmi2Component comp, const char *fn, int allowed) {
    Instance *c = (Instance *)comp;
    if (c == NULL || c->magic != HX_MAGIC) return NULL;
    if (!(c->v.state & allowed)) {
        hx_log(c, fmi2Error, "%s: not allowed in %s", fn, state_name(c->v.state));
        return NULL;
    }
    return c;
}

HX_HELPER Instance *checked_type(fmi2Component comp, const char *fn, int allowed, fmi2Type type) {
    Instance *c = checked(comp, fn, allowed);
    if (c != NULL && c->type != type) {
        hx_log(c, fmi2Error, "%s: only for %s instances", fn, type == fmi2CoSimulation ? "Co-Simulation" : "Model Exchange");
        return NULL;
    }
    return c;
}

HX_HELPER int all_finite(const double *a, size_t n) {
    size_t i;
    for (i = 0; i < n; i++) if (!isfinite(a[i])) return 0;
    return 1;
}

/* ---- model evaluation ------------------------------------------------------------------ */
HX_HELPER int eval_step(Instance *c, const double *x, double *x_next) {
    c->arg[0] = x; c->arg[1] = c->v.u; c->arg[2] = c->v.p; c->arg[3] = c->v.w;
    c->res[0] = x_next;
    return HX_FN(step)(c->arg, c->res, c->iw, c->work, 0) == 0 && all_finite(x_next, HX_NX);
}

HX_HELPER int eval_deriv(Instance *c, double *xdot) {
    c->arg[0] = c->v.x; c->arg[1] = c->v.u; c->arg[2] = c->v.p; c->arg[3] = c->v.w;
    c->res[0] = xdot;
    return HX_FN(deriv)(c->arg, c->res, c->iw, c->work, 0) == 0 && all_finite(xdot, HX_NX);
}

HX_HELPER void eval_outputs(Instance *c, double *y) {
    c->arg[0] = c->v.x;
    c->res[0] = y;
    HX_FN(outputs)(c->arg, c->res, c->iw, c->work, 0);
}

/* Recompute the inverse inertia after inertia parameters changed; 0 if not positive definite. */
HX_HELPER int update_inertia(Instance *c) {
    const double *I = c->v.p + HX_P_INERTIA;
    double *inv = c->v.p + HX_P_INERTIA_INV, det;
    double m0 = I[0], m1 = I[0] * I[4] - I[1] * I[3];
    if (!c->v.inertia_dirty) return 1;
    det = I[0] * (I[4] * I[8] - I[5] * I[7]) - I[1] * (I[3] * I[8] - I[5] * I[6]) + I[2] * (I[3] * I[7] - I[4] * I[6]);
    if (!(m0 > 0 && m1 > 0 && det > 0)) return 0; /* Sylvester's criterion (symmetric tensor) */
    inv[0] = (I[4] * I[8] - I[5] * I[7]) / det; inv[1] = (I[2] * I[7] - I[1] * I[8]) / det;
    inv[2] = (I[1] * I[5] - I[2] * I[4]) / det; inv[3] = (I[5] * I[6] - I[3] * I[8]) / det;
    inv[4] = (I[0] * I[8] - I[2] * I[6]) / det; inv[5] = (I[2] * I[3] - I[0] * I[5]) / det;
    inv[6] = (I[3] * I[7] - I[4] * I[6]) / det; inv[7] = (I[1] * I[6] - I[0] * I[7]) / det;
    inv[8] = (I[0] * I[4] - I[1] * I[3]) / det;
    c->v.inertia_dirty = 0;
    return 1;
}

/* Physical checks before leaving initialisation; normalises a realistic quaternion. */
HX_HELPER fmi2Status check_model(Instance *c, const char *fn) {
    if (!(c->v.p[HX_P_MASS] > 0)) { hx_log(c, fmi2Error, "%s: mass must be positive, got %g", fn, c->v.p[HX_P_MASS]); return fmi2Error; }
    if (!update_inertia(c)) { hx_log(c, fmi2Error, "%s: inertia tensor (Ixx..Iyz) is not positive definite", fn); return fmi2Error; }
#if HX_REALISTIC
    if (!(c->v.p[HX_P_OMEGA_MAX] > 0)) { hx_log(c, fmi2Error, "%s: omega_max must be positive, got %g", fn, c->v.p[HX_P_OMEGA_MAX]); return fmi2Error; }
    if (!(c->v.p[HX_P_TAU] > 0)) { hx_log(c, fmi2Error, "%s: tau must be positive, got %g", fn, c->v.p[HX_P_TAU]); return fmi2Error; }
    {
        double *q = c->v.x + HX_Q0, n = sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3]);
        int k;
        if (!(n > 1e-9)) { hx_log(c, fmi2Error, "%s: start quaternion (qw, qx, qy, qz) is zero", fn); return fmi2Error; }
        if (fabs(n - 1.0) > 1e-12) {
            for (k = 0; k < 4; k++) q[k] /= n;
            hx_log(c, fmi2OK, "%s: start quaternion normalised (norm was %g)", fn, n);
        }
    }
#endif
    return fmi2OK;
}

/* vr in [first, first + count): one unsigned comparison (a vr below first wraps around) */
#define IN_BLOCK(vr, first, count) ((unsigned)(vr) - (unsigned)(first) < (unsigned)(count))

#endif
