"""OSQP 1.x embedded C code for one QP shape, with all solver memory in a caller-owned struct.

    qp = generate_embedded_qp(P, q, A, l, u, settings, directory)   # writes C99 sources
    # C, per controller instance:  fpqp_memory mem;  fpqp_memory_init(&mem);
    #   each step: osqp_update_data_vec(fpqp_memory_solver(&mem), q, l, u);
    #              osqp_update_data_mat(fpqp_memory_solver(&mem), Px, NULL, P_nnz, Ax, NULL, A_nnz);
    #              osqp_solve(fpqp_memory_solver(&mem));  -> solver->solution->x, solver->info

OSQP's own code generator (``osqp.OSQP().codegen``, embedded mode 2: q, l, u and the values of
P and A at fixed sparsity may change every step; double precision; no printing, profiling or
interrupt handling) writes ``<prefix>workspace.c``: the solver, its problem data, scaling,
QDLDL factorisation and iterates as file-scope variables pointing at each other. A controller
may exist many times in one process and its step must not touch globals, so the workspace is
turned mechanically into a struct type: every top-level definition ``TYPE NAME[DIM] = {...};``
/ ``TYPE NAME = {...};`` becomes a member of ``<prefix>memory``, and ``<prefix>memory_init(m)``
copies the initial values in (arrays by memcpy from ``static const`` templates; structs by
assigning a C99 compound literal, the original initializer with each reference ``name`` /
``&name`` to another workspace variable rewritten to ``m->name`` / ``&m->name``), so the
pointer graph points into ``*m``. The memory is therefore not relocatable: a copied struct
still points into the original; call ``<prefix>memory_init`` on each instance (which also
resets it to the state right after setup). The original workspace.c/.h, OSQP's example
``emosqp.c`` and its Makefile are not written.

Other file-scope mutable state in OSQP's copied sources: ``OSQP_STATUS_MESSAGE`` and
``OSQP_ERROR_MESSAGE`` are arrays of non-const pointers (``.data``; ``.data.rel.ro`` with
-fPIC). They become ``const char NAME[][N]`` (pure ``.rodata``); nothing else in ``src/`` is in
``.data``/``.bss`` (checked with nm and readelf by tests/test_osqp_embedded.py).

OSQP's message tables are the only edit to its copied sources (``_PATCHES``: each must match
exactly once, so a different OSQP release fails loudly instead of being patched wrongly); its
sources are otherwise compiled as they are, with their own flags (not the controller's
-Werror). The generated workspace also leaves trailing members unset (OSQP's
``OSQPCscMatrix.owned``, ``qdldl_solver.adj``: -Wmissing-field-initializers); the compound
literals name them with ``.member = 0`` (the value static storage gave them), the member
names taken from the headers as the C preprocessor sees them with this configuration.
Generation therefore needs a C compiler (``$CC``, cc, gcc or clang) for ``-E``.

Settings, and the same iterates from the Python extension and the embedded code
------------------------------------------------------------------------------
Code generation dumps the state of an ``osqp.OSQP`` set up with (P, q, A, l, u, settings): the
solver's own settings *after* setup, the Ruiz scaling, rho vector, KKT factorisation and the
(zero) iterates. An ``osqp.OSQP`` set up with the same problem and settings is in the same
state, and both then run the same C code on the same updates, so they give the same iterates
(bit for bit on the test's sequence) provided that:

* the Python solver is ``osqp.OSQP(algebra="builtin")`` (the default unless another algebra
  is installed or OSQP_ALGEBRA_BACKEND says so), set up with the same P and A (the same
  stored entries) and values, and the embedded build keeps IEEE arithmetic: no -ffast-math,
  no FMA contraction (gcc contracts a*b+c on FMA targets only in GNU modes, e.g. with
  -march=native but without -std=c99; results would differ in the last bits);
* the settings agree, i.e. none of the following, which ``generate_embedded_qp`` rejects with
  ValueError:
  - ``polishing`` (alias ``polish``) true: embedded code has no polishing step, the Python
    extension would return the polished x;
  - ``adaptive_rho=2`` (OSQP_ADAPTIVE_RHO_UPDATE_TIME): the Python extension fixes the rho
    update interval from the measured setup time during the first solve (timing dependent),
    the embedded code is built without timers and then never adapts rho;
  - ``solver_type="indirect"`` / ``linsys_solver`` indirect: embedded code has QDLDL only;
  - ``time_limit`` below OSQP's default 1e10 s (0 is rejected by OSQP itself): the Python
    extension stops at wall-clock time, the embedded code has no clock.
* ``adaptive_rho_interval = 0`` is fine in OSQP 1.x: it means "chosen at setup", without
  timing: 4 * check_termination (100 if check_termination is 0) for adaptive_rho=1
  (iterations, the default), 1 for adaptive_rho=3 (KKT error). Setup stores the resolved
  value in the solver's settings, which is what codegen writes. (Until 0.6 OSQP took 0 to mean
  "from the setup time"; in 1.x that is adaptive_rho=2, rejected above.) Note that
  ``osqp.OSQP().settings`` is the wrapper's copy and keeps showing 0.
* Settings that reach the embedded solver (copied from the set-up solver): rho, rho_is_vec,
  sigma, alpha, scaling, warm_starting, max_iter, eps_abs, eps_rel, eps_prim_inf,
  eps_dual_inf, scaled_termination, check_termination, check_dualgap, adaptive_rho (0, 1, 3),
  adaptive_rho_interval, adaptive_rho_fraction, adaptive_rho_tolerance. Without effect there:
  verbose (no printing; forced off while generating), profiler_level, device, cg_* (no CG),
  delta and polish_refine_iter (no polishing), time_limit.
* Each step both sides update the vectors before the matrices, all values at once:
  ``osqp_update_data_vec(s, q, l, u)`` then ``osqp_update_data_mat(s, Px, NULL, P_nnz, Ax,
  NULL, A_nnz)``, the order ``osqp.OSQP.update(q=, l=, u=, Px=, Ax=)`` uses (the matrix update
  unscales and rescales q, l, u: another order rounds differently); bounds clipped to
  +-OSQP_INFTY = 1e30 as ``osqp.OSQP.update`` does; settings never changed on one side only.
* OSQP's codegen prints every number with ``%.20f``: at least 17 significant digits, so the
  same double, for magnitudes >= 1e-4; below that only short decimals (1e-6, 2.5e-7) survive.
  Float settings that reach the embedded solver must survive (else ValueError: the embedded
  code would run with another sigma, rho, ...). The Ruiz scaling is clamped to [1e-4, 1e4]
  and the rho vector holds rho, 1e3 rho and 1e-6, so they survive too. Tiny scaled entries of
  P and A and the factorisation need not: update all of P and A (and q, l, u) in the first
  step, as a controller does every step, which overwrites them.
* For (primal or dual) infeasible problems both report x = y = 2143289344.0, not NaN
  (OSQP 1.1.3 defines OSQP_NAN as ``(OSQPFloat)0x7fc00000UL``) and cold-start the next solve:
  test status_val, not isnan. The Python extension normalises the infeasibility certificates,
  the embedded code does not (certificates differ; x, y, status and iterations agree).

Writing: the sources go to a fresh temporary directory next to ``directory`` (same file
system), which is then renamed to ``directory``: other processes see all of it or nothing.
``directory`` must not exist or be an empty directory (rename(2) replaces an empty one);
otherwise FileExistsError.
"""

from __future__ import annotations

import codecs
import contextlib
import io
import re
import shutil
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Mapping, Sequence

import numpy as np
import osqp
import scipy.sparse as sp

from forgepath.control.new_directory import new_directory
from forgepath.control.registry import ControllerOptionError
from forgepath.robots.build_cache import find_compiler

# OSQP's "infinite" bound (osqp_api_constants.h); osqp.OSQP clips l and u to it.
OSQP_INFTY = 1e30
# OSQP's default time limit (s), "disabled": any lower limit could be hit by the Python side.
OSQP_TIME_LIMIT_DEFAULT = 1e10
ADAPTIVE_RHO_TIME = 2  # OSQP_ADAPTIVE_RHO_UPDATE_TIME
# Float settings the embedded solver uses, written into the code with %.20f.
_PRINTED_FLOAT_SETTINGS = ("rho", "sigma", "alpha", "eps_abs", "eps_rel", "eps_prim_inf", "eps_dual_inf",
                           "adaptive_rho_fraction", "adaptive_rho_tolerance")  # fmt: skip
# Headers whose types the workspace (and so the memory struct) uses, as workspace.c includes them.
_WORKSPACE_INCLUDES = ("types.h", "algebra_impl.h", "qdldl_interface.h")
_IDENTIFIER = re.compile(r"[A-Za-z_]\w*")


@dataclass(frozen=True)
class EmbeddedQp:
    """What generate_embedded_qp wrote.

    Attributes:
        directory: root of the written sources.
        sources: the .c files to compile (absolute paths inside `directory`): OSQP's embedded
            sources and ``<prefix>memory.c``. Link with -lm.
        include_dirs: directories for -I (absolute): `directory` (osqp_configure.h,
            ``<prefix>memory.h``) and OSQP's public and private headers.
        prefix: prefix of the generated C names (``<prefix>memory``, ``<prefix>memory_init``).
        n: number of variables. m: number of constraint rows.
        P_nnz, A_nnz: stored entries of P (upper triangle) and A: the lengths of the Px and Ax
            value arrays each update passes, in the CSC order of the P and A given.
    """

    directory: Path
    sources: tuple[Path, ...]
    include_dirs: tuple[Path, ...]
    prefix: str
    n: int
    m: int
    P_nnz: int
    A_nnz: int

    @property
    def header(self) -> Path:
        """``<prefix>memory.h``: the memory struct and its two functions (includes osqp.h)."""
        return self.directory / f"{self.prefix}memory.h"


def generate_embedded_qp(
    P: sp.csc_matrix,
    q: Any,
    A: sp.csc_matrix,
    l: Any,
    u: Any,
    settings: Mapping[str, Any],
    directory: Path,
    prefix: str = "fpqp_",
) -> EmbeddedQp:
    """Write OSQP's embedded (mode 2, double) C code for this QP, with no global mutable state.

    min 1/2 x^T P x + q^T x  s.t.  l <= A x <= u.

    Args:
        P: (n, n) CSC, upper triangle only, sorted indices, every structurally nonzero entry
            stored (explicit zeros included): the sparsity is fixed for the generated code and
            each update passes the values in this storage order.
        q: (n,). A: (m, n) CSC, same rules as P. l, u: (m,), l <= u; +-inf allowed (clipped to
            +-1e30 as osqp.OSQP does).
        settings: OSQP settings keywords (see the module docstring for which matter and which
            are rejected because the Python extension and the embedded code would differ).
        directory: where to write; must not exist or be empty (see the module docstring).
        prefix: C identifier prefix of the generated names (letters, digits, underscores).

    Raises:
        ValueError: malformed problem or prefix, or settings under which the two solvers disagree.
        FileExistsError: `directory` exists and is not empty.
        RuntimeError: OSQP's generated code is not what this transform knows (other release),
            or no C preprocessor.
    """
    if not re.fullmatch(r"[A-Za-z][A-Za-z0-9_]*", prefix):
        raise ValueError(f"prefix {prefix!r} is not a C identifier prefix")
    setup_settings = check_settings(settings)
    P, q, A, l, u = _checked_problem(P, q, A, l, u)
    directory = Path(directory).absolute()
    with new_directory(directory) as staging:
        _write(staging, P, q, A, l, u, setup_settings, prefix)
    sources = tuple(sorted((directory / "src").glob("*.c"))) + (directory / f"{prefix}memory.c",)
    include_dirs = (directory, directory / "inc" / "public", directory / "inc" / "private")
    return EmbeddedQp(directory, sources, include_dirs, prefix, P.shape[0], A.shape[0], P.nnz, A.nnz)


def check_settings(settings: Mapping[str, Any]) -> dict[str, Any]:
    """`settings` as keywords for osqp.OSQP.setup (old aliases renamed, verbose off), or
    ValueError when the Python extension and the embedded code could not give the same iterates."""
    out = dict(settings)
    for old, new in (("polish", "polishing"), ("warm_start", "warm_starting")):
        if old in out:
            if new in out:
                raise ValueError(f"both {old!r} and {new!r} given")
            out[new] = out.pop(old)
    if out.get("polishing"):
        raise ValueError("polishing: embedded OSQP has no polishing step, the Python extension would polish x")
    if out.get("adaptive_rho") == ADAPTIVE_RHO_TIME:
        raise ValueError(
            "adaptive_rho=2 (time based): the Python extension sets the rho update interval from "
            "measured time, the embedded code (no timers) never updates rho"
        )
    if out.get("solver_type", "direct") != "direct":
        raise ValueError("solver_type: embedded OSQP has the direct (QDLDL) solver only")
    linsys = out.get("linsys_solver")
    if linsys is not None and int(linsys) != int(osqp.ext_builtin.osqp_linsys_solver_type.OSQP_DIRECT_SOLVER):
        raise ValueError("linsys_solver: embedded OSQP has the direct (QDLDL) solver only")
    if "time_limit" in out and not out["time_limit"] >= OSQP_TIME_LIMIT_DEFAULT:
        raise ValueError(
            f"time_limit={out['time_limit']}: the Python extension stops at wall-clock time, the embedded code has "
            f"no clock; leave the default ({OSQP_TIME_LIMIT_DEFAULT:g} s)"
        )
    for key in _PRINTED_FLOAT_SETTINGS:
        if key in out and float(f"{float(out[key]):.20f}") != float(out[key]):
            raise ValueError(
                f"{key}={out[key]!r} does not survive OSQP codegen's %.20f printing: the embedded code would use "
                f"{float(out[key]):.20f}; give a value >= 1e-4 or a short decimal"
            )
    out["verbose"] = False  # printing only; the embedded code cannot print anyway
    return out


def _checked_problem(P, q, A, l, u):
    """The problem as float64 arrays, or ValueError (nothing converted silently: the caller's
    Px / Ax order must be the storage order of the P and A given)."""
    for name, matrix in (("P", P), ("A", A)):
        if not sp.issparse(matrix) or matrix.format != "csc":
            raise ValueError(f"{name} must be a scipy.sparse CSC matrix")
        if not matrix.has_canonical_format:
            raise ValueError(f"{name} must have sorted indices without duplicates")
    n = P.shape[0]
    if P.shape != (n, n) or n == 0:
        raise ValueError(f"P must be square and not empty, is {P.shape}")
    rows = P.indices
    cols = np.repeat(np.arange(n), np.diff(P.indptr))
    if (rows > cols).any():
        raise ValueError("P must hold its upper triangle only")
    m = A.shape[0]
    if A.shape[1] != n:
        raise ValueError(f"A has {A.shape[1]} columns, P {n}")
    q = np.asarray(q, dtype=float).reshape(-1)
    l = np.asarray(l, dtype=float).reshape(-1)
    u = np.asarray(u, dtype=float).reshape(-1)
    if q.shape != (n,) or l.shape != (m,) or u.shape != (m,):
        raise ValueError(f"q, l, u must have {n}, {m}, {m} entries")
    if not (np.isfinite(P.data).all() and np.isfinite(A.data).all() and np.isfinite(q).all()):
        raise ValueError("P, A and q must be finite")
    if np.isnan(l).any() or np.isnan(u).any() or (l > u).any():
        raise ValueError("l <= u must hold (no NaN)")
    l = np.maximum(l, -OSQP_INFTY)
    u = np.minimum(u, OSQP_INFTY)
    return P.astype(float), q, A.astype(float), l, u


def _write(root: Path, P, q, A, l, u, setup_settings: dict[str, Any], prefix: str) -> None:
    """OSQP's codegen into root, then its workspace replaced by <prefix>memory.{h,c}."""
    solver = osqp.OSQP(algebra="builtin")  # codegen is a capability of the builtin algebra
    printed = io.StringIO()  # OSQP prints why it refuses (through Python's stdout): into the error
    try:
        with contextlib.redirect_stdout(printed):
            solver.setup(P, q, A, l, u, **setup_settings)
    except osqp.interface.OSQPException as exc:  # the data is checked above: the settings are refused
        lines = printed.getvalue().splitlines()  # its first line names the setting
        why = lines[0].removeprefix("ERROR in ").strip() if lines else "settings validation"
        raise ControllerOptionError(
            f"OSQP refused the QP settings (error {exc}: {why}): check the qp options "
            f"({', '.join(f'{k}={v}' for k, v in setup_settings.items())})"
        ) from None
    sys.stdout.write(printed.getvalue())  # what it prints when it accepts them (qp.verbose) is the user's
    generated = root / "osqp"  # OSQP's codegen copies its sources into a folder it creates
    solver.codegen(
        str(generated), parameters="matrices", extension_name=None, use_float=False, printing_enable=False,
        profiling_enable=False, interrupt_enable=False, include_codegen_src=True, prefix=prefix, compile=False,
    )  # fmt: skip
    workspace = (generated / f"{prefix}workspace.c").read_text()
    definitions, includes = _parse_workspace(workspace)
    if tuple(includes) != _WORKSPACE_INCLUDES:
        raise RuntimeError(f"workspace.c includes {includes}, expected {_WORKSPACE_INCLUDES}")
    _check_sizes(definitions, prefix, P.nnz, A.nnz)
    for name in ("inc", "src"):
        shutil.move(str(generated / name), str(root / name))
    shutil.move(str(generated / "osqp_configure.h"), str(root / "osqp_configure.h"))
    shutil.rmtree(generated)  # workspace.c/.h (the globals), emosqp.c and the Makefile
    _apply_patches(root)
    struct_types = sorted({d.type for d in definitions if d.dim is None and d.init and d.init.startswith("{")})
    fields = _struct_fields(root, struct_types)
    shape = {"N": P.shape[0], "M": A.shape[0], "P_NNZ": P.nnz, "A_NNZ": A.nnz}
    (root / f"{prefix}memory.h").write_text(_memory_header(definitions, prefix, shape))
    (root / f"{prefix}memory.c").write_text(_memory_source(definitions, fields, prefix))


# --------------------------------------------------------------------------------------------
# Parsing the generated workspace


@dataclass(frozen=True)
class _Definition:
    """One top-level definition ``type name[dim] = init;`` of workspace.c (dim, init optional)."""

    type: str
    name: str
    dim: int | None
    init: str | None


_DEFINITION = re.compile(
    r"(?P<type>[A-Za-z_]\w*)\s+(?P<name>[A-Za-z_]\w*)\s*(?:\[\s*(?P<dim>\d+)\s*\])?\s*(?:=\s*(?P<init>.*))?", re.S
)


def _strip_comments(text: str) -> str:
    """C source without comments (string literals kept intact)."""
    pattern = re.compile(r'"(?:\\.|[^"\\])*"|\'(?:\\.|[^\'\\])*\'|/\*.*?\*/|//[^\n]*', re.S)
    return pattern.sub(lambda mt: mt.group(0) if mt.group(0)[0] in "\"'" else " ", text)


def _split_top_level(text: str, separator: str) -> list[str]:
    """`text` split at `separator` outside brackets and string literals."""
    parts, depth, start, i = [], 0, 0, 0
    while i < len(text):
        c = text[i]
        if c in "\"'":
            end = re.compile(r"(?:\\.|[^%s\\])*%s" % (c, c), re.S).match(text, i + 1)
            i = end.end()
            continue
        if c in "([{":
            depth += 1
        elif c in ")]}":
            depth -= 1
        elif c == separator and depth == 0:
            parts.append(text[start:i])
            start = i + 1
        i += 1
    parts.append(text[start:])
    return parts


def _parse_workspace(text: str) -> tuple[list[_Definition], list[str]]:
    """The top-level definitions of workspace.c, in order, and the headers it includes."""
    text = _strip_comments(text)
    includes = re.findall(r'^\s*#\s*include\s+"([^"]+)"', text, re.M)
    if re.search(r"^\s*#(?!\s*include\b)", text, re.M):
        raise RuntimeError("workspace.c has preprocessor directives other than #include")
    body = re.sub(r"^\s*#[^\n]*", "", text, flags=re.M)
    definitions = []
    for statement in _split_top_level(body, ";"):
        statement = statement.strip()
        if not statement:
            continue
        mt = _DEFINITION.fullmatch(statement)
        if mt is None or mt["type"] in ("static", "extern", "const", "typedef", "struct"):
            raise RuntimeError(f"unexpected statement in the generated workspace: {statement[:120]!r}")
        init = mt["init"].strip() if mt["init"] is not None else None
        definitions.append(_Definition(mt["type"], mt["name"], int(mt["dim"]) if mt["dim"] else None, init))
    names = [d.name for d in definitions]
    if len(set(names)) != len(names):
        raise RuntimeError("the generated workspace defines a name twice")
    return definitions, includes


def _check_sizes(definitions: Sequence[_Definition], prefix: str, P_nnz: int, A_nnz: int) -> None:
    """The generated data arrays have the sizes the caller's Px / Ax updates will have."""
    dims = {d.name: d.dim for d in definitions}
    for name, nnz in (("data_P_csc_x", P_nnz), ("data_A_csc_x", A_nnz)):
        if dims.get(prefix + name) != nnz:
            raise RuntimeError(f"{prefix}{name} has {dims.get(prefix + name)} entries, the matrix {nnz}")


def _rewrite_references(expression: str, names: set[str]) -> str:
    """`expression` with every identifier that names a workspace variable prefixed by ``m->``
    (string literals untouched): ``&x`` -> ``&m->x``, ``x+2`` -> ``m->x+2``."""
    pattern = re.compile(r'"(?:\\.|[^"\\])*"|\'(?:\\.|[^\'\\])*\'|(?<![\w.>])[A-Za-z_]\w*')

    def replace(mt: re.Match) -> str:
        token = mt.group(0)
        return f"m->{token}" if token in names else token

    return pattern.sub(replace, expression)


def _complete_initializer(init: str, fields: Sequence[str], type_name: str) -> str:
    """A positional struct initializer with ``.member = 0`` appended for the trailing members
    it leaves out (their value anyway; -Wmissing-field-initializers asks for them)."""
    inner = init.strip()
    if not (inner.startswith("{") and inner.endswith("}")):
        raise RuntimeError(f"initializer of a {type_name} is not braced")
    elements = _split_top_level(inner[1:-1], ",")
    if elements and not elements[-1].strip():
        elements.pop()  # trailing comma
    if any(e.strip().startswith(".") for e in elements):
        raise RuntimeError(f"designated initializer of a {type_name}: not expected from OSQP's codegen")
    if len(elements) > len(fields):
        raise RuntimeError(f"{type_name} initializer has {len(elements)} elements, the type {len(fields)} members")
    missing = [f".{field} = 0" for field in fields[len(elements) :]]
    return "{" + ",".join(e.rstrip() for e in elements + ["\n  " + x for x in missing]) + "\n}"


# --------------------------------------------------------------------------------------------
# Struct member names, from the headers as preprocessed for this configuration


def _c_compiler() -> str:
    compiler = find_compiler("c")
    if compiler is not None:
        return compiler
    raise RuntimeError("no C compiler ($CC, cc, gcc, clang): its preprocessor reads OSQP's struct members")


def _struct_fields(root: Path, type_names: Sequence[str]) -> dict[str, list[str]]:
    """Member names, in order, of each struct type in `type_names` (typedef names)."""
    probe = root / "forgepath_probe.c"
    probe.write_text("".join(f'#include "{h}"\n' for h in _WORKSPACE_INCLUDES))
    try:
        command = [_c_compiler(), "-std=c99", "-E", "-P", "-I", str(root), "-I", str(root / "inc" / "public"),
                   "-I", str(root / "inc" / "private"), str(probe)]  # fmt: skip
        text = subprocess.run(command, check=True, capture_output=True, text=True).stdout
    finally:
        probe.unlink()
    by_tag: dict[str, str] = {}
    by_name: dict[str, str] = {}
    for mt in re.finditer(r"\bstruct\s+(?:__attribute__\s*\(\(.*?\)\)\s*)?(\w+)?\s*\{", text):
        close = _matching_brace(text, mt.end() - 1)
        body = text[mt.end() : close]
        if mt.group(1):
            by_tag[mt.group(1)] = body
        name = re.match(r"\s*(?:__attribute__\s*\(\(.*?\)\)\s*)?(\w+)\s*;", text[close + 1 :])
        if name and re.search(r"\btypedef\s*$", text[max(0, mt.start() - 40) : mt.start()]):
            by_name[name.group(1)] = body
    for tag, name in re.findall(r"\btypedef\s+struct\s+(\w+)\s+(\w+)\s*;", text):
        if tag in by_tag:
            by_name[name] = by_tag[tag]
    fields = {}
    for type_name in type_names:
        if type_name not in by_name:
            raise RuntimeError(f"struct type {type_name} not found in OSQP's headers")
        fields[type_name] = _member_names(by_name[type_name], type_name)
    return fields


def _matching_brace(text: str, open_index: int) -> int:
    """Index of the brace closing the one at `open_index` (no braces in strings or comments here)."""
    depth = 0
    for i in range(open_index, len(text)):
        depth += {"{": 1, "}": -1}.get(text[i], 0)
        if depth == 0:
            return i
    raise RuntimeError("unbalanced braces in OSQP's headers")


def _member_names(body: str, type_name: str) -> list[str]:
    """Member names of a struct body, in declaration order (plain, array and function-pointer members)."""
    names = []
    for declaration in _split_top_level(body, ";"):
        declaration = declaration.strip()
        if not declaration:
            continue
        if "{" in declaration:
            raise RuntimeError(f"nested aggregate in {type_name}: not handled")
        for declarator in _split_top_level(declaration, ","):
            pointer = re.search(r"\(\s*\*\s*(\w+)\s*\)", declarator)  # function pointer (*name)(...)
            if pointer:
                names.append(pointer.group(1))
                continue
            plain = re.sub(r"\[[^\]]*\]|:\s*\d+", "", declarator)
            identifiers = _IDENTIFIER.findall(plain)
            if not identifiers:
                raise RuntimeError(f"cannot read a member of {type_name}: {declarator!r}")
            names.append(identifiers[-1])
    return names


# --------------------------------------------------------------------------------------------
# The memory struct


_BANNER = (
    "/* Generated by forgepath (control/hybrid/osqp_codegen.py) from OSQP {version}'s embedded\n"
    " * code generation (mode 2, double): the workspace's global variables as members of one\n"
    " * caller-owned struct. Do not edit. */\n"
)


def _memory_header(definitions: Sequence[_Definition], prefix: str, shape: Mapping[str, int]) -> str:
    macro = prefix.upper() if prefix.endswith("_") else prefix.upper() + "_"  # FPQP_N, CTL_N
    guard = f"{macro}MEMORY_H"
    lines = [_BANNER.format(version=osqp.__version__), f"#ifndef {guard}", f"#define {guard}", ""]
    lines += [f'#include "{h}"' for h in _WORKSPACE_INCLUDES]
    lines += ["", "#ifdef __cplusplus", 'extern "C" {', "#endif", ""]
    lines.append("/* Problem shape: variables, constraint rows, stored entries of P (upper) and A. */")
    lines += [f"#define {macro}{key} {value}" for key, value in shape.items()]
    lines += ["", "/* All memory of one solver instance (OSQP's workspace variables, same names). Holds pointers",
              f" * into itself: initialise each instance with {prefix}memory_init, never copy one. */",
              "typedef struct {"]  # fmt: skip
    for d in definitions:
        # A zero-length array (e.g. P without entries) is not C99; one unused element stands in.
        lines.append(f"  {d.type} {d.name}{'' if d.dim is None else f'[{max(d.dim, 1)}]'};")
    lines += [f"}} {prefix}memory;", ""]
    lines += ["/* Sets *m to the solver state right after setup (as OSQP's codegen wrote it). */",
              f"void {prefix}memory_init({prefix}memory *m);", "",
              "/* The OSQP solver whose memory is *m, for osqp_update_data_vec / _mat, osqp_solve. */",
              f"OSQPSolver *{prefix}memory_solver({prefix}memory *m);", ""]  # fmt: skip
    lines += ["#ifdef __cplusplus", "}", "#endif", "", f"#endif /* {guard} */", ""]
    return "\n".join(lines)


def _memory_source(definitions: Sequence[_Definition], fields: Mapping[str, list[str]], prefix: str) -> str:
    names = {d.name for d in definitions}
    if f"{prefix}solver" not in names:
        raise RuntimeError(f"the generated workspace has no {prefix}solver")
    templates, body = [], ["  /* Arrays without initializer were zero (static storage); so is all of *m first. */",
                           "  memset(m, 0, sizeof *m);"]  # fmt: skip
    for d in definitions:
        if d.init is None:
            continue
        if d.dim is not None:
            if d.dim == 0:
                continue
            if _rewrite_references(d.init, names) != d.init:
                raise RuntimeError(f"array {d.name} is initialised from other workspace variables")
            template = f"{d.name}_init"
            if template in names:
                raise RuntimeError(f"template name {template} is a workspace variable")
            templates.append(f"static const {d.type} {template}[{d.dim}] = {d.init};")
            body.append(f"  memcpy(m->{d.name}, {template}, sizeof m->{d.name});")
        elif d.init.startswith("{"):
            init = _complete_initializer(_rewrite_references(d.init, names), fields[d.type], d.type)
            body.append(f"  m->{d.name} = ({d.type}){init};".replace("\n", "\n  "))
        else:
            body.append(f"  m->{d.name} = {_rewrite_references(d.init, names)};")
    lines = [_BANNER.format(version=osqp.__version__), "#include <string.h>", "",
             f'#include "{prefix}memory.h"', "",
             "/* Initial values of the workspace's arrays (read-only). */"]  # fmt: skip
    lines += templates
    lines += ["", f"void {prefix}memory_init({prefix}memory *m) {{"] + body + ["}", ""]
    lines += [f"OSQPSolver *{prefix}memory_solver({prefix}memory *m) {{", f"  return &m->{prefix}solver;", "}", ""]
    return "\n".join(lines)


# --------------------------------------------------------------------------------------------
# Patches to OSQP's copied sources


def _substitute(pattern: str, replacement: str, times: int = 1) -> Callable[[str], str]:
    """An edit replacing `pattern`, which must match exactly `times` times."""

    def edit(text: str) -> str:
        new, count = re.subn(pattern, replacement, text)
        if count != times:
            raise RuntimeError(f"OSQP source patch: {pattern!r} matched {count} times, expected {times}")
        return new

    return edit


def _message_table_width(text: str, name: str) -> int:
    """1 + the longest string of the message table `name` (``const char *name[] = {...};``)."""
    mt = re.search(rf"const\s+char\s*\*\s*{name}\s*\[\s*\]\s*=\s*\{{(.*?)\}};", _strip_comments(text), re.S)
    if mt is None:
        raise RuntimeError(f"OSQP source patch: table {name} not found")
    lengths = []
    for element in _split_top_level(mt.group(1), ","):
        literals = re.findall(r'"((?:\\.|[^"\\])*)"', element)
        if literals:  # adjacent literals concatenate
            lengths.append(sum(len(codecs.decode(s, "unicode_escape")) for s in literals))
    return max(lengths) + 1


def _message_table(name: str, width_source: str) -> Callable[[str], str]:
    """An edit turning ``const char *name[]`` (writable pointers: .data, or .data.rel.ro with
    -fPIC) into ``const char name[][width]`` (.rodata), in a definition or an extern declaration."""
    return _substitute(rf"const\s+char\s*\*\s*{name}\s*\[\s*\]", f"const char {name}[][{{{width_source}}}]")


@dataclass(frozen=True)
class _Patch:
    path: str  # relative to the generated root
    why: str
    edits: tuple[Callable[[str], str], ...]


_PATCHES = (
    _Patch("src/auxil.c", "OSQP_STATUS_MESSAGE as const char[][N] (read-only data, no writable pointers)",
           (_message_table("OSQP_STATUS_MESSAGE", "OSQP_STATUS_MESSAGE"),)),
    _Patch("src/error.c", "OSQP_ERROR_MESSAGE as const char[][N]",
           (_message_table("OSQP_ERROR_MESSAGE", "OSQP_ERROR_MESSAGE"),)),
    _Patch("inc/public/osqp_api_constants.h",
           "extern declarations of OSQP_STATUS_MESSAGE / OSQP_ERROR_MESSAGE as const char[][N]",
           (_message_table("OSQP_STATUS_MESSAGE", "OSQP_STATUS_MESSAGE"),
            _message_table("OSQP_ERROR_MESSAGE", "OSQP_ERROR_MESSAGE"))),
)  # fmt: skip


def _apply_patches(root: Path) -> None:
    """Apply _PATCHES to OSQP's copied sources under `root`; each patched file's first line says so."""
    widths = {
        "OSQP_STATUS_MESSAGE": _message_table_width((root / "src/auxil.c").read_text(), "OSQP_STATUS_MESSAGE"),
        "OSQP_ERROR_MESSAGE": _message_table_width((root / "src/error.c").read_text(), "OSQP_ERROR_MESSAGE"),
    }
    for patch in _PATCHES:
        path = root / patch.path
        text = path.read_text()
        for edit in patch.edits:
            text = edit(text)
        for name, width in widths.items():
            text = text.replace("{" + name + "}", str(width))
        path.write_text(f"/* forgepath patch (control/hybrid/osqp_codegen.py): {patch.why} */\n" + text)
