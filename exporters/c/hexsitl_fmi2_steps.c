/* hexsitl FMI 2.0 wrapper: Co-Simulation (fixed internal step) and Model Exchange functions. */
#include "hexsitl_fmi2.h"

/* ---- Co-Simulation -------------------------------------------------------------------------- */
fmi2Status fmi2SetRealInputDerivatives(fmi2Component comp, const fmi2ValueReference vr[], size_t nvr,
                                       const fmi2Integer order[], const fmi2Real value[]) {
    Instance *c = checked(comp, "fmi2SetRealInputDerivatives", S_ANY);
    (void)vr; (void)nvr; (void)order; (void)value;
    if (c != NULL) hx_log(c, fmi2Error, "fmi2SetRealInputDerivatives: inputs are held constant over a step (canInterpolateInputs=false)");
    return fmi2Error;
}

fmi2Status fmi2GetRealOutputDerivatives(fmi2Component comp, const fmi2ValueReference vr[], size_t nvr,
                                        const fmi2Integer order[], fmi2Real value[]) {
    Instance *c = checked(comp, "fmi2GetRealOutputDerivatives", S_ANY);
    (void)vr; (void)nvr; (void)order; (void)value;
    if (c != NULL) hx_log(c, fmi2Error, "fmi2GetRealOutputDerivatives: not provided (maxOutputDerivativeOrder=0)");
    return fmi2Error;
}

fmi2Status fmi2DoStep(fmi2Component comp, fmi2Real t, fmi2Real h, fmi2Boolean no_set_prior) {
    Instance *c = checked_type(comp, "fmi2DoStep", S_STEP, fmi2CoSimulation);
    double k_real, tol;
    long long k, i;
    (void)no_set_prior;
    if (c == NULL) return fmi2Error;
    if (!isfinite(t) || !isfinite(h) || !(h > 0)) { hx_log(c, fmi2Error, "fmi2DoStep: invalid time %g or step %g", t, h); return fmi2Error; }
    tol = 1e-6 * HX_DT;
    if (fabs(t - c->v.time) > tol) {
        hx_log(c, fmi2Error, "fmi2DoStep: communication point %.17g differs from the FMU time %.17g", t, c->v.time);
        return fmi2Error;
    }
    k_real = floor(h / HX_DT + 0.5);
    k = (long long)k_real;
    if (k < 1 || fabs(k_real * HX_DT - h) > tol) {
        hx_log(c, fmi2Error, "fmi2DoStep: step %.17g s is not a multiple of the internal step %g s", h, (double)HX_DT);
        return fmi2Error;
    }
    if (c->v.stop_defined && t + h > c->v.stop_time + tol) {
        hx_log(c, fmi2Error, "fmi2DoStep: step to %g s passes the stop time %g s", t + h, c->v.stop_time);
        return fmi2Error;
    }
    for (i = 0; i < k; i++) {
        if (!eval_step(c, c->v.x, c->tmp)) {
            hx_log(c, fmi2Error, "fmi2DoStep: state became non-finite at t=%g s; state kept at the last finite value", c->v.time);
            c->v.state = S_ERROR;
            return fmi2Error;
        }
        memcpy(c->v.x, c->tmp, sizeof c->v.x);
        c->v.steps += 1;
        c->v.time = c->v.start_time + (double)c->v.steps * HX_DT;
    }
    return fmi2OK;
}

fmi2Status fmi2CancelStep(fmi2Component comp) {
    Instance *c = checked(comp, "fmi2CancelStep", S_ANY);
    if (c != NULL) hx_log(c, fmi2Error, "fmi2CancelStep: steps are synchronous");
    return fmi2Error;
}

fmi2Status fmi2GetStatus(fmi2Component comp, const fmi2StatusKind s, fmi2Status *value) {
    Instance *c = checked(comp, "fmi2GetStatus", S_ANY);
    (void)s; (void)value;
    if (c == NULL) return fmi2Error;
    return fmi2Discard; /* no asynchronous steps: nothing pending to report */
}

fmi2Status fmi2GetRealStatus(fmi2Component comp, const fmi2StatusKind s, fmi2Real *value) {
    Instance *c = checked(comp, "fmi2GetRealStatus", S_ANY);
    if (c == NULL || value == NULL) return fmi2Error;
    if (s != fmi2LastSuccessfulTime) return fmi2Discard;
    *value = c->v.time;
    return fmi2OK;
}

fmi2Status fmi2GetIntegerStatus(fmi2Component comp, const fmi2StatusKind s, fmi2Integer *value) {
    (void)s; (void)value;
    return checked(comp, "fmi2GetIntegerStatus", S_ANY) == NULL ? fmi2Error : fmi2Discard;
}

fmi2Status fmi2GetBooleanStatus(fmi2Component comp, const fmi2StatusKind s, fmi2Boolean *value) {
    Instance *c = checked(comp, "fmi2GetBooleanStatus", S_ANY);
    if (c == NULL || value == NULL) return fmi2Error;
    if (s != fmi2Terminated) return fmi2Discard;
    *value = fmi2False;
    return fmi2OK;
}

fmi2Status fmi2GetStringStatus(fmi2Component comp, const fmi2StatusKind s, fmi2String *value) {
    (void)s; (void)value;
    return checked(comp, "fmi2GetStringStatus", S_ANY) == NULL ? fmi2Error : fmi2Discard;
}

/* ---- Model Exchange ------------------------------------------------------------------------- */
#define ME_INSTANCE(fn, allowed) checked_type(comp, fn, allowed, fmi2ModelExchange)

fmi2Status fmi2EnterEventMode(fmi2Component comp) {
    Instance *c = ME_INSTANCE("fmi2EnterEventMode", S_EVENT | S_CONT);
    if (c == NULL) return fmi2Error;
    c->v.state = S_EVENT;
    return fmi2OK;
}

fmi2Status fmi2NewDiscreteStates(fmi2Component comp, fmi2EventInfo *info) {
    Instance *c = ME_INSTANCE("fmi2NewDiscreteStates", S_EVENT);
    if (c == NULL || info == NULL) return fmi2Error;
    memset(info, 0, sizeof *info); /* no discrete states, no time events */
    return fmi2OK;
}

fmi2Status fmi2EnterContinuousTimeMode(fmi2Component comp) {
    Instance *c = ME_INSTANCE("fmi2EnterContinuousTimeMode", S_EVENT);
    if (c == NULL) return fmi2Error;
    c->v.state = S_CONT;
    return fmi2OK;
}

fmi2Status fmi2CompletedIntegratorStep(fmi2Component comp, fmi2Boolean no_set_prior, fmi2Boolean *enter_event,
                                       fmi2Boolean *terminate) {
    Instance *c = ME_INSTANCE("fmi2CompletedIntegratorStep", S_CONT);
    (void)no_set_prior;
    if (c == NULL || enter_event == NULL || terminate == NULL) return fmi2Error;
    *enter_event = fmi2False;
    *terminate = fmi2False;
    return fmi2OK;
}

fmi2Status fmi2SetTime(fmi2Component comp, fmi2Real t) {
    Instance *c = ME_INSTANCE("fmi2SetTime", S_EVENT | S_CONT);
    if (c == NULL) return fmi2Error;
    if (!isfinite(t)) { hx_log(c, fmi2Error, "fmi2SetTime: time %g is not finite", t); return fmi2Error; }
    c->v.time = t;
    return fmi2OK;
}

fmi2Status fmi2SetContinuousStates(fmi2Component comp, const fmi2Real x[], size_t nx) {
    Instance *c = ME_INSTANCE("fmi2SetContinuousStates", S_CONT);
    if (c == NULL) return fmi2Error;
    if (x == NULL || nx != HX_NX) { hx_log(c, fmi2Error, "fmi2SetContinuousStates: expected %d states", HX_NX); return fmi2Error; }
    if (!all_finite(x, nx)) { hx_log(c, fmi2Error, "fmi2SetContinuousStates: non-finite state"); return fmi2Error; }
    memcpy(c->v.x, x, sizeof c->v.x);
    return fmi2OK;
}

fmi2Status fmi2GetDerivatives(fmi2Component comp, fmi2Real dx[], size_t nx) {
    Instance *c = ME_INSTANCE("fmi2GetDerivatives", S_INIT | S_EVENT | S_CONT | S_TERMINATED);
    if (c == NULL) return fmi2Error;
    if (dx == NULL || nx != HX_NX) { hx_log(c, fmi2Error, "fmi2GetDerivatives: expected %d derivatives", HX_NX); return fmi2Error; }
    if (!update_inertia(c)) { hx_log(c, fmi2Error, "fmi2GetDerivatives: inertia tensor is not positive definite"); return fmi2Error; }
    if (!eval_deriv(c, c->tmp)) { hx_log(c, fmi2Discard, "fmi2GetDerivatives: not finite at t=%g", c->v.time); return fmi2Discard; }
    memcpy(dx, c->tmp, sizeof(double) * HX_NX);
    return fmi2OK;
}

fmi2Status fmi2GetEventIndicators(fmi2Component comp, fmi2Real z[], size_t nz) {
    Instance *c = ME_INSTANCE("fmi2GetEventIndicators", S_ANY);
    (void)z;
    if (c == NULL) return fmi2Error;
    if (nz != 0) { hx_log(c, fmi2Error, "fmi2GetEventIndicators: this FMU has no event indicators"); return fmi2Error; }
    return fmi2OK;
}

fmi2Status fmi2GetContinuousStates(fmi2Component comp, fmi2Real x[], size_t nx) {
    Instance *c = ME_INSTANCE("fmi2GetContinuousStates", S_ANY);
    if (c == NULL) return fmi2Error;
    if (x == NULL || nx != HX_NX) { hx_log(c, fmi2Error, "fmi2GetContinuousStates: expected %d states", HX_NX); return fmi2Error; }
    memcpy(x, c->v.x, sizeof(double) * HX_NX);
    return fmi2OK;
}

fmi2Status fmi2GetNominalsOfContinuousStates(fmi2Component comp, fmi2Real x[], size_t nx) {
    Instance *c = ME_INSTANCE("fmi2GetNominalsOfContinuousStates", S_ANY);
    size_t i;
    if (c == NULL) return fmi2Error;
    if (x == NULL || nx != HX_NX) { hx_log(c, fmi2Error, "fmi2GetNominalsOfContinuousStates: expected %d states", HX_NX); return fmi2Error; }
    for (i = 0; i < nx; i++) x[i] = 1.0;
    return fmi2OK;
}
