/* hexsitl FMI 2.0 wrapper: common functions, getting and setting values, FMU state. */
#include "hexsitl_fmi2.h"

/* ---- common functions ------------------------------------------------------------------ */
const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
const char *fmi2GetVersion(void) { return fmi2Version; }

static const char *const categories[] = {"logStatusError", "logStatusDiscard", "logStatusWarning", "logInfo"};

fmi2Status fmi2SetDebugLogging(fmi2Component comp, fmi2Boolean on, size_t n, const fmi2String cats[]) {
    Instance *c = checked(comp, "fmi2SetDebugLogging", S_ANY);
    size_t i, k;
    if (c == NULL) return fmi2Error;
    for (i = 0; i < n; i++) {
        int known = 0;
        for (k = 0; k < sizeof categories / sizeof *categories; k++)
            if (cats != NULL && cats[i] != NULL && strcmp(cats[i], categories[k]) == 0) known = 1;
        if (!known) { hx_log(c, fmi2Error, "fmi2SetDebugLogging: unknown log category"); return fmi2Error; }
    }
    c->logging_on = on ? 1 : 0;
    return fmi2OK;
}

static void set_defaults(Instance *c) {
    memset(&c->v, 0, sizeof c->v);
    c->v.magic = HX_STATE_MAGIC;
    c->v.state = S_INSTANTIATED;
    memcpy(c->v.x, HX_X0, sizeof c->v.x);
    memcpy(c->v.p, HX_P0, sizeof c->v.p);
}

fmi2Component fmi2Instantiate(fmi2String name, fmi2Type type, fmi2String guid, fmi2String location,
                              const fmi2CallbackFunctions *cb, fmi2Boolean visible, fmi2Boolean logging_on) {
    Instance *c;
    (void)location; (void)visible;
    if (cb == NULL || cb->allocateMemory == NULL || cb->freeMemory == NULL) return NULL;
    c = (Instance *)cb->allocateMemory(1, sizeof(Instance));
    if (c == NULL) return NULL;
    memset(c, 0, sizeof *c);
    c->cb = *cb;
    c->magic = HX_MAGIC;
    c->type = type;
    c->logging_on = logging_on ? 1 : 0;
    snprintf(c->name, sizeof c->name, "%s", name != NULL ? name : "hexsitl");
    set_defaults(c);
    if (guid == NULL || strcmp(guid, HX_GUID) != 0) {
        hx_log(c, fmi2Error, "fmi2Instantiate: GUID does not match this FMU (%s)", HX_GUID);
    } else if ((type == fmi2CoSimulation && !HX_HAS_CS) || (type == fmi2ModelExchange && !HX_HAS_ME)) {
        hx_log(c, fmi2Error, "fmi2Instantiate: this FMU was built without %s", type == fmi2CoSimulation ? "Co-Simulation" : "Model Exchange");
    } else if (type != fmi2CoSimulation && type != fmi2ModelExchange) {
        hx_log(c, fmi2Error, "fmi2Instantiate: unknown FMU type %d", (int)type);
    } else {
        return c;
    }
    c->magic = 0;
    cb->freeMemory(c);
    return NULL;
}

void fmi2FreeInstance(fmi2Component comp) {
    Instance *c = (Instance *)comp;
    fmi2CallbackFreeMemory release;
    if (c == NULL || c->magic != HX_MAGIC) return;
    release = c->cb.freeMemory;
    c->magic = 0;
    release(c);
}

fmi2Status fmi2SetupExperiment(fmi2Component comp, fmi2Boolean tol_defined, fmi2Real tol, fmi2Real start,
                               fmi2Boolean stop_defined, fmi2Real stop) {
    Instance *c = checked(comp, "fmi2SetupExperiment", S_INSTANTIATED);
    (void)tol_defined; (void)tol;
    if (c == NULL) return fmi2Error;
    if (!isfinite(start) || (stop_defined && !(isfinite(stop) && stop >= start))) {
        hx_log(c, fmi2Error, "fmi2SetupExperiment: invalid start/stop time %g/%g", start, stop);
        return fmi2Error;
    }
    c->v.time = c->v.start_time = start;
    c->v.stop_defined = stop_defined ? 1 : 0;
    c->v.stop_time = stop;
    return fmi2OK;
}

fmi2Status fmi2EnterInitializationMode(fmi2Component comp) {
    Instance *c = checked(comp, "fmi2EnterInitializationMode", S_INSTANTIATED);
    if (c == NULL) return fmi2Error;
    c->v.state = S_INIT;
    return fmi2OK;
}

fmi2Status fmi2ExitInitializationMode(fmi2Component comp) {
    Instance *c = checked(comp, "fmi2ExitInitializationMode", S_INIT);
    if (c == NULL) return fmi2Error;
    if (check_model(c, "fmi2ExitInitializationMode") != fmi2OK) return fmi2Error;
    c->v.steps = 0;
    c->v.state = c->type == fmi2CoSimulation ? S_STEP : S_EVENT;
    return fmi2OK;
}

fmi2Status fmi2Terminate(fmi2Component comp) {
    Instance *c = checked(comp, "fmi2Terminate", S_RUNNING);
    if (c == NULL) return fmi2Error;
    c->v.state = S_TERMINATED;
    return fmi2OK;
}

fmi2Status fmi2Reset(fmi2Component comp) {
    Instance *c = checked(comp, "fmi2Reset", S_ANY);
    if (c == NULL) return fmi2Error;
    set_defaults(c);
    return fmi2OK;
}

/* ---- getting and setting values ---------------------------------------------------------- */
fmi2Status fmi2GetReal(fmi2Component comp, const fmi2ValueReference vr[], size_t nvr, fmi2Real value[]) {
    Instance *c = checked(comp, "fmi2GetReal", S_ANY);
    double y[HX_NOUT > 0 ? HX_NOUT : 1], xdot[HX_NX];
    int have_y = 0, have_xdot = 0;
    size_t i;
    if (c == NULL) return fmi2Error;
    if (nvr > 0 && (vr == NULL || value == NULL)) { hx_log(c, fmi2Error, "fmi2GetReal: NULL array"); return fmi2Error; }
    for (i = 0; i < nvr; i++) {
        fmi2ValueReference r = vr[i];
        if (r >= HX_NVR) { hx_log(c, fmi2Error, "fmi2GetReal: unknown value reference %u", r); return fmi2Error; }
        if (IN_BLOCK(r, HX_VR_STATE, HX_NX)) value[i] = c->v.x[r - HX_VR_STATE];
        else if (IN_BLOCK(r, HX_VR_OUT, HX_NOUT)) {
            if (!have_y) { eval_outputs(c, y); have_y = 1; }
            value[i] = y[r - HX_VR_OUT];
        } else if (IN_BLOCK(r, HX_VR_U, HX_NU)) value[i] = c->v.u[r - HX_VR_U];
        else if (IN_BLOCK(r, HX_VR_WIND, HX_NWIND)) value[i] = c->v.w[r - HX_VR_WIND];
        else if (IN_BLOCK(r, HX_VR_PAR, HX_NPAR)) value[i] = c->v.p[HX_PAR_A[r - HX_VR_PAR]];
        else {
            if (!have_xdot) {
                if (!update_inertia(c)) { hx_log(c, fmi2Error, "fmi2GetReal: inertia tensor is not positive definite"); return fmi2Error; }
                if (!eval_deriv(c, xdot)) { hx_log(c, fmi2Discard, "fmi2GetReal: derivatives are not finite at t=%g", c->v.time); return fmi2Discard; }
                have_xdot = 1;
            }
            value[i] = xdot[r - HX_VR_DERIV];
        }
    }
    return fmi2OK;
}

/* May variable vr be set in the instance's current state? (FMI 2.0 tables for initial=exact
 * states/parameters, inputs also while running.) */
static int settable(const Instance *c, fmi2ValueReference r) {
    int before = c->v.state & (S_INSTANTIATED | S_INIT);
    if (IN_BLOCK(r, HX_VR_STATE, HX_NX) || IN_BLOCK(r, HX_VR_PAR, HX_NPAR)) return before;
    if (IN_BLOCK(r, HX_VR_U, HX_NU) || IN_BLOCK(r, HX_VR_WIND, HX_NWIND)) return before || (c->v.state & S_RUNNING);
    return 0;
}

fmi2Status fmi2SetReal(fmi2Component comp, const fmi2ValueReference vr[], size_t nvr, const fmi2Real value[]) {
    Instance *c = checked(comp, "fmi2SetReal", S_INSTANTIATED | S_INIT | S_RUNNING);
    size_t i;
    if (c == NULL) return fmi2Error;
    if (nvr > 0 && (vr == NULL || value == NULL)) { hx_log(c, fmi2Error, "fmi2SetReal: NULL array"); return fmi2Error; }
    for (i = 0; i < nvr; i++) { /* validate everything first: a rejected call changes nothing */
        fmi2ValueReference r = vr[i];
        if (r >= HX_NVR) { hx_log(c, fmi2Error, "fmi2SetReal: unknown value reference %u", r); return fmi2Error; }
        if (!settable(c, r)) { hx_log(c, fmi2Error, "fmi2SetReal: %s cannot be set in %s", HX_NAMES[r], state_name(c->v.state)); return fmi2Error; }
        if (!isfinite(value[i])) { hx_log(c, fmi2Error, "fmi2SetReal: %s = %g is not finite", HX_NAMES[r], value[i]); return fmi2Error; }
        if (IN_BLOCK(r, HX_VR_U, HX_NU) && !(value[i] >= 0.0 && value[i] <= 1.0)) {
            hx_log(c, fmi2Discard, "fmi2SetReal: %s = %g is outside [0, 1]; value not taken", HX_NAMES[r], value[i]);
            return fmi2Discard;
        }
    }
    for (i = 0; i < nvr; i++) {
        fmi2ValueReference r = vr[i];
        if (IN_BLOCK(r, HX_VR_STATE, HX_NX)) c->v.x[r - HX_VR_STATE] = value[i];
        else if (IN_BLOCK(r, HX_VR_U, HX_NU)) c->v.u[r - HX_VR_U] = value[i];
        else if (IN_BLOCK(r, HX_VR_WIND, HX_NWIND)) c->v.w[r - HX_VR_WIND] = value[i];
        else {
            int k = (int)(r - HX_VR_PAR), a = HX_PAR_A[k], b = HX_PAR_B[k];
            if (c->v.p[a] != value[i] && a >= HX_P_INERTIA && a < HX_P_INERTIA + 9) c->v.inertia_dirty = 1;
            c->v.p[a] = value[i];
            if (b >= 0) c->v.p[b] = value[i];
        }
    }
    return fmi2OK;
}

#define NO_VARIABLES(fn, T, kind)                                                              \
    fmi2Status fn(fmi2Component comp, const fmi2ValueReference vr[], size_t nvr, T value[]) {  \
        Instance *c = checked(comp, #fn, S_ANY);                                               \
        (void)vr; (void)value;                                                                 \
        if (c == NULL) return fmi2Error;                                                       \
        if (nvr == 0) return fmi2OK;                                                           \
        hx_log(c, fmi2Error, #fn ": this FMU has no " kind " variables");                      \
        return fmi2Error;                                                                      \
    }
NO_VARIABLES(fmi2GetInteger, fmi2Integer, "Integer")
NO_VARIABLES(fmi2GetBoolean, fmi2Boolean, "Boolean")
NO_VARIABLES(fmi2GetString, fmi2String, "String")
NO_VARIABLES(fmi2SetInteger, const fmi2Integer, "Integer")
NO_VARIABLES(fmi2SetBoolean, const fmi2Boolean, "Boolean")
NO_VARIABLES(fmi2SetString, const fmi2String, "String")

/* ---- FMU state ----------------------------------------------------------------------------- */
fmi2Status fmi2GetFMUstate(fmi2Component comp, fmi2FMUstate *out) {
    Instance *c = checked(comp, "fmi2GetFMUstate", S_ANY & ~S_ERROR);
    Values *s;
    if (c == NULL) return fmi2Error;
    if (out == NULL) { hx_log(c, fmi2Error, "fmi2GetFMUstate: NULL pointer"); return fmi2Error; }
    s = (Values *)*out;
    if (s == NULL) s = (Values *)c->cb.allocateMemory(1, sizeof(Values));
    else if (s->magic != HX_STATE_MAGIC) { hx_log(c, fmi2Error, "fmi2GetFMUstate: not a state of this FMU"); return fmi2Error; }
    if (s == NULL) { hx_log(c, fmi2Error, "fmi2GetFMUstate: out of memory"); return fmi2Error; }
    *s = c->v;
    *out = s;
    return fmi2OK;
}

fmi2Status fmi2SetFMUstate(fmi2Component comp, fmi2FMUstate state) {
    Instance *c = checked(comp, "fmi2SetFMUstate", S_ANY);
    const Values *s = (const Values *)state;
    if (c == NULL) return fmi2Error;
    if (s == NULL || s->magic != HX_STATE_MAGIC) { hx_log(c, fmi2Error, "fmi2SetFMUstate: not a state of this FMU"); return fmi2Error; }
    c->v = *s;
    return fmi2OK;
}

fmi2Status fmi2FreeFMUstate(fmi2Component comp, fmi2FMUstate *state) {
    Instance *c = checked(comp, "fmi2FreeFMUstate", S_ANY);
    if (c == NULL) return fmi2Error;
    if (state == NULL || *state == NULL) return fmi2OK;
    if (((Values *)*state)->magic != HX_STATE_MAGIC) { hx_log(c, fmi2Error, "fmi2FreeFMUstate: not a state of this FMU"); return fmi2Error; }
    ((Values *)*state)->magic = 0;
    c->cb.freeMemory(*state);
    *state = NULL;
    return fmi2OK;
}

fmi2Status fmi2SerializedFMUstateSize(fmi2Component comp, fmi2FMUstate state, size_t *size) {
    Instance *c = checked(comp, "fmi2SerializedFMUstateSize", S_ANY);
    (void)state;
    if (c == NULL || size == NULL) return fmi2Error;
    *size = sizeof(Values);
    return fmi2OK;
}

fmi2Status fmi2SerializeFMUstate(fmi2Component comp, fmi2FMUstate state, fmi2Byte bytes[], size_t size) {
    Instance *c = checked(comp, "fmi2SerializeFMUstate", S_ANY);
    const Values *s = (const Values *)state;
    if (c == NULL) return fmi2Error;
    if (s == NULL || s->magic != HX_STATE_MAGIC || bytes == NULL || size < sizeof(Values)) {
        hx_log(c, fmi2Error, "fmi2SerializeFMUstate: invalid state or buffer");
        return fmi2Error;
    }
    memcpy(bytes, s, sizeof(Values));
    return fmi2OK;
}

fmi2Status fmi2DeSerializeFMUstate(fmi2Component comp, const fmi2Byte bytes[], size_t size, fmi2FMUstate *state) {
    Instance *c = checked(comp, "fmi2DeSerializeFMUstate", S_ANY);
    Values *s;
    if (c == NULL) return fmi2Error;
    if (bytes == NULL || state == NULL || size != sizeof(Values) || ((const Values *)bytes)->magic != HX_STATE_MAGIC) {
        hx_log(c, fmi2Error, "fmi2DeSerializeFMUstate: not a serialised state of this FMU");
        return fmi2Error;
    }
    s = (Values *)c->cb.allocateMemory(1, sizeof(Values));
    if (s == NULL) { hx_log(c, fmi2Error, "fmi2DeSerializeFMUstate: out of memory"); return fmi2Error; }
    memcpy(s, bytes, sizeof(Values));
    *state = s;
    return fmi2OK;
}

fmi2Status fmi2GetDirectionalDerivative(fmi2Component comp, const fmi2ValueReference u[], size_t nu,
                                        const fmi2ValueReference z[], size_t nz, const fmi2Real dv[], fmi2Real dz[]) {
    Instance *c = checked(comp, "fmi2GetDirectionalDerivative", S_ANY);
    (void)u; (void)nu; (void)z; (void)nz; (void)dv; (void)dz;
    if (c != NULL) hx_log(c, fmi2Error, "fmi2GetDirectionalDerivative: not provided by this FMU");
    return fmi2Error;
}
