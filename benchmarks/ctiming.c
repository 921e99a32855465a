/* The benchmarks' one C timing harness: seconds per call of one CasADi-generated function.

   usage: ctiming LIBRARY FUNCTION INPUTS BATCH_S BATCHES

   LIBRARY   a shared library with CasADi's C API for FUNCTION (FUNCTION, FUNCTION_work,
             FUNCTION_n_in, FUNCTION_n_out, FUNCTION_sparsity_in, FUNCTION_sparsity_out)
   INPUTS    a file of native doubles: the nonzeros of every input, in input order
   BATCH_S   the least duration of one timed batch, seconds
   BATCHES   the number of timed batches

   Method: one call, then warm-up batches of n = 1, 2, 4, ... calls until one batch takes at
   least BATCH_S (caches, branch predictors and the CPU clock settle while n is found); then
   BATCHES batches of that n calls. The clock is the calling thread's CPU time
   (clock_gettime(CLOCK_THREAD_CPUTIME_ID)): on a machine shared with other work the time this
   process spends descheduled does not count, so the figure is the cost of the evaluation. Prints
   "median min n value": the median and the smallest batch time divided by n, n, and the first
   nonzero of the first output (what the call computed, for checking the inputs).

   The inputs are the same at every call and the outputs are not fed back: a perturbation of the
   state could make subnormal numbers and change the cost being measured. The function is called
   through a pointer from dlsym, so the compiler can neither inline nor drop the calls. */
#include <dlfcn.h>
#include <stdio.h>
#include <stdlib.h>
#include <time.h>

typedef double casadi_real;
typedef long long int casadi_int;
typedef int (*eval_t)(const casadi_real**, casadi_real**, casadi_int*, casadi_real*, int);
typedef int (*work_t)(casadi_int*, casadi_int*, casadi_int*, casadi_int*);
typedef const casadi_int* (*sparsity_t)(casadi_int);
typedef casadi_int (*count_t)(void);

static double now(void) {
  struct timespec ts;
  clock_gettime(CLOCK_THREAD_CPUTIME_ID, &ts);
  return ts.tv_sec + 1e-9 * ts.tv_nsec;
}

static int by_value(const void* a, const void* b) {
  double d = *(const double*)a - *(const double*)b;
  return (d > 0) - (d < 0);
}

static void* symbol(void* lib, const char* fn, const char* suffix) {
  char name[512];
  snprintf(name, sizeof name, "%s%s", fn, suffix);
  void* s = dlsym(lib, name);
  if (!s) { fprintf(stderr, "ctiming: %s has no symbol %s\n", fn, name); exit(2); }
  return s;
}

/* Nonzeros of a CasADi compressed column sparsity {nrow, ncol, colind..., row...};
   {nrow, ncol, 1} marks a dense pattern. */
static casadi_int nnz(const casadi_int* sp) { return sp[2] == 1 ? sp[0] * sp[1] : sp[2 + sp[1]]; }

static double batch(eval_t f, const casadi_real** arg, casadi_real** res, casadi_int* iw, casadi_real* w,
                    long n) {
  double t0 = now();
  for (long i = 0; i < n; ++i) f(arg, res, iw, w, 0);
  return now() - t0;
}

int main(int argc, char** argv) {
  if (argc != 6) {
    fprintf(stderr, "usage: ctiming LIBRARY FUNCTION INPUTS BATCH_S BATCHES\n");
    return 2;
  }
  void* lib = dlopen(argv[1], RTLD_NOW);
  if (!lib) { fprintf(stderr, "ctiming: %s\n", dlerror()); return 2; }
  const char* fn = argv[2];
  double batch_s = atof(argv[4]);
  int batches = atoi(argv[5]);
  if (batch_s <= 0 || batches < 1) { fprintf(stderr, "ctiming: BATCH_S > 0 and BATCHES >= 1\n"); return 2; }

  eval_t f = (eval_t)symbol(lib, fn, "");
  sparsity_t sp_in = (sparsity_t)symbol(lib, fn, "_sparsity_in");
  sparsity_t sp_out = (sparsity_t)symbol(lib, fn, "_sparsity_out");
  casadi_int n_in = ((count_t)symbol(lib, fn, "_n_in"))();
  casadi_int n_out = ((count_t)symbol(lib, fn, "_n_out"))();
  casadi_int sz_arg, sz_res, sz_iw, sz_w;
  ((work_t)symbol(lib, fn, "_work"))(&sz_arg, &sz_res, &sz_iw, &sz_w);

  const casadi_real** arg = calloc(sz_arg + 1, sizeof *arg);
  casadi_real** res = calloc(sz_res + 1, sizeof *res);
  casadi_int* iw = calloc(sz_iw + 1, sizeof *iw);
  casadi_real* w = calloc(sz_w + 1, sizeof *w);
  FILE* in = fopen(argv[3], "rb");
  if (!in) { fprintf(stderr, "ctiming: cannot open %s\n", argv[3]); return 2; }
  for (casadi_int i = 0; i < n_in; ++i) {
    casadi_int k = nnz(sp_in(i));
    casadi_real* a = calloc(k + 1, sizeof *a);
    if ((casadi_int)fread(a, sizeof *a, k, in) != k) {
      fprintf(stderr, "ctiming: %s: fewer values than the %lld nonzeros of input %lld\n", argv[3], k, i);
      return 2;
    }
    arg[i] = a;
  }
  double extra;
  if (fread(&extra, sizeof extra, 1, in) == 1) {
    fprintf(stderr, "ctiming: %s: more values than the inputs of %s take\n", argv[3], fn);
    return 2;
  }
  fclose(in);
  for (casadi_int i = 0; i < n_out; ++i) res[i] = calloc(nnz(sp_out(i)) + 1, sizeof(casadi_real));

  if (f(arg, res, iw, w, 0) != 0) { fprintf(stderr, "ctiming: %s returned an error\n", fn); return 2; }
  long n = 1;
  while (batch(f, arg, res, iw, w, n) < batch_s) n *= 2;   /* the warm-up */
  double* per = malloc(batches * sizeof *per);
  for (int b = 0; b < batches; ++b) per[b] = batch(f, arg, res, iw, w, n) / n;
  qsort(per, batches, sizeof *per, by_value);
  double median = batches % 2 ? per[batches / 2] : 0.5 * (per[batches / 2 - 1] + per[batches / 2]);
  printf("%.9e %.9e %ld %.17g\n", median, per[0], n, nnz(sp_out(0)) ? res[0][0] : 0.0);
  return 0;
}
