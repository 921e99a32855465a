/* symflex: explicit Dormand-Prince 5(4) integrator for generated models.
 * See sfx_dopri5.h for the interface and the references. */
#include <math.h>
#include <string.h>
#include "sfx_dopri5.h"

/* The Dormand-Prince 5(4) pair (Hairer, Norsett, Wanner, Table II.5.2). */
static const double C2 = 1.0 / 5.0, C3 = 3.0 / 10.0, C4 = 4.0 / 5.0, C5 = 8.0 / 9.0;
static const double A21 = 1.0 / 5.0;
static const double A31 = 3.0 / 40.0, A32 = 9.0 / 40.0;
static const double A41 = 44.0 / 45.0, A42 = -56.0 / 15.0, A43 = 32.0 / 9.0;
static const double A51 = 19372.0 / 6561.0, A52 = -25360.0 / 2187.0, A53 = 64448.0 / 6561.0,
                    A54 = -212.0 / 729.0;
static const double A61 = 9017.0 / 3168.0, A62 = -355.0 / 33.0, A63 = 46732.0 / 5247.0,
                    A64 = 49.0 / 176.0, A65 = -5103.0 / 18656.0;
/* 5th-order weights (= the last stage's row: FSAL). */
static const double A71 = 35.0 / 384.0, A73 = 500.0 / 1113.0, A74 = 125.0 / 192.0,
                    A75 = -2187.0 / 6784.0, A76 = 11.0 / 84.0;
/* b - b_hat: the local error estimate of the embedded 4th-order solution. */
static const double E1 = 71.0 / 57600.0, E3 = -71.0 / 16695.0, E4 = 71.0 / 1920.0,
                    E5 = -17253.0 / 339200.0, E6 = 22.0 / 525.0, E7 = -1.0 / 40.0;
/* Continuous extension of order 4 (Hairer's dense output of DOPRI5). */
static const double D1 = -12715105075.0 / 11282082432.0, D3 = 87487479700.0 / 32700410799.0,
                    D4 = -10690763975.0 / 1880347072.0, D5 = 701980252875.0 / 199316789632.0,
                    D6 = -1453857185.0 / 822651844.0, D7 = 69997945.0 / 29380423.0;

/* Step-size control: safety factor, bounds on h_new / h, PI exponent. */
static const double SAFE = 0.9, FAC_MIN = 0.2, FAC_MAX = 10.0, BETA = 0.04;
/* Stiffness test: h |lambda| estimate above the stability boundary on the real axis;
 * stiff after STIFF_RUN firings with fewer than NONSTIFF_RESET quiet steps between
 * any two (Hairer's DOPRI5: 15 and 6). */
static const double STIFF_BOUND = 3.25;
enum { STIFF_RUN = 15, NONSTIFF_RESET = 6 };

static int eval_ode(const sfx_model* m, const double* x, double t, const double* p, const double* ab,
                    double* xdot, double* lam) {
  const double* arg[5] = {x, &t, m->u, p, ab};
  double* res[2] = {xdot, lam};
  return m->ode(arg, res, m->iw, m->w, 0);
}

/* Newton on g(y, t) = 0 with the model's minimum-norm step, then the
 * velocity projection (when G yd + g_t is not already at round-off);
 * *moved: whether x changed; raw (2 doubles, or NULL): max|g| before the
 * projection and max|G yd + g_t| before the velocity step. tmp: ny doubles. */
static int project(const sfx_model* m, double* x, double t, const double* p, const sfx_options* o,
                   sfx_stats* s, double* tmp, int* moved, double* raw) {
  const int ny = m->ny;
  double* y = x;
  double* yd = x + ny;
  double gmax = 0.0, gdmax = 0.0, ydmax = 0.0;
  int it;
  *moved = 0;
  for (it = 0;; ++it) {
    const double* arg[4] = {y, &t, m->u, p};
    double* res[2] = {tmp, &gmax};
    if (m->proj_pos(arg, res, m->iw, m->w, 0)) return SFX_MODEL_ERROR;
    s->n_proj_pos++;
    if (it == 0 && gmax > s->proj_max_g) s->proj_max_g = gmax;
    if (it == 0 && raw) raw[0] = gmax;
    if (!isfinite(gmax)) return SFX_NOT_FINITE;
    if (gmax <= o->proj_tol) break;
    if (it == o->proj_maxit) return SFX_PROJECTION;
    memcpy(y, tmp, sizeof(double) * ny);
    *moved = 1;
  }
  if (it > s->proj_max_iter) s->proj_max_iter = it;
  {
    const double* arg[5] = {y, yd, &t, m->u, p};
    double* res[2] = {tmp, &gdmax};
    if (m->proj_vel(arg, res, m->iw, m->w, 0)) return SFX_MODEL_ERROR;
    s->n_proj_vel++;
    if (raw) raw[1] = gdmax;
    for (int i = 0; i < ny; ++i) ydmax = fmax(ydmax, fabs(yd[i]));
    /* The velocity constraint is linear in yd: one step is exact. Skip it at
     * round-off level so that an untouched state keeps its derivative. */
    if (*moved || gdmax > o->proj_tol * (1.0 + ydmax)) {
      memcpy(yd, tmp, sizeof(double) * ny);
      *moved = 1;
    }
  }
  return SFX_OK;
}

/* RMS norm of e_i / (atol + rtol max(|a_i|, |b_i|)). */
static double scaled_norm(int n, const double* e, const double* a, const double* b, double rtol,
                          double atol) {
  double sum = 0.0;
  for (int i = 0; i < n; ++i) {
    double sk = atol + rtol * fmax(fabs(a[i]), fabs(b[i]));
    double r = e[i] / sk;
    sum += r * r;
  }
  return sqrt(sum / n);
}

/* First step (Hairer, Norsett, Wanner, section II.4): from |f|, |x| and a
 * difference quotient of f along an explicit Euler step; one evaluation. */
static int initial_step(const sfx_model* m, int nx, double t, const double* x, const double* k1,
                        const double* p, const double* ab, const sfx_options* o, double hmax,
                        double* x1, double* k2, sfx_stats* s, double* h_out) {
  double dnf = scaled_norm(nx, k1, x, x, o->rtol, o->atol);
  double dny = scaled_norm(nx, x, x, x, o->rtol, o->atol);
  double h = (dnf <= 1e-5 || dny <= 1e-5) ? 1e-6 : 0.01 * dny / dnf;
  h = fmin(h, hmax);
  for (int i = 0; i < nx; ++i) x1[i] = x[i] + h * k1[i];
  if (eval_ode(m, x1, t + h, p, ab, k2, NULL)) return SFX_MODEL_ERROR;
  s->n_ode++;
  for (int i = 0; i < nx; ++i) x1[i] = k2[i] - k1[i];
  double der2 = scaled_norm(nx, x1, x, x, o->rtol, o->atol) / h;
  double der12 = fmax(fabs(der2), dnf);
  double h1 = der12 <= 1e-15 ? fmax(1e-6, h * 1e-3) : pow(0.01 / der12, 0.2);
  *h_out = fmin(fmin(100.0 * h, h1), hmax);
  return isfinite(*h_out) ? SFX_OK : SFX_NOT_FINITE;
}

static int fail(sfx_stats* s, int status, double t) {
  s->status = status;
  s->t_fail = t;
  return status;
}

int sfx_dopri5(const sfx_model* model, const double* x0, const double* u, const double* p, const double* ab,
               const double* grid, long n_grid, const sfx_options* o, double* X, double* LAM,
               double* RAW, double* work, sfx_stats* s) {
  /* The model functions read the inputs, held over the call, from the model. */
  sfx_model held = *model;
  held.u = u;
  const sfx_model* m = &held;
  const int nx = 2 * m->ny, nlam = m->nlam;
  const int has_proj = m->proj_pos != NULL && m->proj_vel != NULL;
  double *k1 = work, *k2 = k1 + nx, *k3 = k2 + nx, *k4 = k3 + nx, *k5 = k4 + nx, *k6 = k5 + nx,
         *k7 = k6 + nx, *x = k7 + nx, *xnew = x + nx, *xs = xnew + nx, *r3 = xs + nx, *r4 = r3 + nx,
         *r5 = r4 + nx, *tmp = r5 + nx;
  memset(s, 0, sizeof(*s));
  if (n_grid < 2 || !(o->rtol > 0.0) || !(o->atol > 0.0)) return fail(s, SFX_BAD_INPUT, grid[0]);
  for (long j = 1; j < n_grid; ++j)
    if (!(grid[j] > grid[j - 1])) return fail(s, SFX_BAD_INPUT, grid[j]);

  const double t_end = grid[n_grid - 1];
  const double hmax = o->hmax > 0.0 ? fmin(o->hmax, t_end - grid[0]) : t_end - grid[0];
  double t = grid[0], h, facold = 1e-4;
  int last_rejected = 0, n_nonfinite = 0, stiff_run = 0, nonstiff_run = 0, status;
  long run_start = 0; /* attempted steps before the first firing of the current run */

  memcpy(x, x0, sizeof(double) * nx);
  if (has_proj && o->project_samples) {
    /* x0 should be consistent already; projecting it records its residuals and removes round-off. */
    int moved;
    if ((status = project(m, x, t, p, o, s, tmp, &moved, RAW))) return fail(s, status, t);
  }
  memcpy(X, x, sizeof(double) * nx);
  if (eval_ode(m, x, t, p, ab, k1, nlam ? LAM : NULL)) return fail(s, SFX_MODEL_ERROR, t);
  s->n_ode++;
  /* A singular M (or G M^-1 G^T) at the start: no step can succeed. */
  for (int i = 0; i < nx; ++i)
    if (!isfinite(k1[i])) return fail(s, SFX_NOT_FINITE, t);
  if (o->h0 > 0.0) {
    h = fmin(o->h0, hmax);
  } else if ((status = initial_step(m, nx, t, x, k1, p, ab, o, hmax, xnew, k2, s, &h))) {
    return fail(s, status, t);
  }

  long j = 1; /* next output sample */
  while (j < n_grid) {
    if (s->n_steps >= o->max_steps) return fail(s, SFX_MAX_STEPS, t);
    if (h < 16.0 * 2.220446049250313e-16 * fmax(fabs(t), 1.0)) return fail(s, SFX_STEP_TOO_SMALL, t);
    /* Land on t_end exactly; stretch a step that would leave a sliver. */
    if (t + 1.01 * h >= t_end) h = t_end - t;
    const double t_new = (t + h >= t_end) ? t_end : t + h;
    s->n_steps++;

    /* The six new stages; k7 at the 5th-order solution (first same as last). */
#define STAGE(dst, tc, expr)                                              \
  for (int i = 0; i < nx; ++i) xs[i] = x[i] + h * (expr);                 \
  if (eval_ode(m, xs, t + (tc) * h, p, ab, dst, NULL)) return fail(s, SFX_MODEL_ERROR, t);
    STAGE(k2, C2, A21 * k1[i])
    STAGE(k3, C3, A31 * k1[i] + A32 * k2[i])
    STAGE(k4, C4, A41 * k1[i] + A42 * k2[i] + A43 * k3[i])
    STAGE(k5, C5, A51 * k1[i] + A52 * k2[i] + A53 * k3[i] + A54 * k4[i])
    /* xs keeps the 6th stage's argument for the stiffness test. */
    STAGE(k6, 1.0, A61 * k1[i] + A62 * k2[i] + A63 * k3[i] + A64 * k4[i] + A65 * k5[i])
#undef STAGE
    for (int i = 0; i < nx; ++i)
      xnew[i] = x[i] + h * (A71 * k1[i] + A73 * k3[i] + A74 * k4[i] + A75 * k5[i] + A76 * k6[i]);
    if (eval_ode(m, xnew, t_new, p, ab, k7, NULL)) return fail(s, SFX_MODEL_ERROR, t);
    s->n_ode += 6;

    for (int i = 0; i < nx; ++i)
      tmp[i] = h * (E1 * k1[i] + E3 * k3[i] + E4 * k4[i] + E5 * k5[i] + E6 * k6[i] + E7 * k7[i]);
    const double err = scaled_norm(nx, tmp, x, xnew, o->rtol, o->atol);

    if (!isfinite(err)) {
      /* An overflowing stage: retry with a much smaller step, but stop if it keeps happening. */
      if (++n_nonfinite > 10) return fail(s, SFX_NOT_FINITE, t);
      s->n_rejected++;
      h *= 0.1;
      last_rejected = 1;
      continue;
    }
    n_nonfinite = 0;
    const double fac11 = pow(err, 0.2 - BETA * 0.75);
    if (err > 1.0) {
      s->n_rejected++;
      h /= fmin(1.0 / FAC_MIN, fac11 / SAFE);
      last_rejected = 1;
      continue;
    }

    /* Accepted. Stiffness test: h |lambda| ~ h |k7 - k6| / |xnew - xs|. */
    s->n_accepted++;
    {
      double num = 0.0, den = 0.0;
      for (int i = 0; i < nx; ++i) {
        num += (k7[i] - k6[i]) * (k7[i] - k6[i]);
        den += (xnew[i] - xs[i]) * (xnew[i] - xs[i]);
      }
      if (den > 0.0 && h * sqrt(num / den) > STIFF_BOUND) {
        s->n_stiff++;
        nonstiff_run = 0;
        if (stiff_run == 0) run_start = s->n_steps - 1;
        if (++stiff_run >= STIFF_RUN && !s->stiff) {
          s->stiff = 1;
          s->stiff_step = run_start;
          s->stiff_detected_step = s->n_steps;
          s->t_stiff = t_new;
          /* Hairer's DOPRI5 stops here too: on a stiff problem the step stays
           * at the stability boundary whatever the tolerance, so going on only
           * burns steps (and max_steps is reached hours later). */
          s->h_last = h;
          if (o->stop_stiff) return fail(s, SFX_STIFF, t_new);
        }
      } else if (++nonstiff_run >= NONSTIFF_RESET) {
        stiff_run = 0;
      }
    }

    /* Dense output on [t, t_new]: x(t + th h) = x + th (r2 + (1-th) (r3 + th (r4 + (1-th) r5))). */
    if (grid[j] <= t_new) {
      for (int i = 0; i < nx; ++i) {
        const double r2 = xnew[i] - x[i];
        r3[i] = h * k1[i] - r2;
        r4[i] = r2 - h * k7[i] - r3[i];
        r5[i] = h * (D1 * k1[i] + D3 * k3[i] + D4 * k4[i] + D5 * k5[i] + D6 * k6[i] + D7 * k7[i]);
      }
      for (; j < n_grid && grid[j] <= t_new; ++j) {
        double* row = X + j * nx;
        const double th = (grid[j] - t) / h, th1 = 1.0 - th;
        if (grid[j] == t_new) {
          memcpy(row, xnew, sizeof(double) * nx);
        } else {
          for (int i = 0; i < nx; ++i)
            row[i] = x[i] + th * ((xnew[i] - x[i]) + th1 * (r3[i] + th * (r4[i] + th1 * r5[i])));
        }
        int moved;
        if (has_proj && o->project_samples &&
            (status = project(m, row, grid[j], p, o, s, tmp, &moved, RAW ? RAW + 2 * j : NULL)))
          return fail(s, status, grid[j]);
        if (nlam) {
          if (eval_ode(m, row, grid[j], p, ab, tmp, LAM + j * nlam)) return fail(s, SFX_MODEL_ERROR, t);
          s->n_ode_samples++;
        }
      }
    }

    /* Back onto the constraints; a moved state needs its own derivative. */
    if (has_proj && o->project_steps) {
      int moved;
      if ((status = project(m, xnew, t_new, p, o, s, tmp, &moved, NULL))) return fail(s, status, t_new);
      if (moved) {
        if (eval_ode(m, xnew, t_new, p, ab, k7, NULL)) return fail(s, SFX_MODEL_ERROR, t_new);
        s->n_ode++;
      }
    }
    memcpy(x, xnew, sizeof(double) * nx);
    memcpy(k1, k7, sizeof(double) * nx);
    t = t_new;

    /* PI step-size control (Hairer's DOPRI5 defaults). */
    double fac = fac11 / pow(facold, BETA);
    fac = fmax(1.0 / FAC_MAX, fmin(1.0 / FAC_MIN, fac / SAFE));
    double h_new = h / fac;
    facold = fmax(err, 1e-4);
    if (last_rejected) h_new = fmin(h_new, h);
    last_rejected = 0;
    s->h_last = h;
    h = fmin(h_new, hmax);
  }
  s->status = SFX_OK;
  return SFX_OK;
}
