"""C code generation, compilation and loading of CasADi functions.

A list of named ``casadi.Function`` objects (mass matrix, forces,
constraints, ...) is exported as one C source and one header through
``casadi.CodeGenerator``, and each function is also saved in CasADi's own
serialised format (``<fn>.casadi``, loadable with ``casadi.Function.load``)
next to them.

Two properties matter for checked-in generated code:

* **Determinism.**  The output depends only on the functions, the file name
  and the options, byte for byte.  CasADi 3.8 writes no time stamp or path;
  the version banner is its only environment-dependent text.  The generator
  runs in a private temporary directory and any occurrence of that
  directory's path is removed, so the output cannot depend on where it was
  produced.  :func:`check_reproducible` regenerates in memory and compares
  with what is on disk.
* **Reproducibility across machines.**  The numbers in the output (the
  default parameters, baked invariants) come from LAPACK and BLAS, whose
  kernels differ by CPU in the last bits.  :func:`same_generated` therefore
  compares the text exactly but every floating literal numerically, to
  :data:`LITERAL_RTOL` (and :data:`LITERAL_ATOL` for values that are ~0);
  a serialised function is compared through the C code CasADi renders from
  it.  ``check_reproducible``, ``symflex generate --check`` and the tests of
  ``generated/`` all use this one rule (:func:`differing_files`).  Numbers
  baked into sympy expressions are another matter: sympy orders and
  simplifies terms by their values, so there the code's shape may change too.
* **Atomicity.**  Everything is rendered in memory first; files are written
  only when all of them could be produced, through
  :func:`symflex.atomic.write_files_atomically`.

Optimisation level
------------------
:func:`compile_shared` picks gcc's level from the source
(:func:`optimisation_flags`): ``-O2`` unless the longest function has more
than :data:`LARGE_FUNCTION_STATEMENTS` statements, then ``-O1
-ftree-vectorize``.  gcc's time on one long straight-line function (the mass
matrix of a large model) grows about as the square of its length (register
allocation and the data-flow passes over its ~1000 simultaneously live
values), and above the threshold -O2 takes 2.5-3x as long as -O1; the
measurements behind the threshold are in ``docs/benchmark_notes.md`` ("The
optimisation level").
"""

from __future__ import annotations

import os
import re
import shutil
import subprocess
import tempfile
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import casadi as ca

from symflex.errors import SymflexError
from symflex.atomic import UMASK, write_files_atomically

__all__ = [
    "DEFAULT_FLAGS",
    "LARGE_FUNCTION_FLAGS",
    "LARGE_FUNCTION_STATEMENTS",
    "GeneratedCode",
    "CompileResult",
    "render_c",
    "generate_c",
    "check_reproducible",
    "differing_files",
    "same_generated",
    "same_text",
    "casadi_banner_version",
    "LITERAL_RTOL",
    "LITERAL_ATOL",
    "compile_shared",
    "default_flags",
    "largest_function_statements",
    "fast_helpers",
    "load_external",
    "optimisation_flags",
]

#: gcc flags of a source whose functions are all short (the usual case; see :func:`default_flags`).
DEFAULT_FLAGS: tuple[str, ...] = ("-O2", "-Wall", "-fPIC", "-shared")

#: Optimisation flags for a source with a function longer than :data:`LARGE_FUNCTION_STATEMENTS`.
#: -O1 for the compile time; -ftree-vectorize because it costs gcc almost nothing there and
#: vectorises CasADi's helper loops (``casadi_mtimes_dense`` in the energy: 10-link chain
#: energy 14.8 us per call at -O1, 8.1 us with it, 7.2 us at -O2).
LARGE_FUNCTION_FLAGS: tuple[str, ...] = ("-O1", "-ftree-vectorize")

#: Statements (semicolons) in the longest function above which :data:`LARGE_FUNCTION_FLAGS`
#: replace -O2. Measured with gcc 12.2 on the flexible chain (docs/benchmark_notes.md; 2 cores
#: at load ~2): up to N = 8 links (15.5k statements in M) -O1 saves 10-40 % of gcc's time (N = 8:
#: 4.2 vs 4.7 s) while M runs up to 30 % slower; from N = 9 (19.3k) on, -O1 compiles 2.3-2.5x
#: faster (N = 9: 3.1 vs 7.2 s, N = 10, 23.7k: 3.9 vs 9.8 s) for an M 16-17 % slower per call.
#: The jump comes from gcc: when pseudo-registers x basic blocks of a function reach 2^26, its
#: register allocator switches to a simplified mode (ira.c, lra_simple_p); at -O1 M's function
#: crosses that between 15.5k and 19.3k statements (the 16.9k of a 10 x 3 chain do not), at -O2
#: it does not by 23.7k. The examples' longest functions have 0.4-2k statements.
LARGE_FUNCTION_STATEMENTS: int = 18_000

# A function body opens with "{" at the end of a line, right after ")" (the parameter list,
# possibly on the line before) and closes with "}" in column 0: the layout of CasADi's output
# and of symflex's own C. Other layouts are undercounted, i.e. compiled at -O2.
_BODY_START = re.compile(rb"\)\s*\{[ \t]*$", re.M)
_BODY_END = re.compile(rb"^\}", re.M)

#: Suffix of the serialised function files.
SERIALIZED_SUFFIX = ".casadi"

#: Relative tolerance of a floating literal in :func:`same_text`. LAPACK/BLAS kernels of
#: different CPUs (OpenBLAS SkylakeX vs Haswell, Sandybridge, Nehalem, Katmai) change the
#: double pendulum's parameters by at most 5e-16 relative; a real change of the model is far
#: above this.
LITERAL_RTOL: float = 1e-12

#: Absolute floor of that comparison, for values that are ~0 (round-off left where a value
#: vanishes; symflex drops such entries below 1e-14 of their array's scale as structural zeros).
LITERAL_ATOL: float = 1e-14

# A numeric literal standing on its own: not part of an identifier (link1, casadi_s0) nor of a
# dotted version (3.8.2); a leading minus belongs to it only where it cannot be a binary
# operator (after a letter, digit, ")" or "]" it is one), so that a value near zero may change
# sign. Captured, so that re.split alternates text and literals.
_LITERAL = re.compile(rb"((?<![\w.)\]])-?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?(?![\w.]))")

# CasADi's banner, the first line of every C file it writes.
_BANNER = re.compile(rb"automatically generated by CasADi (\S+?)\.?\s")


@dataclass(frozen=True)
class GeneratedCode:
    """Paths of one code-generation run.

    Attributes
    ----------
    c_path, h_path : pathlib.Path
        The C source and its header.
    serialized : dict[str, pathlib.Path]
        Function name -> serialised ``.casadi`` file.
    """

    c_path: Path
    h_path: Path
    serialized: dict[str, Path] = field(default_factory=dict)

    @property
    def paths(self) -> list[Path]:
        """All files written, source and header first."""
        return [self.c_path, self.h_path, *self.serialized.values()]


@dataclass(frozen=True)
class CompileResult:
    """Outcome of :func:`compile_shared`.

    Attributes
    ----------
    so_path : pathlib.Path
        The shared library.
    command : tuple[str, ...]
        The compiler command line that was run (with the final output path).
    diagnostics : str
        Everything the compiler printed on stderr (empty when clean).
    """

    so_path: Path
    command: tuple[str, ...]
    diagnostics: str

    @property
    def warnings(self) -> list[str]:
        """The compiler's ``warning:`` lines."""
        return [ln for ln in self.diagnostics.splitlines() if "warning:" in ln]


def _check_identifier(kind: str, name: str) -> None:
    if not (isinstance(name, str) and name.isidentifier() and name.isascii()):
        raise SymflexError(
            f"{kind} name is not a C identifier",
            item=repr(name),
            fix="use ASCII letters, digits and underscores, not starting with a digit",
        )


def _check_functions(functions: Sequence[ca.Function]) -> None:
    if not functions:
        raise SymflexError(
            "no functions to generate", item="functions", fix="pass at least one casadi.Function"
        )
    seen: set[str] = set()
    for f in functions:
        if not isinstance(f, ca.Function):
            raise SymflexError(
                f"expected a casadi.Function, got {type(f).__name__}",
                item="functions",
                fix="build functions with symflex.numeric.make_function",
            )
        _check_identifier("function", f.name())
        if f.name() in seen:
            raise SymflexError(
                "two functions share a name; their C symbols would clash",
                item=f"function '{f.name()}'",
                fix="give every function a distinct name",
            )
        seen.add(f.name())


def render_c(
    functions: Sequence[ca.Function],
    name: str = "symflex_model",
    options: Mapping[str, Any] | None = None,
) -> dict[str, bytes]:
    """Produce the generated files in memory.

    Parameters
    ----------
    functions : sequence of casadi.Function
        Functions to export, in this order.
    name : str
        Stem of ``<name>.c`` and ``<name>.h`` and prefix of internal C symbols.
    options : Mapping, optional
        Extra ``casadi.CodeGenerator`` options; ``with_header`` is always on.

    Returns
    -------
    dict[str, bytes]
        File name -> content: ``<name>.c``, ``<name>.h`` and one
        ``<fn>.casadi`` per function.

    Raises
    ------
    SymflexError
        On invalid names or a function CasADi cannot generate code for.
    """
    _check_identifier("code generator", name)
    _check_functions(functions)
    opts = dict(options or {})
    opts["with_header"] = True
    files: dict[str, bytes] = {}
    with tempfile.TemporaryDirectory(prefix="symflex-codegen-") as tmp:
        try:
            cg = ca.CodeGenerator(name, opts)
            for f in functions:
                cg.add(f)
            cg.generate(tmp + os.sep)
            for f in functions:
                f.save(os.path.join(tmp, f.name() + SERIALIZED_SUFFIX))
        except RuntimeError as exc:
            first = str(exc).strip().splitlines()[-1] if str(exc).strip() else repr(exc)
            raise SymflexError(
                f"CasADi could not generate code: {first}",
                item=f"code generator '{name}'",
                fix="export only SX/MX functions built from supported operations",
            ) from exc
        # CasADi only warns about functions it cannot generate (callbacks,
        # some plugins) and writes an #error into the C source instead.
        source = Path(tmp, f"{name}.c").read_text(errors="replace")
        for line in source.splitlines():
            if line.strip().startswith("#error"):
                raise SymflexError(
                    f"CasADi cannot generate C code: {line.strip()[len('#error'):].strip()}",
                    item=f"code generator '{name}'",
                    fix="export only SX/MX functions built from supported operations",
                )
        tmp_bytes = os.fsencode(tmp)
        names = [f"{name}.c", f"{name}.h"] + [f.name() + SERIALIZED_SUFFIX for f in functions]
        for fname in names:
            content = Path(tmp, fname).read_bytes()
            # Defensive: never let the private directory leak into output.
            files[fname] = content.replace(tmp_bytes + os.sep.encode(), b"").replace(tmp_bytes, b"")
    files[f"{name}.c"] = _quiet_unused_parameters(files[f"{name}.c"])
    return files


#: Put after CasADi's banner: its functions keep the whole calling convention (arg, res, iw, w, mem) whether
#: they use every argument or not, which gcc's and clang's -Wextra report as unused parameters.
UNUSED_PARAMETERS_PRAGMA = (b"/* symflex: every generated function has the signature (arg, res, iw, w, mem), used or not:\n"
                            b" * no -Wunused-parameter warnings of -Wextra here. */\n"
                            b"#if defined(__GNUC__) || defined(__clang__)\n"
                            b"#pragma GCC diagnostic ignored \"-Wunused-parameter\"\n"
                            b"#endif\n")


def _quiet_unused_parameters(source: bytes) -> bytes:
    """``source`` with :data:`UNUSED_PARAMETERS_PRAGMA` after its banner comment (so that the generated code
    builds with ``-Wall -Wextra -Werror``); the banner stays the file's first text."""
    end = source.find(b"*/\n")
    at = end + 3 if end >= 0 else 0
    return source[:at] + UNUSED_PARAMETERS_PRAGMA + source[at:]


def generate_c(
    functions: Sequence[ca.Function],
    out_dir: str | os.PathLike[str],
    name: str = "symflex_model",
    options: Mapping[str, Any] | None = None,
) -> GeneratedCode:
    """Write ``<name>.c``, ``<name>.h`` and ``<fn>.casadi`` files to ``out_dir``.

    All files are produced in memory first and then replaced atomically
    together; on any failure nothing in ``out_dir`` changes.

    Parameters
    ----------
    functions, name, options
        As in :func:`render_c`.
    out_dir : path-like
        Destination directory (created if missing).

    Returns
    -------
    GeneratedCode
    """
    out = Path(out_dir)
    files = render_c(functions, name, options)
    out.mkdir(parents=True, exist_ok=True)
    write_files_atomically({out / fname: data for fname, data in files.items()})
    return GeneratedCode(
        c_path=out / f"{name}.c",
        h_path=out / f"{name}.h",
        serialized={f.name(): out / (f.name() + SERIALIZED_SUFFIX) for f in functions},
    )


def check_reproducible(
    functions: Sequence[ca.Function],
    out_dir: str | os.PathLike[str],
    name: str = "symflex_model",
    options: Mapping[str, Any] | None = None,
) -> list[str]:
    """Compare freshly generated files with those in ``out_dir``.

    Parameters
    ----------
    functions, out_dir, name, options
        As in :func:`generate_c`; nothing is written.

    Returns
    -------
    list[str]
        Names of the files that are missing or differ (:func:`differing_files`),
        sorted; empty when ``out_dir`` is reproduced up to round-off in its
        floating literals.
    """
    return differing_files(render_c(functions, name, options), out_dir)


def differing_files(files: Mapping[str, bytes], out_dir: str | os.PathLike[str]) -> list[str]:
    """Names of the rendered ``files`` that ``out_dir`` does not hold.

    Parameters
    ----------
    files : Mapping[str, bytes]
        File name -> content, as from :func:`render_c`.
    out_dir : path-like
        The directory to compare with.

    Returns
    -------
    list[str]
        Sorted names of the files that are missing in ``out_dir`` or differ
        by the rule of :func:`same_generated`.
    """
    out = Path(out_dir)
    return sorted(fname for fname, data in files.items()
                  if not (out / fname).is_file() or not same_generated(fname, (out / fname).read_bytes(), data))


def same_generated(fname: str, expected: bytes, actual: bytes) -> bool:
    """Whether two versions of the generated file ``fname`` are the same code.

    Equal bytes are the same.  A serialised function (``*.casadi``, binary)
    is loaded and rendered to C by the installed CasADi, and the two C texts
    are compared by :func:`same_text`; any other file is text and compared by
    :func:`same_text` directly.

    Parameters
    ----------
    fname : str
        The file's name (its suffix chooses the rule).
    expected, actual : bytes
        The two contents.

    Returns
    -------
    bool
    """
    if expected == actual:
        return True
    if fname.endswith(SERIALIZED_SUFFIX):
        rendered = [_serialized_as_c(data) for data in (expected, actual)]
        return None not in rendered and same_text(*rendered)
    return same_text(expected, actual)


def same_text(expected: bytes, actual: bytes, rtol: float = LITERAL_RTOL, atol: float = LITERAL_ATOL) -> bool:
    r"""Whether two texts agree exactly except for round-off in their floating literals.

    Both texts are split into numeric literals and the text between them.
    The text must be equal byte for byte (but for the spaces and tabs that
    pad a literal: a right-aligned column changes its padding with the
    digits), and so must the number of literals
    and every pair of integer literals (sizes, indices, sparsity patterns).
    A pair of literals of which at least one is floating (has a ``.`` or an
    exponent; ``%.17g`` writes 1.0 as ``1``) must satisfy

    .. math:: |a - b| \le \max(\mathrm{rtol} \max(|a|, |b|), \mathrm{atol}).

    Parameters
    ----------
    expected, actual : bytes
        The two texts.
    rtol, atol : float
        Relative tolerance and absolute floor.

    Returns
    -------
    bool
    """
    if expected == actual:
        return True
    a, b = _LITERAL.split(expected), _LITERAL.split(actual)
    if len(a) != len(b) or _unpadded(a[0::2]) != _unpadded(b[0::2]):
        return False
    return all(x == y or _literals_close(x, y, rtol, atol) for x, y in zip(a[1::2], b[1::2]))


def _unpadded(texts: list[bytes]) -> list[bytes]:
    """The text between literals without the spaces and tabs that touch a literal.

    A column of right-aligned numbers (``%24.17g``) changes its padding
    when the digits change; between C tokens it is no difference.
    """
    out = []
    for i, t in enumerate(texts):
        if i > 0:                    # after a literal
            t = t.lstrip(b" \t")
        if i < len(texts) - 1:       # before a literal
            t = t.rstrip(b" \t")
        out.append(t)
    return out


def _literals_close(x: bytes, y: bytes, rtol: float, atol: float) -> bool:
    if not any(c in x + y for c in b".eE"):
        return False                     # two different integers: structure, not round-off
    u, v = float(x), float(y)
    return abs(u - v) <= max(rtol * max(abs(u), abs(v)), atol)


def _serialized_as_c(data: bytes) -> bytes | None:
    """C code of a serialised function, rendered by the installed CasADi; None if it does not load."""
    with tempfile.TemporaryDirectory(prefix="symflex-compare-") as tmp:
        path = os.path.join(tmp, "f" + SERIALIZED_SUFFIX)
        Path(path).write_bytes(data)
        try:
            f = ca.Function.load(path)
            cg = ca.CodeGenerator("compare", {})
            cg.add(f)
            return cg.dump().encode()
        except RuntimeError:
            return None


def casadi_banner_version(source: bytes) -> str | None:
    """The CasADi version in the banner of a C file CasADi wrote (``"3.8.2"``), else None."""
    m = _BANNER.search(source[:500])
    return m.group(1).decode() if m else None


def largest_function_statements(source: str | bytes) -> int:
    """Statements (semicolons) in the longest function of a C source.

    Parameters
    ----------
    source : str or bytes
        The C text (CasADi's layout: a body opens with ``{`` after the
        parameter list at the end of a line and closes with ``}`` in column 0).

    Returns
    -------
    int
        0 when no function body is found.
    """
    text = source.encode() if isinstance(source, str) else bytes(source)
    longest, pos = 0, 0
    while (start := _BODY_START.search(text, pos)) is not None:
        end = _BODY_END.search(text, start.end())
        stop = end.start() if end is not None else len(text)
        longest = max(longest, text.count(b";", start.end(), stop))
        pos = stop + 1
    return longest


def optimisation_flags(source: str | bytes) -> tuple[str, ...]:
    """gcc's optimisation flags for a generated C source, from the length of its longest function.

    Parameters
    ----------
    source : str or bytes
        The C text.

    Returns
    -------
    tuple of str
        ``("-O2",)``, or :data:`LARGE_FUNCTION_FLAGS` (``-O1 -ftree-vectorize``)
        when :func:`largest_function_statements` exceeds
        :data:`LARGE_FUNCTION_STATEMENTS`.

    Notes
    -----
    gcc compiles each function on its own and its time on one function
    grows faster than the function's length; on the 10-link chain's mass
    matrix (23.7k statements) -O2 takes 2.5x as long as -O1. Below the
    threshold -O2 costs little more than -O1 and its code is faster, so
    small models (the examples, the DAE of ``simulate(compiled=True)``)
    keep -O2. Both levels give the same numbers bit for bit: neither
    reassociates floating-point operations.
    """
    if largest_function_statements(source) > LARGE_FUNCTION_STATEMENTS:
        return LARGE_FUNCTION_FLAGS
    return ("-O2",)


# (the replaced product helper starts with its SIMD_CLONES block)
_HELPER_START = re.compile(rb"^(?:#ifndef SYMFLEX_SIMD_CLONES$|(?:void|casadi_real|casadi_int|int) casadi_\w+\()", re.M)
_HELPERS_END = re.compile(rb"^(?:CASADI_SYMBOL_EXPORT|static const casadi_(?:int|real) casadi_)", re.M)
#: Before the helpers: -O3, and no fused multiply-adds (so the bits stay the same whatever -march
#: the file is compiled with).
_O3_PUSH = b'#pragma GCC push_options\n#pragma GCC optimize ("O3")\n#pragma GCC optimize ("fp-contract=off")\n'
_O3_POP = b"#pragma GCC pop_options\n"


#: CasADi's dense product helper as it writes it (3.8), and its replacement: the same sums in the same
#: order for every output entry (bit for bit). On x86-64 Linux with gcc, z += x y runs in AVX2 kernels
#: when the CPU has AVX2 (``__builtin_cpu_supports``): for x of four rows or more, blocks of up to 36
#: rows (one column of y) or 20 rows (two columns) whose partial sums stay in vector registers for the
#: whole sum over k (one load and one store of z, x read once per block; the last vector of a block
#: covers its last four rows and may overlap the one before, which computes the same entries the same
#: way); for x of one to three rows (the row vectors times beta of the stiffening contractions),
#: vectors across four columns of y, each four k's of them a 4 x 4 block of y transposed in registers.
#: Everything else (z += x^T y, fewer than four rows and columns, other CPUs and compilers) keeps the
#: plain arrangement: for z += x y the inner loop along a column of x (two columns of y per pass), for
#: x of fewer than four rows four columns of y side by side, for z += x^T y four dot products side by
#: side, compiled twice on x86-64 Linux, for AVX2 and the baseline (``target_clones``). Each output
#: entry adds its terms one by one in the order k = 0, 1, ... to its initial value, without fused
#: multiply-adds, in every branch.
_CASADI_MTIMES_DENSE = b'''void casadi_mtimes_dense(const casadi_real* x, casadi_int nrow_x, casadi_int ncol_x,
    const casadi_real* y, casadi_int ncol_y, casadi_real* z, casadi_int tr) {
  casadi_int i, j, k;
  if (tr) {
    for (i=0; i<ncol_y; ++i) {
      for (j=0; j<ncol_x; ++j) {
        for (k=0; k<nrow_x; ++k) {
          z[j + i*ncol_x] += x[k + j*nrow_x] * y[k + i*nrow_x];
        }
      }
    }
  } else {
    for (i=0; i<ncol_y; ++i) {
      for (j=0; j<nrow_x; ++j) {
        for (k=0; k<ncol_x; ++k) {
          z[j + i*nrow_x] += x[j + k*nrow_x] * y[k + i*ncol_x];
        }
      }
    }
  }
}
'''
_FAST_MTIMES_DENSE = b'''#ifndef SYMFLEX_SIMD_CLONES
/* gcc's AVX2 and baseline copies, one chosen when the library is loaded (glibc's ifunc); elsewhere
   one copy at the file's target. AVX2 without FMA: four doubles per instruction, the same sums. */
#if defined(__GNUC__) && !defined(__clang__) && defined(__x86_64__) && defined(__GLIBC__)
#define SYMFLEX_SIMD_CLONES __attribute__((target_clones("avx2", "default")))
#else
#define SYMFLEX_SIMD_CLONES
#endif
#endif
/* the AVX2 kernels of z += x y (gcc on x86-64 Linux; -DSYMFLEX_NO_AVX2_KERNELS leaves every product to the
   plain loops below) */
#if defined(__GNUC__) && !defined(__clang__) && defined(__x86_64__) && defined(__GLIBC__) && !defined(SYMFLEX_NO_AVX2_KERNELS)
#define SYMFLEX_AVX2_KERNELS 1
#define SYMFLEX_AVX2 __attribute__((target("avx2")))
/* gcc's vector extension: four doubles; loads and stores through a type of any alignment that may alias
   casadi_real (as immintrin.h's __m256d_u) */
typedef double symflex_v4 __attribute__((vector_size(32)));
typedef double symflex_v4u __attribute__((vector_size(32), aligned(8), may_alias));
typedef long long symflex_i4 __attribute__((vector_size(32)));
#define SYMFLEX_LD(p) (*(const symflex_v4u*)(p))
#define SYMFLEX_ST(p, v) (*(symflex_v4u*)(p) = (v))
#define SYMFLEX_SHUF(a, b, i0, i1, i2, i3) __builtin_shuffle((a), (b), (symflex_i4){i0, i1, i2, i3})
/* z[:rows, :nc] += x[:rows, :n] y[:n, :nc] (leading dimensions m, n, m; 4 <= rows <= 4 nv) in nv x nc
   vectors of four rows that stay in registers for the whole sum; the last vector covers the rows
   rows-4..rows-1 and may overlap the one before: both compute those entries with the same operations in
   the same order, and every load of z comes before the first store */
static inline SYMFLEX_AVX2 __attribute__((always_inline)) void symflex_rows(const casadi_real* x, casadi_int m,
    casadi_int n, const casadi_real* y, casadi_real* z, casadi_int rows, int nv, int nc) {
  symflex_v4 acc[9][2] = {{{0}}};
  casadi_int k, off[9];
  int a, c;
  for (a=0; a<nv; ++a) off[a] = a+1 < nv ? 4*a : rows-4;
  for (c=0; c<nc; ++c) for (a=0; a<nv; ++a) acc[a][c] = SYMFLEX_LD(z + off[a] + c*m);
  for (k=0; k<n; ++k) {
    const casadi_real* xk = x + k*m;
    for (c=0; c<nc; ++c) {
      casadi_real yk = y[k + c*n];
      for (a=0; a<nv; ++a) acc[a][c] += SYMFLEX_LD(xk + off[a])*yk;
    }
  }
  for (c=0; c<nc; ++c) for (a=0; a<nv; ++a) SYMFLEX_ST(z + off[a] + c*m, acc[a][c]);
}
/* z[:nr, :cols] += x[:nr, :n] y[:n, :cols] for nr < 4 rows (4 <= cols <= 4 nb): vectors across four
   columns, each four k's of them a 4 x 4 block of y transposed in registers; the last vector covers the
   columns cols-4..cols-1 (overlap as in symflex_rows) */
static inline SYMFLEX_AVX2 __attribute__((always_inline)) void symflex_cols(const casadi_real* x, casadi_int m,
    casadi_int n, const casadi_real* y, casadi_real* z, casadi_int cols, int nr, int nb) {
  symflex_v4 acc[3][3] = {{{0}}};
  casadi_int k, off[3];
  int r, b, q;
  for (b=0; b<nb; ++b) off[b] = b+1 < nb ? 4*b : cols-4;
  for (b=0; b<nb; ++b) for (r=0; r<nr; ++r) {
    const casadi_real* zb = z + r + off[b]*m;
    acc[r][b] = (symflex_v4){zb[0], zb[m], zb[2*m], zb[3*m]};
  }
  for (k=0; k+4<=n; k+=4) {
    symflex_v4 yt[3][4];
    for (b=0; b<nb; ++b) {
      const casadi_real* yb = y + k + off[b]*n;
      symflex_v4 c0 = SYMFLEX_LD(yb), c1 = SYMFLEX_LD(yb + n), c2 = SYMFLEX_LD(yb + 2*n), c3 = SYMFLEX_LD(yb + 3*n);
      symflex_v4 l01 = SYMFLEX_SHUF(c0, c1, 0, 4, 2, 6), h01 = SYMFLEX_SHUF(c0, c1, 1, 5, 3, 7);
      symflex_v4 l23 = SYMFLEX_SHUF(c2, c3, 0, 4, 2, 6), h23 = SYMFLEX_SHUF(c2, c3, 1, 5, 3, 7);
      yt[b][0] = SYMFLEX_SHUF(l01, l23, 0, 1, 4, 5); yt[b][1] = SYMFLEX_SHUF(h01, h23, 0, 1, 4, 5);
      yt[b][2] = SYMFLEX_SHUF(l01, l23, 2, 3, 6, 7); yt[b][3] = SYMFLEX_SHUF(h01, h23, 2, 3, 6, 7);
    }
    for (q=0; q<4; ++q) for (r=0; r<nr; ++r) {
      casadi_real xk = x[r + (k+q)*m];
      for (b=0; b<nb; ++b) acc[r][b] += yt[b][q]*xk;
    }
  }
  for (; k<n; ++k) {
    for (b=0; b<nb; ++b) {
      const casadi_real* yb = y + k + off[b]*n;
      symflex_v4 yv = {yb[0], yb[n], yb[2*n], yb[3*n]};
      for (r=0; r<nr; ++r) acc[r][b] += yv*x[r + k*m];
    }
  }
  for (b=0; b<nb; ++b) for (r=0; r<nr; ++r) {
    casadi_real* zb = z + r + off[b]*m;
    zb[0] = acc[r][b][0]; zb[m] = acc[r][b][1]; zb[2*m] = acc[r][b][2]; zb[3*m] = acc[r][b][3];
  }
}
/* one call of symflex_rows with nv, nc known to the compiler (nv = ceil(rows/4)) */
#define SYMFLEX_ROWS(NC) switch ((rows + 3)/4) { \\
    case 1: symflex_rows(xj, m, n, yi, zj, rows, 1, NC); break; case 2: symflex_rows(xj, m, n, yi, zj, rows, 2, NC); break; \\
    case 3: symflex_rows(xj, m, n, yi, zj, rows, 3, NC); break; case 4: symflex_rows(xj, m, n, yi, zj, rows, 4, NC); break; \\
    case 5: symflex_rows(xj, m, n, yi, zj, rows, 5, NC); break; case 6: symflex_rows(xj, m, n, yi, zj, rows, 6, NC); break; \\
    case 7: symflex_rows(xj, m, n, yi, zj, rows, 7, NC); break; case 8: symflex_rows(xj, m, n, yi, zj, rows, 8, NC); break; \\
    default: symflex_rows(xj, m, n, yi, zj, rows, 9, NC); }
#define SYMFLEX_COLS(NR) switch ((cols + 3)/4) { \\
    case 1: symflex_cols(x, m, n, yi, zi, cols, NR, 1); break; case 2: symflex_cols(x, m, n, yi, zi, cols, NR, 2); break; \\
    default: symflex_cols(x, m, n, yi, zi, cols, NR, 3); }
/* z += x y on AVX2 (x m x n, y n x p, column-major); 0 for the shapes it leaves to the plain loops */
static SYMFLEX_AVX2 int symflex_mtimes_avx2(const casadi_real* x, casadi_int m, casadi_int n,
    const casadi_real* y, casadi_int p, casadi_real* z) {
  casadi_int i, j;
  if (m >= 4) {
    /* blocks of 32 rows (one column of y) or 16 rows (two), the last block 4..35 or 4..19 rows */
    for (i=0; i<p; ) {
      casadi_int nc = p - i >= 2 ? 2 : 1, block = nc == 2 ? 16 : 32;
      const casadi_real* yi = y + i*n;
      for (j=0; j<m; ) {
        casadi_int rows = m - j >= block + 4 ? block : m - j;
        const casadi_real* xj = x + j;
        casadi_real* zj = z + j + i*m;
        if (nc == 2) { SYMFLEX_ROWS(2) } else { SYMFLEX_ROWS(1) }
        j += rows;
      }
      i += nc;
    }
    return 1;
  }
  if (p >= 4) {
    /* fewer than four rows (row vectors times a matrix): vectors across blocks of 8 columns, the last 4..11 */
    for (i=0; i<p; ) {
      casadi_int cols = p - i >= 12 ? 8 : p - i;
      const casadi_real* yi = y + i*n;
      casadi_real* zi = z + i*m;
      if (m == 3) { SYMFLEX_COLS(3) } else if (m == 2) { SYMFLEX_COLS(2) } else { SYMFLEX_COLS(1) }
      i += cols;
    }
    return 1;
  }
  return 0;
}
#endif
SYMFLEX_SIMD_CLONES void casadi_mtimes_dense(const casadi_real* x, casadi_int nrow_x, casadi_int ncol_x,
    const casadi_real* y, casadi_int ncol_y, casadi_real* z, casadi_int tr) {
  casadi_int i, j, k;
#ifdef SYMFLEX_AVX2_KERNELS
  if (!tr && __builtin_cpu_supports("avx2") && symflex_mtimes_avx2(x, nrow_x, ncol_x, y, ncol_y, z)) return;
#endif
  if (tr) {
    for (i=0; i<ncol_y; ++i) {
      casadi_real* zi = z + i*ncol_x;
      const casadi_real* yi = y + i*nrow_x;
      for (j=0; j+4<=ncol_x; j+=4) {
        const casadi_real *x0 = x + j*nrow_x, *x1 = x0 + nrow_x, *x2 = x1 + nrow_x, *x3 = x2 + nrow_x;
        casadi_real s0 = zi[j], s1 = zi[j+1], s2 = zi[j+2], s3 = zi[j+3];
        for (k=0; k<nrow_x; ++k) {
          s0 += x0[k]*yi[k]; s1 += x1[k]*yi[k]; s2 += x2[k]*yi[k]; s3 += x3[k]*yi[k];
        }
        zi[j] = s0; zi[j+1] = s1; zi[j+2] = s2; zi[j+3] = s3;
      }
      for (; j<ncol_x; ++j) {
        const casadi_real *x0 = x + j*nrow_x;
        casadi_real s0 = zi[j];
        for (k=0; k<nrow_x; ++k) s0 += x0[k]*yi[k];
        zi[j] = s0;
      }
    }
  } else if (nrow_x < 4) {
    /* a few rows (row vectors times a matrix): four columns of y side by side, four independent sums */
    for (i=0; i+4<=ncol_y; i+=4) {
      const casadi_real *y0 = y + i*ncol_x, *y1 = y0 + ncol_x, *y2 = y1 + ncol_x, *y3 = y2 + ncol_x;
      casadi_real *z0 = z + i*nrow_x, *z1 = z0 + nrow_x, *z2 = z1 + nrow_x, *z3 = z2 + nrow_x;
      for (j=0; j<nrow_x; ++j) {
        casadi_real s0 = z0[j], s1 = z1[j], s2 = z2[j], s3 = z3[j];
        for (k=0; k<ncol_x; ++k) {
          casadi_real xk = x[j + k*nrow_x];
          s0 += xk*y0[k]; s1 += xk*y1[k]; s2 += xk*y2[k]; s3 += xk*y3[k];
        }
        z0[j] = s0; z1[j] = s1; z2[j] = s2; z3[j] = s3;
      }
    }
    for (; i<ncol_y; ++i) {
      const casadi_real* yi = y + i*ncol_x;
      casadi_real* zi = z + i*nrow_x;
      for (j=0; j<nrow_x; ++j) {
        casadi_real s0 = zi[j];
        for (k=0; k<ncol_x; ++k) s0 += x[j + k*nrow_x]*yi[k];
        zi[j] = s0;
      }
    }
  } else {
    /* two columns of y per pass: each column of x is read once for both */
    for (i=0; i+2<=ncol_y; i+=2) {
      casadi_real *zi = z + i*nrow_x, *zh = zi + nrow_x;
      const casadi_real *yi = y + i*ncol_x, *yh = yi + ncol_x;
      for (k=0; k+4<=ncol_x; k+=4) {
        const casadi_real *x0 = x + k*nrow_x, *x1 = x0 + nrow_x, *x2 = x1 + nrow_x, *x3 = x2 + nrow_x;
        casadi_real y0 = yi[k], y1 = yi[k+1], y2 = yi[k+2], y3 = yi[k+3];
        casadi_real h0 = yh[k], h1 = yh[k+1], h2 = yh[k+2], h3 = yh[k+3];
        for (j=0; j<nrow_x; ++j) {
          casadi_real s = zi[j], t = zh[j];
          s += x0[j]*y0; s += x1[j]*y1; s += x2[j]*y2; s += x3[j]*y3;
          t += x0[j]*h0; t += x1[j]*h1; t += x2[j]*h2; t += x3[j]*h3;
          zi[j] = s; zh[j] = t;
        }
      }
      for (; k<ncol_x; ++k) {
        const casadi_real *x0 = x + k*nrow_x;
        casadi_real y0 = yi[k], h0 = yh[k];
        for (j=0; j<nrow_x; ++j) {
          zi[j] += x0[j]*y0;
          zh[j] += x0[j]*h0;
        }
      }
    }
    for (; i<ncol_y; ++i) {
      casadi_real* zi = z + i*nrow_x;
      const casadi_real* yi = y + i*ncol_x;
      for (k=0; k+4<=ncol_x; k+=4) {
        const casadi_real *x0 = x + k*nrow_x, *x1 = x0 + nrow_x, *x2 = x1 + nrow_x, *x3 = x2 + nrow_x;
        casadi_real y0 = yi[k], y1 = yi[k+1], y2 = yi[k+2], y3 = yi[k+3];
        for (j=0; j<nrow_x; ++j) {
          casadi_real s = zi[j];
          s += x0[j]*y0; s += x1[j]*y1; s += x2[j]*y2; s += x3[j]*y3;
          zi[j] = s;
        }
      }
      for (; k<ncol_x; ++k) {
        const casadi_real *x0 = x + k*nrow_x;
        casadi_real y0 = yi[k];
        for (j=0; j<nrow_x; ++j) zi[j] += x0[j]*y0;
      }
    }
  }
}
'''


def fast_helpers(source: bytes) -> bytes:
    """``source`` with CasADi's dense product helper rearranged and the runtime helpers at -O3.

    The helpers (``casadi_mtimes_dense``, ``casadi_dot``, ...) are a few short loops before the
    generated functions, and their dense products are the whole cost of the stiffening
    contractions (:mod:`symflex.numeric.contractions`). CasADi's ``casadi_mtimes_dense`` runs
    each output's sum as one dependent chain along a strided row; it is replaced by
    :data:`_FAST_MTIMES_DENSE` (the same sums in the same order, bit for bit) and the helpers
    are wrapped in ``#pragma GCC optimize("O3")`` and ``("fp-contract=off")``, whatever the
    file's level. Per product (gcc 12, sizes known at run time only, hot cache, Xeon 2.6 GHz
    with AVX2, load ~1; CasADi's loops / the plain rearrangement / the AVX2 kernels):
    324 x 12 times a vector 1.7 / 0.29 / 0.31 us, 3 x 12 times 12 x 27 0.41 / 0.32 / 0.14 us,
    27 x 78 times a vector 0.93 / 0.27 / 0.17 us, 12 x 27 times 27 x 5 0.66 / 0.24 / 0.13 us,
    1 x 12 times 12 x 27 0.15 / 0.11 / 0.07 us; the 12-mode stiffened double pendulum's
    ``fs_res`` 2.9 -> 2.2 us per call in the compiled DAE library. gcc's time on the helpers is
    negligible; the long functions keep their flags. A source without the helpers is returned
    unchanged. The numbers do not change: without ``-ffast-math`` gcc does not reassociate
    floating-point sums, and with contraction off it fuses no multiply-adds whatever the target
    (the AVX2 code has no FMA anyway).
    """
    source = source.replace(_CASADI_MTIMES_DENSE, _FAST_MTIMES_DENSE)
    start = _HELPER_START.search(source)
    if start is None:
        return source
    end = _HELPERS_END.search(source, start.start())
    if end is None:
        return source
    a, b = start.start(), end.start()
    return source[:a] + _O3_PUSH + source[a:b] + _O3_POP + source[b:]


def default_flags(source: str | bytes, rest: Sequence[str] = DEFAULT_FLAGS[1:]) -> tuple[str, ...]:
    """:func:`optimisation_flags` followed by ``rest`` (default ``-Wall -fPIC -shared``).

    This is what :func:`compile_shared` runs when no flags are given; for a
    source with only short functions it equals :data:`DEFAULT_FLAGS`.
    """
    return (*optimisation_flags(source), *rest)


def _first_error_line(diagnostics: str) -> str:
    lines = [ln.strip() for ln in diagnostics.splitlines() if ln.strip()]
    # gcc/clang format: "file:line:col: error: message" (or "fatal error:").
    for ln in lines:
        if "error:" in ln:
            return ln
    return lines[0] if lines else "no diagnostics"


def compile_shared(
    c_path: str | os.PathLike[str],
    so_path: str | os.PathLike[str],
    flags: Sequence[str] | None = None,
    *,
    compiler: str = "gcc",
    libs: Sequence[str] = ("-lm",),
    warnings_as_errors: bool = False,
) -> CompileResult:
    """Compile a generated C file into a shared library.

    Runs ``compiler *flags c_path -o <tmp> *libs`` and renames the result to
    ``so_path``, so a failed build leaves an existing library untouched.

    Parameters
    ----------
    c_path, so_path : path-like
        Source and library paths.
    flags : sequence of str, optional
        Compiler flags. Default :func:`default_flags` of the source:
        ``-O2 -Wall -fPIC -shared`` (:data:`DEFAULT_FLAGS`), or ``-O1
        -ftree-vectorize -Wall -fPIC -shared`` when the source has a
        function longer than :data:`LARGE_FUNCTION_STATEMENTS` statements.
    compiler : str
        Compiler executable.
    libs : sequence of str
        Link arguments placed after the source (``-lm`` for ``math.h``).
    warnings_as_errors : bool
        Treat any compiler warning as a failure.

    Returns
    -------
    CompileResult

    Raises
    ------
    SymflexError
        If the compiler is missing or fails (the message carries its first
        error line), or on warnings when ``warnings_as_errors``.
    """
    c_path = Path(c_path)
    so_path = Path(so_path)
    if not c_path.is_file():
        raise SymflexError("C source not found", source=str(c_path), fix="generate the code first")
    if flags is None:
        flags = default_flags(c_path.read_bytes())
    exe = shutil.which(compiler)
    if exe is None:
        raise SymflexError(
            f"C compiler '{compiler}' not found",
            source=str(c_path),
            fix="install gcc or pass compiler= the path of a C compiler",
        )
    so_path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp_name = tempfile.mkstemp(prefix=f".{so_path.name}.", suffix=".tmp", dir=so_path.parent)
    os.close(fd)
    tmp = Path(tmp_name)
    command = (compiler, *flags, str(c_path), "-o", str(tmp), *libs)
    try:
        proc = subprocess.run(command, capture_output=True, text=True, check=False)
        diagnostics = proc.stderr.replace(str(tmp), str(so_path))
        if proc.returncode != 0:
            raise SymflexError(
                f"C compilation failed: {_first_error_line(diagnostics)}",
                source=str(c_path),
                item=f"{compiler} exit status {proc.returncode}",
                fix="see the compiler output; regenerate the code if it was edited",
            )
        result = CompileResult(
            so_path=so_path,
            command=(compiler, *flags, str(c_path), "-o", str(so_path), *libs),
            diagnostics=diagnostics,
        )
        if warnings_as_errors and result.warnings:
            raise SymflexError(
                f"C compiler warning: {result.warnings[0].strip()}",
                source=str(c_path),
                item=compiler,
                fix="the generated code should compile cleanly; report this",
            )
        # mkstemp made the file private; a library is normally world-readable.
        os.chmod(tmp, 0o755 & ~UMASK)
        os.replace(tmp, so_path)
    finally:
        if tmp.exists():
            tmp.unlink()
    return result


def load_external(fn_name: str, so_path: str | os.PathLike[str]) -> ca.Function:
    """Load a compiled function as a ``casadi.Function`` (``casadi.external``).

    Parameters
    ----------
    fn_name : str
        Name of the generated function.
    so_path : path-like
        Shared library built by :func:`compile_shared`.

    Returns
    -------
    casadi.Function

    Notes
    -----
    The dynamic loader caches libraries by path for the life of the process;
    to load a rebuilt library, build it under a new file name.
    """
    so_path = Path(so_path)
    if not so_path.is_file():
        raise SymflexError(
            "shared library not found", source=str(so_path), fix="build it with compile_shared"
        )
    try:
        return ca.external(fn_name, str(so_path.resolve()))
    except RuntimeError as exc:
        raise SymflexError(
            "function not found in shared library or library not loadable",
            source=str(so_path),
            item=f"function '{fn_name}'",
            fix="check the function name against the generated header",
        ) from exc
