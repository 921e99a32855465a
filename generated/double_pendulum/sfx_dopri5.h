/* symflex: explicit Dormand-Prince 5(4) integrator for generated models.
 *
 * The integrator loop of symflex.simulate(..., integrator="dopri5"), written
 * in plain C99 so that a whole simulation runs without leaving compiled code:
 * it calls the model's CasADi-generated functions directly (no callback
 * layer, no allocation inside the loop).
 *
 * The model is the first-order system x = (y, yd),
 *
 *     xdot = f(x, t, u, p) = (yd, ydd(y, yd, t, u, p)),
 *
 * with ydd from the equations of motion (and, on closed loops, the
 * stabilised acceleration constraint), see symflex/simulate/explicit.py.
 * On closed loops the state is projected back onto g(y, t) = 0 and
 * G yd + g_t = 0 after every accepted step and at every output sample.
 *
 * Method: E. Hairer, S. P. Norsett, G. Wanner, Solving Ordinary Differential
 * Equations I, 2nd ed., Springer 1993, section II.5 (the DOPRI5 pair, its
 * step-size control with a PI stabilisation, the order-4 dense output and the
 * stiffness test); section VII.2 for projection onto invariants.
 */
#ifndef SFX_DOPRI5_H
#define SFX_DOPRI5_H

#include <stddef.h> /* NULL for the projections of a tree */

#ifdef __cplusplus
extern "C" {
#endif

typedef long long int sfx_int; /* CasADi's default casadi_int */

/* The calling convention of a CasADi-generated function. */
typedef int (*sfx_fn)(const double** arg, double** res, sfx_int* iw, double* w, int mem);

typedef struct {
  int ny;            /* coordinates; the state has nx = 2 ny entries        */
  int np;            /* parameters                                         */
  int nlam;          /* multipliers returned by ode (0 for trees)          */
  sfx_fn ode;        /* (x[nx], t, u[nu], p[np], ab[2]) -> (xdot[nx], lam[nlam]) */
  sfx_fn proj_pos;   /* (y, t, u, p) -> (y_new, max|g(y)|), or NULL         */
  sfx_fn proj_vel;   /* (y, yd, t, u, p) -> (yd_new, max|G yd + g_t|), or NULL */
  double* w;         /* real work array, large enough for every function   */
  sfx_int* iw;       /* integer work array                                 */
  int nu;            /* inputs                                             */
  const double* u;   /* the inputs; sfx_dopri5 sets it to its argument u   */
} sfx_model;

typedef struct {
  double rtol, atol; /* error test: |err_i| <= atol + rtol max(|x_i|, |x_new_i|) (RMS norm) */
  double h0;         /* first step; <= 0: chosen by the integrator                         */
  double hmax;       /* largest step; <= 0: no limit but the output span                   */
  long max_steps;    /* attempted steps (accepted + rejected) over the whole run          */
  int project_steps; /* project every accepted step (closed loops)                        */
  int project_samples; /* project every output sample                                     */
  double proj_tol;   /* Newton on g(y, t) = 0 until max|g| <= proj_tol                     */
  int proj_maxit;    /* Newton iterations per projection                                  */
  int stop_stiff;    /* stop with SFX_STIFF when the stiffness test detects stiffness     */
} sfx_options;

enum {
  SFX_OK = 0,
  SFX_MAX_STEPS = 1,      /* max_steps reached before the last output time */
  SFX_STEP_TOO_SMALL = 2, /* the step fell below 16 eps |t|                 */
  SFX_NOT_FINITE = 3,     /* a stage or the error estimate is inf / nan     */
  SFX_PROJECTION = 4,     /* Newton on the position constraints failed      */
  SFX_MODEL_ERROR = 5,    /* a model function returned non-zero             */
  SFX_BAD_INPUT = 6,      /* grid not increasing, tolerances not positive   */
  SFX_STIFF = 7           /* stiffness detected (opt->stop_stiff)           */
};

typedef struct {
  long n_steps;      /* attempted steps                                */
  long n_accepted;
  long n_rejected;
  long n_ode;        /* evaluations of ode inside the integration      */
  long n_ode_samples;/* evaluations of ode for the output multipliers  */
  long n_proj_pos;   /* Newton iterations of the position projection   */
  long n_proj_vel;
  int proj_max_iter; /* most Newton iterations of one projection       */
  double proj_max_g; /* largest max|g| a projection started from       */
  long n_stiff;      /* accepted steps whose stiffness test fired      */
  int stiff;         /* stiffness detected: the test fired on 15 accepted steps
                      * with fewer than 6 non-firing ones between any two */
  long stiff_step;   /* attempted steps before the first firing of that run */
  long stiff_detected_step; /* attempted steps when stiffness was detected */
  double t_stiff;    /* time of the detection                          */
  int status;        /* SFX_OK or an error code                        */
  double t_fail;     /* time of the failure (status != SFX_OK)         */
  double h_last;     /* last step size                                 */
} sfx_stats;

/* Integrate from x0 at grid[0] to grid[n_grid - 1], the inputs u (nu values, may be
 * NULL when nu = 0) held over the call: a host that changes them calls again from the
 * state it has reached (e.g. once per communication step).
 *
 * X   (n_grid x 2 ny, row-major): the state at every grid time (dense output,
 *     projected when opt->project_samples and the model has a projection);
 * LAM (n_grid x nlam, row-major, may be NULL when nlam = 0): the multipliers
 *     at every grid time from one extra evaluation of ode.
 * RAW (n_grid x 2, row-major, may be NULL): with sample projection, max|g| of
 *     each sample before its projection and max|G yd + g_t| before its
 *     velocity step (after the position step); untouched otherwise.
 * work: at least 14 * 2 ny doubles.
 * Returns stats->status. */
int sfx_dopri5(const sfx_model* m, const double* x0, const double* u, const double* p, const double* ab,
               const double* grid, long n_grid, const sfx_options* opt,
               double* X, double* LAM, double* RAW, double* work, sfx_stats* stats);

#ifdef __cplusplus
}
#endif

#endif /* SFX_DOPRI5_H */
