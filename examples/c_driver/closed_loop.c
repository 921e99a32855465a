/* A closed loop in plain C: a PD controller on the double pendulum's shoulder.
 *
 * The model is examples/double_pendulum_torque.toml (a flexible first link, a
 * rigid second link, the input u[0] = the shoulder torque). Every control
 * period dt the controller reads the state x = (y, yd) and sets
 *
 *     u = -Kp (q_shoulder - q_ref) - Kd qd_shoulder,      q_ref = -pi/2 (hanging down),
 *
 * then the generated Dormand-Prince integrator (<name>_simulate, the
 * right-hand side M ydd = h(y, yd, t, u, p)) advances the pendulum over the
 * period with u held. The elbow has no actuator and no damping: its motion
 * dies out only through the coupling with the controlled shoulder.
 *
 * Build (see Makefile, target closed_loop_$(MODEL); the model generated with
 * symflex generate examples/double_pendulum_torque.toml --out DIR):
 *     cc -O2 -Wall -Wextra -Werror -I$(DIR) -include $(MODEL)_simulate.h -include $(MODEL).h \
 *        -include $(MODEL)_data.h -DMODEL=$(MODEL) -DMODEL_UP=$(MODEL_UP) closed_loop.c \
 *        $(DIR)/$(MODEL)_simulate.c $(DIR)/$(MODEL)_sim.c $(DIR)/$(MODEL).c $(DIR)/sfx_dopri5.c -o closed_loop -lm
 * Run:
 *     ./closed_loop t_end Kp Kd dt
 * Prints, every 0.5 s, "t q_shoulder q_elbow qd_shoulder qd_elbow u E" (%.17g; E the
 * mechanical energy, from <name>_energy) and, last, "rest E_rest" (the energy
 * hanging at rest). Exit status: 0 success, 1 a failed evaluation or integration,
 * 2 usage error.
 */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>

#ifndef MODEL
#error "compile with -DMODEL=<name> -DMODEL_UP=<NAME> and -include <name>_simulate.h <name>.h <name>_data.h"
#endif

#define CAT2(a, b) a##b
#define CAT(a, b) CAT2(a, b)
#define SIMULATE CAT(MODEL, _simulate)
#define ENERGY CAT(MODEL, _energy)
enum { NY = CAT(MODEL_UP, _SIM_NY), NU = CAT(MODEL_UP, _NU) };

/* The mechanical energy E(y, yd, t, u, p) from the generated <name>_energy. */
static int energy(const double* y, const double* yd, double t, const double* u, const double* p, double* E) {
  casadi_int sz_arg, sz_res, sz_iw, sz_w;
  if (CAT(ENERGY, _work)(&sz_arg, &sz_res, &sz_iw, &sz_w)) return 1;
  const casadi_real** arg = calloc((size_t)(sz_arg > 5 ? sz_arg : 5), sizeof *arg);
  casadi_real** res = calloc((size_t)(sz_res > 1 ? sz_res : 1), sizeof *res);
  casadi_int* iw = calloc((size_t)(sz_iw > 0 ? sz_iw : 1), sizeof *iw);
  casadi_real* w = calloc((size_t)(sz_w > 0 ? sz_w : 1), sizeof *w);
  int status = 1;
  if (arg && res && iw && w) {
    arg[0] = y; arg[1] = yd; arg[2] = &t; arg[3] = u; arg[4] = p;
    res[0] = E;
    int mem = CAT(ENERGY, _checkout)();
    status = ENERGY(arg, res, iw, w, mem);
    CAT(ENERGY, _release)(mem);
  }
  free(arg); free(res); free(iw); free(w);
  return status;
}

int main(int argc, char** argv) {
  if (argc != 5) {
    fprintf(stderr, "usage: %s t_end Kp Kd dt\n", argv[0]);
    return 2;
  }
  const double t_end = atof(argv[1]), Kp = atof(argv[2]), Kd = atof(argv[3]), dt = atof(argv[4]);
  if (!(t_end > 0.0) || !(Kp >= 0.0) || !(Kd >= 0.0) || !(dt > 0.0) || dt > t_end) {
    fprintf(stderr, "%s: need t_end > 0, Kp >= 0, Kd >= 0, 0 < dt <= t_end\n", argv[0]);
    return 2;
  }
  if (NU < 1) {
    fprintf(stderr, "%s: the model has no input to control\n", argv[0]);
    return 2;
  }
  const double q_ref = -2.0 * atan(1.0);           /* -pi/2: the first link hanging down */
  const double* p = CAT(MODEL, _p_default);
  double u[NU > 0 ? NU : 1];
  for (int i = 0; i < NU; ++i) u[i] = CAT(MODEL, _u_start)[i];
  double x[2 * NY], X[2 * 2 * NY], LAM[2 * (CAT(MODEL_UP, _SIM_NLAM) + 1)];
  for (int i = 0; i < 2 * NY; ++i) x[i] = 0.0;    /* released at rest from the horizontal, undeformed */
  double* work = malloc(sizeof(double) * CAT(MODEL_UP, _SIM_WORK));
  double* w = malloc(sizeof(double) * (CAT(MODEL_UP, _SIM_SZ_W) + 1));
  sfx_int* iw = malloc(sizeof(sfx_int) * (CAT(MODEL_UP, _SIM_SZ_IW) + 1));
  if (!work || !w || !iw) return 1;
  const double ab[2] = {10.0, 10.0};               /* Baumgarte rates (unused: a tree) */
  sfx_options opt = {1e-8, 1e-10, 0.0, 0.0, 1000000L, 1, 1, 1e-12, 8, 1};
  sfx_stats stats;
  const long n_steps = (long)floor(t_end / dt + 0.5), every = (long)floor(0.5 / dt + 0.5);
  double E;
  for (long k = 0; k <= n_steps; ++k) {
    const double t = (double)k * dt;
    u[0] = -Kp * (x[0] - q_ref) - Kd * x[NY];      /* PD on the shoulder: y[0], yd[0] */
    if (k % (every > 0 ? every : 1) == 0 || k == n_steps) {
      if (energy(x, x + NY, t, u, p, &E)) return 1;
      printf("%.17g %.17g %.17g %.17g %.17g %.17g %.17g\n", t, x[0], x[1], x[NY], x[NY + 1], u[0], E);
    }
    if (k == n_steps) break;
    const double grid[2] = {t, t + dt};
    int status = SIMULATE(x, u, p, ab, grid, 2, &opt, X, LAM, NULL, work, w, iw, &stats);
    if (status != SFX_OK) {
      fprintf(stderr, "%s: integration failed, status %d at t = %.9g\n", argv[0], status, stats.t_fail);
      return 1;
    }
    for (int i = 0; i < 2 * NY; ++i) x[i] = X[2 * NY + i];
  }
  double rest[2 * NY];                              /* hanging at rest: the energy the loop must reach */
  for (int i = 0; i < 2 * NY; ++i) rest[i] = 0.0;
  rest[0] = q_ref;
  for (int i = 0; i < NU; ++i) u[i] = 0.0;
  if (energy(rest, rest + NY, t_end, u, p, &E)) return 1;
  printf("rest %.17g\n", E);
  free(work); free(w); free(iw);
  return 0;
}
