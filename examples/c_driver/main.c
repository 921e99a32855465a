/* Plain-C use of the code `symflex generate` writes: evaluate the mass matrix
 * M(y, t, u, p) and the right-hand side h(y, yd, t, u, p) of
 *
 *     M(y) ydd = h(y, yd, t, u)       (a tree: no constraints; u the inputs)
 *
 * and solve for the accelerations ydd by a Cholesky factorisation of M.
 *
 * Build (see Makefile; MODEL names the generated model, DIR its directory):
 *     gcc -O2 -Wall -I$(DIR) -include $(MODEL).h -include $(MODEL)_data.h \
 *         -DMODEL=$(MODEL) main.c $(DIR)/$(MODEL).c -o driver -lm
 * Run:
 *     ./driver t y_1 .. y_ny yd_1 .. yd_ny      (default parameters p, inputs at their start values)
 *     ./driver                                  (a built-in state)
 * Prints three lines, "M" (row-major, dense), "h" and "ydd", values %.17g.
 * Exit status: 0 success, 1 evaluation or factorisation failed, 2 usage error.
 */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>

#ifndef MODEL
#error "compile with -DMODEL=<name> and -include <name>.h -include <name>_data.h"
#endif

#define CAT2(a, b) a##b
#define CAT(a, b) CAT2(a, b)
#define FN_M CAT(MODEL, _M)
#define FN_H CAT(MODEL, _h)

typedef int (*eval_t)(const casadi_real** arg, casadi_real** res, casadi_int* iw, casadi_real* w, int mem);
typedef int (*work_t)(casadi_int* sz_arg, casadi_int* sz_res, casadi_int* sz_iw, casadi_int* sz_w);

/* Call a generated function with its own work arrays; returns 0 on success. */
static int call(eval_t eval, work_t work, int (*checkout)(void), void (*release)(int),
                const casadi_real** inputs, int n_in, casadi_real* output) {
  casadi_int sz_arg, sz_res, sz_iw, sz_w;
  if (work(&sz_arg, &sz_res, &sz_iw, &sz_w)) return 1;
  const casadi_real** arg = calloc((size_t)(sz_arg > n_in ? sz_arg : n_in), sizeof *arg);
  casadi_real** res = calloc((size_t)(sz_res > 1 ? sz_res : 1), sizeof *res);
  casadi_int* iw = calloc((size_t)(sz_iw > 0 ? sz_iw : 1), sizeof *iw);
  casadi_real* w = calloc((size_t)(sz_w > 0 ? sz_w : 1), sizeof *w);
  int status = 1;
  if (arg && res && iw && w) {
    for (int i = 0; i < n_in; ++i) arg[i] = inputs[i];
    res[0] = output;
    int mem = checkout();
    status = eval(arg, res, iw, w, mem);
    release(mem);
  }
  free(arg); free(res); free(iw); free(w);
  return status;
}

/* Scatter a CasADi compressed-column result into a dense row-major matrix.
 * The pattern is {nrow, ncol, colind[ncol+1], row[nnz]}, or {nrow, ncol, 1}
 * for a dense matrix (a real colind starts with 0, so the 1 is unambiguous). */
static void densify(const casadi_int* sp, const casadi_real* nz, double* dense) {
  casadi_int nrow = sp[0], ncol = sp[1];
  if (sp[2] == 1) {
    for (casadi_int c = 0; c < ncol; ++c)
      for (casadi_int r = 0; r < nrow; ++r) dense[r * ncol + c] = nz[c * nrow + r];
    return;
  }
  const casadi_int* colind = sp + 2;
  const casadi_int* row = sp + 2 + ncol + 1;
  for (casadi_int k = 0; k < nrow * ncol; ++k) dense[k] = 0.0;
  for (casadi_int c = 0; c < ncol; ++c)
    for (casadi_int k = colind[c]; k < colind[c + 1]; ++k) dense[row[k] * ncol + c] = nz[k];
}

/* Solve M x = b in place for symmetric positive definite M (Cholesky, M overwritten). */
static int cholesky_solve(int n, double* M, double* b) {
  for (int j = 0; j < n; ++j) {
    double d = M[j * n + j];
    for (int k = 0; k < j; ++k) d -= M[j * n + k] * M[j * n + k];
    if (!(d > 0.0)) return 1;  /* not positive definite */
    M[j * n + j] = sqrt(d);
    for (int i = j + 1; i < n; ++i) {
      double s = M[i * n + j];
      for (int k = 0; k < j; ++k) s -= M[i * n + k] * M[j * n + k];
      M[i * n + j] = s / M[j * n + j];
    }
  }
  for (int i = 0; i < n; ++i) {          /* L z = b */
    for (int k = 0; k < i; ++k) b[i] -= M[i * n + k] * b[k];
    b[i] /= M[i * n + i];
  }
  for (int i = n - 1; i >= 0; --i) {     /* L^T x = z */
    for (int k = i + 1; k < n; ++k) b[i] -= M[k * n + i] * b[k];
    b[i] /= M[i * n + i];
  }
  return 0;
}

static void print_line(const char* name, const double* v, int n) {
  printf("%s", name);
  for (int i = 0; i < n; ++i) printf(" %.17g", v[i]);
  printf("\n");
}

int main(int argc, char** argv) {
  const casadi_int* sp_y = CAT(FN_M, _sparsity_in)(0);
  const int ny = (int)sp_y[0];
  if (argc != 1 && argc != 2 + 2 * ny) {
    fprintf(stderr, "usage: %s [t y_1 .. y_%d yd_1 .. yd_%d]\n", argv[0], ny, ny);
    return 2;
  }
  double t = 0.0;
  double* y = malloc((size_t)ny * sizeof *y);
  double* yd = malloc((size_t)ny * sizeof *yd);
  double* M = malloc((size_t)ny * ny * sizeof *M);
  double* M_nz = malloc((size_t)ny * ny * sizeof *M_nz);
  double* h = malloc((size_t)ny * sizeof *h);
  double* ydd = malloc((size_t)ny * sizeof *ydd);
  double* L = malloc((size_t)ny * ny * sizeof *L);
  if (!y || !yd || !M || !M_nz || !h || !ydd || !L) return 1;
  for (int i = 0; i < ny; ++i) {  /* the built-in state: small, distinct values */
    y[i] = 0.1 * (i + 1);
    yd[i] = -0.05 * (i + 1);
  }
  if (argc > 1) {
    char* end;
    for (int i = 0; i < 1 + 2 * ny; ++i) {
      double v = strtod(argv[1 + i], &end);
      if (*end != '\0' || end == argv[1 + i]) {
        fprintf(stderr, "%s: not a number: '%s'\n", argv[0], argv[1 + i]);
        return 2;
      }
      if (i == 0) t = v; else if (i <= ny) y[i - 1] = v; else yd[i - 1 - ny] = v;
    }
  }
  const double* p = CAT(MODEL, _p_default);
  const double* u = CAT(MODEL, _u_start);                 /* the inputs u (none: an unused entry) */

  const casadi_real* in_M[4] = {y, &t, u, p};             /* M(y, t, u, p) */
  const casadi_real* in_h[5] = {y, yd, &t, u, p};         /* h(y, yd, t, u, p) */
  if (call(FN_M, CAT(FN_M, _work), CAT(FN_M, _checkout), CAT(FN_M, _release), in_M, 4, M_nz) ||
      call(FN_H, CAT(FN_H, _work), CAT(FN_H, _checkout), CAT(FN_H, _release), in_h, 5, h)) {
    fprintf(stderr, "%s: evaluation failed\n", argv[0]);
    return 1;
  }
  densify(CAT(FN_M, _sparsity_out)(0), M_nz, M);
  for (int k = 0; k < ny * ny; ++k) L[k] = M[k];
  for (int i = 0; i < ny; ++i) ydd[i] = h[i];
  if (cholesky_solve(ny, L, ydd)) {
    fprintf(stderr, "%s: the mass matrix is not positive definite\n", argv[0]);
    return 1;
  }
  print_line("M", M, ny * ny);
  print_line("h", h, ny);
  print_line("ydd", ydd, ny);
  free(y); free(yd); free(M); free(M_nz); free(h); free(ydd); free(L);
  return 0;
}
