/* symflex: FMI 2.0 Model Exchange and Co-Simulation wrapper of a generated model.
 *
 * Model-independent; the model comes from "sfx_fmu_model.h" (written by
 * symflex generate --fmu): its sizes, the value-reference layout, the start
 * values and the CasADi-generated functions
 *
 *   ODE      (x, t, u, p, ab) -> (xdot, lam)   index-1 form, Baumgarte rates ab
 *   PROJ_POS (y, t, u, p)     -> (y_new, max|g|)          one Newton step (closed loops)
 *   PROJ_VEL (y, yd, t, u, p) -> (yd_new, max|G yd + g_t|) (closed loops)
 *   OUT      (y, yd, t, u, p) -> (outputs)                 energy, residuals, points
 *
 * (u: the held inputs w = (u_k, t_k), below).
 *
 * The continuous states are x = (y, yd), in that order (the order of
 * ModelStructure/Derivatives). Model Exchange hands the host
 * xdot = (yd, ydd) of the index-1 equations with Baumgarte's stabilisation;
 * Co-Simulation integrates them with the Dormand-Prince 5(4) integrator of
 * sfx_dopri5.c between communication points and, on closed loops, projects
 * every accepted step and the state at every communication point onto
 * g = 0 and G yd + g_t = 0.
 *
 * Value references (all Real): y [VR_Y, +NY), yd [VR_YD, +NY), ydd [VR_YDD, +NY),
 * outputs [VR_OUT, +NOUT), reactions [VR_REACTION, +NREACTION) (rows of lam),
 * parameters p [VR_P, +NP), inputs u [VR_U, +NU).
 *
 * Inputs are held between the host's settings as symflex.simulate.inputs holds them: the
 * functions take w = (u_k, t_k), the last setting and its time, and evaluate
 * u(t) = (I + tau R + tau^2 R^2 / 2) u_k, tau = t - t_k (a load input stays constant, a motion
 * input follows the parabola of its position, speed and acceleration). */
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <string.h>

#include "sfx_fmi2.h"
#include "sfx_dopri5.h"
#include "sfx_fmu_model.h"

#define NX (2 * SFX_FMU_NY)
#define AT_LEAST_1(n) ((n) > 0 ? (n) : 1)

enum { VR_Y = 0, VR_YD = SFX_FMU_NY, VR_YDD = 2 * SFX_FMU_NY, VR_OUT = 3 * SFX_FMU_NY,
       VR_REACTION = VR_OUT + SFX_FMU_NOUT, VR_P = VR_REACTION + SFX_FMU_NREACTION, VR_U = VR_P + SFX_FMU_NP,
       VR_END = VR_U + SFX_FMU_NU };

/* The life cycle of an instance (FMI 2.0, figures 3.2 and 4.2), coarsely. */
typedef enum { S_INSTANTIATED, S_INITIALIZATION, S_EVENT, S_CONTINUOUS, S_STEP_COMPLETE, S_TERMINATED,
               S_ERROR } sfx_phase;

typedef struct {
  fmi2CallbackFunctions cb;
  char name[128];
  fmi2Type type;
  int logging;
  sfx_phase phase;
  double t;
  double x[NX];                      /* (y, yd) */
  double xdot[NX];                   /* (yd, ydd) at (t, x): valid when fresh */
  double lam[AT_LEAST_1(SFX_FMU_NG)];
  double out[AT_LEAST_1(SFX_FMU_NOUT)];
  double p[AT_LEAST_1(SFX_FMU_NP)];
  double u[AT_LEAST_1(SFX_FMU_NW)];  /* the held inputs w = (u_k, t_k); empty without inputs */
  double ab[2];                      /* Baumgarte rates (alpha, beta) in 1/s */
  int fresh;                         /* xdot, lam and out belong to (t, x, p, u) */
  double rtol, atol;                 /* Co-Simulation: the integrator's tolerances */
  double h_last;                     /* Co-Simulation: last step of the integrator, the next call's first */
  double w[AT_LEAST_1(SFX_FMU_SZ_W)];
  sfx_int iw[AT_LEAST_1(SFX_FMU_SZ_IW)];
  double work[14 * NX];              /* sfx_dopri5's work array */
  double X[2 * NX];                  /* sfx_dopri5's samples: the two ends of a step */
  double LAM[2 * AT_LEAST_1(SFX_FMU_NG)];
  double tmp[NX];
} sfx_instance;

static void fmu_say(sfx_instance* c, fmi2Status status, const char* category, const char* fmt, ...) {
  char message[512];
  va_list ap;
  if (!c->cb.logger || (status == fmi2OK && !c->logging)) return;
  va_start(ap, fmt);
  vsnprintf(message, sizeof(message), fmt, ap);
  va_end(ap);
  c->cb.logger(c->cb.componentEnvironment, c->name, status, category, "%s", message);
}

static fmi2Status fmu_fail(sfx_instance* c, const char* fmt, const char* what) {
  fmu_say(c, fmi2Error, "logStatusError", fmt, what);
  c->phase = S_ERROR;
  return fmi2Error;
}

/* A value reference that is unknown, or (fmi2SetReal) not settable now: a calculated variable,
 * a state after initialization or a fixed parameter after initialization. */
static fmi2Status fmu_bad_reference(sfx_instance* c, const char* function, fmi2ValueReference r) {
  fmu_say(c, fmi2Error, "logStatusError", "%s: value reference %u is unknown or cannot be set now", function, r);
  return fmi2Error;
}

/* ---- the model ---------------------------------------------------------- */

static int fmu_eval_ode(sfx_instance* c, const double* x, double t, double* xdot, double* lam) {
  const double* arg[AT_LEAST_1(SFX_FMU_SZ_ARG)] = SFX_FMU_ARGS_ODE(x, &t, c->u, c->p, c->ab);
  double* res[AT_LEAST_1(SFX_FMU_SZ_RES)] = {xdot, lam};
  return SFX_FMU_ODE(arg, res, c->iw, c->w, 0);
}

/* xdot, lam and the outputs at the current (t, x, p, u). */
static int fmu_refresh(sfx_instance* c) {
  if (c->fresh) return 0;
  if (fmu_eval_ode(c, c->x, c->t, c->xdot, c->lam)) return 1;
  {
    const double* arg[AT_LEAST_1(SFX_FMU_SZ_ARG)] =
        SFX_FMU_ARGS_OUT(c->x, c->x + SFX_FMU_NY, &c->t, c->u, c->p);
    double* res[AT_LEAST_1(SFX_FMU_SZ_RES)] = {c->out};
    if (SFX_FMU_OUT(arg, res, c->iw, c->w, 0)) return 1;
  }
  c->fresh = 1;
  return 0;
}

#if SFX_FMU_NG > 0
/* Newton on g(y, t) = 0 with the minimum-norm step in the kinetic-energy metric,
 * then the (exact, linear) velocity step onto G yd + g_t = 0. */
static int fmu_project(sfx_instance* c, double tol, int maxit) {
  double gmax = 0.0, gdmax = 0.0;
  int it;
  for (it = 0;; ++it) {
    const double* arg[AT_LEAST_1(SFX_FMU_SZ_ARG)] = SFX_FMU_ARGS_PROJ_POS(c->x, &c->t, c->u, c->p);
    double* res[AT_LEAST_1(SFX_FMU_SZ_RES)] = {c->tmp, &gmax};
    if (SFX_FMU_PROJ_POS(arg, res, c->iw, c->w, 0) || !isfinite(gmax)) return 1;
    if (gmax <= tol) break;
    if (it == maxit) return 1;
    memcpy(c->x, c->tmp, sizeof(double) * SFX_FMU_NY);
  }
  {
    const double* arg[AT_LEAST_1(SFX_FMU_SZ_ARG)] =
        SFX_FMU_ARGS_PROJ_VEL(c->x, c->x + SFX_FMU_NY, &c->t, c->u, c->p);
    double* res[AT_LEAST_1(SFX_FMU_SZ_RES)] = {c->tmp, &gdmax};
    if (SFX_FMU_PROJ_VEL(arg, res, c->iw, c->w, 0) || !isfinite(gdmax)) return 1;
    memcpy(c->x + SFX_FMU_NY, c->tmp, sizeof(double) * SFX_FMU_NY);
  }
  c->fresh = 0;
  return 0;
}
#endif

/* The input k at the current time from the hold: u_k + tau (R u_k)_k + tau^2 / 2 (R R u_k)_k. */
static double fmu_input(const sfx_instance* c, int k) {
#if SFX_FMU_NU > 0
  const double tau = c->t - c->u[SFX_FMU_NU];
  double ru[SFX_FMU_NU], value = c->u[k], r2u = 0.0;
  for (int i = 0; i < SFX_FMU_NU; ++i) {
    ru[i] = 0.0;
    for (int j = 0; j < SFX_FMU_NU; ++j) ru[i] += sfx_fmu_input_rates[i * SFX_FMU_NU + j] * c->u[j];
  }
  for (int j = 0; j < SFX_FMU_NU; ++j) r2u += sfx_fmu_input_rates[k * SFX_FMU_NU + j] * ru[j];
  return value + tau * ru[k] + 0.5 * tau * tau * r2u;
#else
  (void)c;
  (void)k;
  return 0.0;
#endif
}

/* Restart the hold at the current time (before the host changes one input, so the others go on
 * from where they are). */
static void fmu_hold_here(sfx_instance* c) {
#if SFX_FMU_NU > 0
  double now[SFX_FMU_NU];
  for (int k = 0; k < SFX_FMU_NU; ++k) now[k] = fmu_input(c, k);
  memcpy(c->u, now, sizeof(now));
  c->u[SFX_FMU_NU] = c->t;
#else
  (void)c;
#endif
}

static void fmu_set_defaults(sfx_instance* c) {
  memcpy(c->x, sfx_fmu_x_start, sizeof(c->x));
  memcpy(c->p, sfx_fmu_p_start, sizeof(c->p));
  memset(c->u, 0, sizeof(c->u));
  memcpy(c->u, sfx_fmu_u_start, sizeof(double) * SFX_FMU_NU);   /* and t_k = 0 */
  c->ab[0] = SFX_FMU_ALPHA;
  c->ab[1] = SFX_FMU_BETA;
  c->t = 0.0;
  c->rtol = SFX_FMU_RTOL;
  c->atol = SFX_FMU_RTOL;
  c->h_last = 0.0;
  c->fresh = 0;
  c->phase = S_INSTANTIATED;
}

/* ---- common functions --------------------------------------------------- */

const char* fmi2GetTypesPlatform(void) { return "default"; }
const char* fmi2GetVersion(void) { return "2.0"; }

fmi2Status fmi2SetDebugLogging(fmi2Component comp, fmi2Boolean loggingOn, size_t nCategories,
                               const fmi2String categories[]) {
  (void)nCategories;
  (void)categories;
  ((sfx_instance*)comp)->logging = loggingOn != fmi2False;
  return fmi2OK;
}

fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String fmuGUID,
                              fmi2String fmuResourceLocation, const fmi2CallbackFunctions* functions,
                              fmi2Boolean visible, fmi2Boolean loggingOn) {
  sfx_instance* c;
  (void)fmuResourceLocation;
  (void)visible;
  if (!functions || !functions->allocateMemory || !functions->freeMemory) return NULL;
  if (!fmuGUID || strcmp(fmuGUID, SFX_FMU_GUID) != 0) {
    if (functions->logger)
      functions->logger(functions->componentEnvironment, instanceName, fmi2Error, "logStatusError",
                        "GUID %s does not match this binary's %s", fmuGUID ? fmuGUID : "(null)", SFX_FMU_GUID);
    return NULL;
  }
  c = (sfx_instance*)functions->allocateMemory(1, sizeof(sfx_instance));
  if (!c) return NULL;
  memcpy((void*)&c->cb, functions, sizeof(fmi2CallbackFunctions));
  snprintf(c->name, sizeof(c->name), "%s", instanceName ? instanceName : SFX_FMU_NAME);
  c->type = fmuType;
  c->logging = loggingOn != fmi2False;
  fmu_set_defaults(c);
  return c;
}

void fmi2FreeInstance(fmi2Component comp) {
  sfx_instance* c = (sfx_instance*)comp;
  if (c) c->cb.freeMemory(c);
}

fmi2Status fmi2SetupExperiment(fmi2Component comp, fmi2Boolean toleranceDefined, fmi2Real tolerance,
                               fmi2Real startTime, fmi2Boolean stopTimeDefined, fmi2Real stopTime) {
  sfx_instance* c = (sfx_instance*)comp;
  (void)stopTimeDefined;
  (void)stopTime;
  if (c->phase != S_INSTANTIATED) return fmu_fail(c, "%s: not in the instantiated state", "fmi2SetupExperiment");
  if (toleranceDefined && tolerance > 0.0) c->rtol = c->atol = tolerance;
  c->t = startTime;
  if (SFX_FMU_NW > SFX_FMU_NU) c->u[SFX_FMU_NW - 1] = startTime;   /* the start values are held from here */
  c->fresh = 0;
  return fmi2OK;
}

fmi2Status fmi2EnterInitializationMode(fmi2Component comp) {
  sfx_instance* c = (sfx_instance*)comp;
  if (c->phase != S_INSTANTIATED) return fmu_fail(c, "%s: not in the instantiated state", "fmi2EnterInitializationMode");
  c->phase = S_INITIALIZATION;
  return fmi2OK;
}

/* The start values of y and yd are the consistent initial values symflex computed for the
 * model's defaults; after a host changed parameters or start values they are put back onto
 * the constraints here (which is why a closed loop's states have initial="approx"). */
fmi2Status fmi2ExitInitializationMode(fmi2Component comp) {
  sfx_instance* c = (sfx_instance*)comp;
  if (c->phase != S_INITIALIZATION) return fmu_fail(c, "%s: not in initialization mode", "fmi2ExitInitializationMode");
#if SFX_FMU_NG > 0
  if (fmu_project(c, SFX_FMU_PROJ_TOL, 50))
    return fmu_fail(c, "%s: the start values could not be put onto the constraints g = 0 (check parameters "
                   "and start values)", "fmi2ExitInitializationMode");
#endif
  c->fresh = 0;
  if (fmu_refresh(c)) return fmu_fail(c, "%s: a model function failed", "fmi2ExitInitializationMode");
  c->phase = c->type == fmi2ModelExchange ? S_EVENT : S_STEP_COMPLETE;
  return fmi2OK;
}

fmi2Status fmi2Terminate(fmi2Component comp) {
  ((sfx_instance*)comp)->phase = S_TERMINATED;
  return fmi2OK;
}

fmi2Status fmi2Reset(fmi2Component comp) {
  fmu_set_defaults((sfx_instance*)comp);
  return fmi2OK;
}

fmi2Status fmi2GetReal(fmi2Component comp, const fmi2ValueReference vr[], size_t nvr, fmi2Real value[]) {
  sfx_instance* c = (sfx_instance*)comp;
  size_t k;
  int need = 0;
  for (k = 0; k < nvr; ++k) need |= vr[k] >= VR_YDD && vr[k] < VR_P;
  /* Before initialization the derived values are not defined yet; report them at the start values. */
  if (need && fmu_refresh(c)) return fmu_fail(c, "%s: a model function failed", "fmi2GetReal");
  for (k = 0; k < nvr; ++k) {
    const fmi2ValueReference r = vr[k];
    if (r < VR_YDD) value[k] = c->x[r];
    else if (r < VR_OUT) value[k] = c->xdot[SFX_FMU_NY + (r - VR_YDD)];
    else if (r < VR_REACTION) value[k] = c->out[r - VR_OUT];
    else if (r < VR_P) value[k] = c->lam[sfx_fmu_reaction_rows[r - VR_REACTION]];
    else if (r < VR_U) value[k] = c->p[r - VR_P];
    else if (r < VR_END) value[k] = fmu_input(c, (int)(r - VR_U));
    else return fmu_bad_reference(c, "fmi2GetReal", r);
  }
  return fmi2OK;
}

fmi2Status fmi2SetReal(fmi2Component comp, const fmi2ValueReference vr[], size_t nvr, const fmi2Real value[]) {
  sfx_instance* c = (sfx_instance*)comp;
  const int before_run = c->phase == S_INSTANTIATED || c->phase == S_INITIALIZATION;
  size_t k;
  for (k = 0; k < nvr; ++k) {
    const fmi2ValueReference r = vr[k];
    if (r < VR_YDD && before_run) {
      c->x[r] = value[k];
    } else if (r >= VR_P && r < VR_U && (before_run || sfx_fmu_p_tunable[r - VR_P])) {
      c->p[r - VR_P] = value[k];
    } else if (r >= VR_U && r < VR_END) {
      fmu_hold_here(c);
      c->u[r - VR_U] = value[k];
    } else {
      return fmu_bad_reference(c, "fmi2SetReal", r);
    }
  }
  c->fresh = 0;
  return fmi2OK;
}

/* No Integer, Boolean or String variables. */
fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Integer value[]) {
  (void)vr; (void)value;
  return nvr ? fmu_fail((sfx_instance*)c, "%s: the model has no Integer variables", "fmi2GetInteger") : fmi2OK;
}
fmi2Status fmi2GetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Boolean value[]) {
  (void)vr; (void)value;
  return nvr ? fmu_fail((sfx_instance*)c, "%s: the model has no Boolean variables", "fmi2GetBoolean") : fmi2OK;
}
fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2String value[]) {
  (void)vr; (void)value;
  return nvr ? fmu_fail((sfx_instance*)c, "%s: the model has no String variables", "fmi2GetString") : fmi2OK;
}
fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Integer value[]) {
  (void)vr; (void)value;
  return nvr ? fmu_fail((sfx_instance*)c, "%s: the model has no Integer variables", "fmi2SetInteger") : fmi2OK;
}
fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Boolean value[]) {
  (void)vr; (void)value;
  return nvr ? fmu_fail((sfx_instance*)c, "%s: the model has no Boolean variables", "fmi2SetBoolean") : fmi2OK;
}
fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2String value[]) {
  (void)vr; (void)value;
  return nvr ? fmu_fail((sfx_instance*)c, "%s: the model has no String variables", "fmi2SetString") : fmi2OK;
}

/* canGetAndSetFMUstate, canSerializeFMUstate and providesDirectionalDerivative are false. */
static fmi2Status fmu_unsupported(fmi2Component c, const char* what) {
  return fmu_fail((sfx_instance*)c, "%s is not supported by this FMU", what);
}
fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate* s) { (void)s; return fmu_unsupported(c, "fmi2GetFMUstate"); }
fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate s) { (void)s; return fmu_unsupported(c, "fmi2SetFMUstate"); }
fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate* s) { (void)s; return fmu_unsupported(c, "fmi2FreeFMUstate"); }
fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate s, size_t* n) {
  (void)s; (void)n;
  return fmu_unsupported(c, "fmi2SerializedFMUstateSize");
}
fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate s, fmi2Byte b[], size_t n) {
  (void)s; (void)b; (void)n;
  return fmu_unsupported(c, "fmi2SerializeFMUstate");
}
fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte b[], size_t n, fmi2FMUstate* s) {
  (void)s; (void)b; (void)n;
  return fmu_unsupported(c, "fmi2DeSerializeFMUstate");
}
fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference vU[], size_t nU,
                                        const fmi2ValueReference vK[], size_t nK, const fmi2Real dvK[],
                                        fmi2Real dvU[]) {
  (void)vU; (void)nU; (void)vK; (void)nK; (void)dvK; (void)dvU;
  return fmu_unsupported(c, "fmi2GetDirectionalDerivative");
}

/* ---- Model Exchange ------------------------------------------------------ */

fmi2Status fmi2EnterEventMode(fmi2Component comp) {
  ((sfx_instance*)comp)->phase = S_EVENT;
  return fmi2OK;
}

/* No events: the model has no discrete states, time events or state events. */
fmi2Status fmi2NewDiscreteStates(fmi2Component comp, fmi2EventInfo* info) {
  (void)comp;
  info->newDiscreteStatesNeeded = fmi2False;
  info->terminateSimulation = fmi2False;
  info->nominalsOfContinuousStatesChanged = fmi2False;
  info->valuesOfContinuousStatesChanged = fmi2False;
  info->nextEventTimeDefined = fmi2False;
  info->nextEventTime = 0.0;
  return fmi2OK;
}

fmi2Status fmi2EnterContinuousTimeMode(fmi2Component comp) {
  ((sfx_instance*)comp)->phase = S_CONTINUOUS;
  return fmi2OK;
}

fmi2Status fmi2CompletedIntegratorStep(fmi2Component comp, fmi2Boolean noSetFMUStatePriorToCurrentPoint,
                                       fmi2Boolean* enterEventMode, fmi2Boolean* terminateSimulation) {
  (void)comp;
  (void)noSetFMUStatePriorToCurrentPoint;
  *enterEventMode = fmi2False;
  *terminateSimulation = fmi2False;
  return fmi2OK;
}

fmi2Status fmi2SetTime(fmi2Component comp, fmi2Real time) {
  sfx_instance* c = (sfx_instance*)comp;
  c->t = time;
  c->fresh = 0;
  return fmi2OK;
}

fmi2Status fmi2SetContinuousStates(fmi2Component comp, const fmi2Real x[], size_t nx) {
  sfx_instance* c = (sfx_instance*)comp;
  if (nx != NX) return fmu_fail(c, "%s: expected the 2 ny continuous states", "fmi2SetContinuousStates");
  memcpy(c->x, x, sizeof(double) * NX);
  c->fresh = 0;
  return fmi2OK;
}

fmi2Status fmi2GetContinuousStates(fmi2Component comp, fmi2Real x[], size_t nx) {
  sfx_instance* c = (sfx_instance*)comp;
  if (nx != NX) return fmu_fail(c, "%s: expected the 2 ny continuous states", "fmi2GetContinuousStates");
  memcpy(x, c->x, sizeof(double) * NX);
  return fmi2OK;
}

fmi2Status fmi2GetDerivatives(fmi2Component comp, fmi2Real derivatives[], size_t nx) {
  sfx_instance* c = (sfx_instance*)comp;
  if (nx != NX) return fmu_fail(c, "%s: expected the 2 ny continuous states", "fmi2GetDerivatives");
  if (fmu_refresh(c)) return fmu_fail(c, "%s: a model function failed", "fmi2GetDerivatives");
  memcpy(derivatives, c->xdot, sizeof(double) * NX);
  /* A singular mass matrix (or G M^-1 G^T at a singular position of a loop) gives inf / nan. */
  for (size_t i = 0; i < nx; ++i)
    if (!isfinite(derivatives[i])) {
      fmu_say(c, fmi2Discard, "logStatusDiscard", "fmi2GetDerivatives: not finite at t = %g", c->t);
      return fmi2Discard;
    }
  return fmi2OK;
}

fmi2Status fmi2GetEventIndicators(fmi2Component comp, fmi2Real eventIndicators[], size_t ni) {
  (void)eventIndicators;
  return ni ? fmu_fail((sfx_instance*)comp, "%s: the model has no event indicators", "fmi2GetEventIndicators") : fmi2OK;
}

fmi2Status fmi2GetNominalsOfContinuousStates(fmi2Component comp, fmi2Real x_nominal[], size_t nx) {
  (void)comp;
  for (size_t i = 0; i < nx; ++i) x_nominal[i] = 1.0;
  return fmi2OK;
}

/* ---- Co-Simulation ------------------------------------------------------- */

fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                       const fmi2Integer order[], const fmi2Real value[]) {
  (void)vr; (void)order; (void)value;
  /* canInterpolateInputs is false: inputs are held constant over a communication step. */
  return nvr ? fmu_unsupported(c, "fmi2SetRealInputDerivatives") : fmi2OK;
}

fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                        const fmi2Integer order[], fmi2Real value[]) {
  (void)vr; (void)order; (void)value;
  return nvr ? fmu_unsupported(c, "fmi2GetRealOutputDerivatives") : fmi2OK;
}

/* One communication step: Dormand-Prince 5(4) from t to t + h (sfx_dopri5, the integrator
 * of symflex simulate --integrator dopri5), its first step the last one of the previous call. */
fmi2Status fmi2DoStep(fmi2Component comp, fmi2Real currentCommunicationPoint, fmi2Real communicationStepSize,
                      fmi2Boolean noSetFMUStatePriorToCurrentPoint) {
  sfx_instance* c = (sfx_instance*)comp;
  double grid[2];
  sfx_options opt;
  sfx_stats st;
  sfx_model m = {SFX_FMU_NY, SFX_FMU_NP, SFX_FMU_NG, SFX_FMU_ODE, SFX_FMU_PROJ_POS, SFX_FMU_PROJ_VEL,
                 c->w, c->iw, SFX_FMU_NW, c->u};
  int status;
  (void)noSetFMUStatePriorToCurrentPoint;
  if (c->phase != S_STEP_COMPLETE) return fmu_fail(c, "%s: not in step-complete state", "fmi2DoStep");
  if (!(communicationStepSize > 0.0)) return fmu_fail(c, "%s: the communication step must be positive", "fmi2DoStep");
  if (fabs(currentCommunicationPoint - c->t) > 1e-9 * fmax(1.0, fabs(c->t)))
    fmu_say(c, fmi2Warning, "logStatusWarning", "fmi2DoStep: communication point %.17g, the FMU is at %.17g",
        currentCommunicationPoint, c->t);
  grid[0] = currentCommunicationPoint;
  grid[1] = currentCommunicationPoint + communicationStepSize;
  opt.rtol = c->rtol;
  opt.atol = c->atol;
  opt.h0 = c->h_last;
  opt.hmax = 0.0;
  opt.max_steps = SFX_FMU_MAX_STEPS;
  opt.project_steps = 1;
  opt.project_samples = 1;
  opt.proj_tol = SFX_FMU_PROJ_TOL;
  opt.proj_maxit = 8;
  opt.stop_stiff = 0; /* a host cannot switch integrators: run on, and say so */
  status = sfx_dopri5(&m, c->x, c->u, c->p, c->ab, grid, 2, &opt, c->X, SFX_FMU_NG ? c->LAM : NULL, NULL, c->work, &st);
  if (status != SFX_OK) {
    fmu_say(c, fmi2Error, "logStatusError", "fmi2DoStep: the integrator stopped at t = %.9g with status %d "
        "(1 step limit, 2 step too small, 3 not finite, 4 projection, 5 model function)", st.t_fail, status);
    c->phase = S_ERROR;
    return fmi2Error;
  }
  if (st.stiff)
    fmu_say(c, fmi2Warning, "logStatusWarning", "fmi2DoStep: the model is stiff for the explicit integrator "
        "near t = %.9g (use Model Exchange with an implicit solver)", st.t_stiff);
  memcpy(c->x, c->X + NX, sizeof(double) * NX);
  c->t = grid[1];
  c->h_last = st.h_last;
  c->fresh = 0;
  return fmi2OK;
}

fmi2Status fmi2CancelStep(fmi2Component c) { return fmu_unsupported(c, "fmi2CancelStep"); }

fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind s, fmi2Status* value) {
  (void)s; (void)value;
  return fmu_unsupported(c, "fmi2GetStatus (steps are synchronous)");
}
fmi2Status fmi2GetRealStatus(fmi2Component comp, const fmi2StatusKind s, fmi2Real* value) {
  sfx_instance* c = (sfx_instance*)comp;
  if (s != fmi2LastSuccessfulTime) return fmu_unsupported(comp, "fmi2GetRealStatus of this kind");
  *value = c->t;
  return fmi2OK;
}
fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind s, fmi2Integer* value) {
  (void)s; (void)value;
  return fmu_unsupported(c, "fmi2GetIntegerStatus");
}
fmi2Status fmi2GetBooleanStatus(fmi2Component comp, const fmi2StatusKind s, fmi2Boolean* value) {
  sfx_instance* c = (sfx_instance*)comp;
  if (s != fmi2Terminated) return fmu_unsupported(comp, "fmi2GetBooleanStatus of this kind");
  *value = c->phase == S_TERMINATED;
  return fmi2OK;
}
fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind s, fmi2String* value) {
  (void)s; (void)value;
  return fmu_unsupported(c, "fmi2GetStringStatus");
}
