/* A whole simulation in plain C with the integrator `symflex generate` writes:
 * Dormand-Prince 5(4) (sfx_dopri5.c) bound to the model's right-hand side
 *
 *     xdot = (yd, ydd),   M ydd = h + G^T lam,   G ydd = -(gamma + 2 alpha gdot + beta^2 g)
 *
 * and, with constraints, the projection of every step onto g = 0, G yd + g_t = 0.
 * The same C runs inside Python as symflex.simulate.simulate(..., integrator="dopri5").
 *
 * Build (see Makefile; MODEL names the generated model, DIR its directory):
 *     gcc -O2 -Wall -I$(DIR) -include $(MODEL)_simulate.h -include $(MODEL)_data.h -DMODEL=$(MODEL) \
 *         simulate.c $(DIR)/$(MODEL)_simulate.c $(DIR)/$(MODEL)_sim.c $(DIR)/sfx_dopri5.c -o sim -lm
 * Run:
 *     ./sim t_end n_out rtol y_1 .. y_ny yd_1 .. yd_ny
 * The initial state must be consistent with the constraints (for a closed
 * loop: assembled and with compatible speeds; symflex simulate --json prints
 * one as "final", or use symflex.simulate.consistent_initial_values).
 * Prints n_out lines "t y_1 .. y_ny yd_1 .. yd_ny" (%.17g), then one line
 * "stats steps rejected rhs_evals" on stderr.
 * Exit status: 0 success, 1 integration failed (status on stderr), 2 usage error.
 */
#include <stdio.h>
#include <stdlib.h>

#ifndef SFX_STOP_STIFF
#define SFX_STOP_STIFF 1 /* stop at the stiffness test's verdict (the library's default) */
#endif

#ifndef MODEL
#error "compile with -DMODEL=<name> and -include <name>_simulate.h -include <name>_data.h"
#endif

#define CAT2(a, b) a##b
#define CAT(a, b) CAT2(a, b)
#define SIMULATE CAT(MODEL, _simulate)
#define NY CAT(MODEL_UP, _SIM_NY)

int main(int argc, char** argv) {
  enum { ny = CAT(MODEL_UP, _SIM_NY), nlam = CAT(MODEL_UP, _SIM_NLAM) };
  if (argc != 4 + 2 * ny) {
    fprintf(stderr, "usage: %s t_end n_out rtol y_1 .. y_%d yd_1 .. yd_%d\n", argv[0], ny, ny);
    return 2;
  }
  double t_end = atof(argv[1]), rtol = atof(argv[3]);
  long n_out = atol(argv[2]);
  if (!(t_end > 0.0) || n_out < 2 || !(rtol > 0.0)) {
    fprintf(stderr, "%s: need t_end > 0, n_out >= 2, rtol > 0\n", argv[0]);
    return 2;
  }
  double x0[2 * ny], ab[2] = {10.0, 10.0}; /* Baumgarte rates, as symflex.simulate's default */
  for (int i = 0; i < 2 * ny; ++i) x0[i] = atof(argv[4 + i]);
  double* grid = malloc(sizeof(double) * n_out);
  double* X = malloc(sizeof(double) * n_out * 2 * ny);
  double* LAM = malloc(sizeof(double) * n_out * (nlam > 0 ? nlam : 1));
  double* work = malloc(sizeof(double) * CAT(MODEL_UP, _SIM_WORK));
  double* w = malloc(sizeof(double) * (CAT(MODEL_UP, _SIM_SZ_W) + 1));
  sfx_int* iw = malloc(sizeof(sfx_int) * (CAT(MODEL_UP, _SIM_SZ_IW) + 1));
  if (!grid || !X || !LAM || !work || !w || !iw) return 1;
  /* As numpy.linspace(0, t_end, n_out): j * step, the last point exactly t_end. */
  const double step = t_end / (double)(n_out - 1);
  for (long j = 0; j < n_out; ++j) grid[j] = (double)j * step;
  grid[n_out - 1] = t_end;
  /* rtol, atol = rtol / 100, no step limit but 10^7, projection to 1e-12 in at most 8 Newton steps,
   * stop when the stiffness test detects stiffness (status SFX_STIFF: use IDAS; build with
   * -DSFX_STOP_STIFF=0 to run on regardless) */
  sfx_options opt = {rtol, 1e-2 * rtol, 0.0, 0.0, 10000000L, 1, 1, 1e-12, 8, SFX_STOP_STIFF};
  sfx_stats stats;
  /* RAW = NULL: the residuals of the samples before their projection are not needed here. */
  /* The inputs u held at their start values over the run (see closed_loop.c for inputs set from C). */
  int status = SIMULATE(x0, CAT(MODEL, _u_start), CAT(MODEL, _p_default), ab, grid, n_out, &opt, X, LAM, NULL, work,
                        w, iw, &stats);
  if (status != SFX_OK) {
    fprintf(stderr, "%s: integration failed, status %d at t = %.9g\n", argv[0], status, stats.t_fail);
    return 1;
  }
  for (long j = 0; j < n_out; ++j) {
    printf("%.17g", grid[j]);
    for (int i = 0; i < 2 * ny; ++i) printf(" %.17g", X[j * 2 * ny + i]);
    printf("\n");
  }
  fprintf(stderr, "stats %ld %ld %ld\n", stats.n_accepted, stats.n_rejected, stats.n_ode);
  free(grid); free(X); free(LAM); free(work); free(w); free(iw);
  return 0;
}
