"""OSQP's embedded code with its workspace in a caller-owned struct (control/hybrid/osqp_codegen.py).

The QP has the controller's shape: x = [qdd (6), tau (6)], P a dense upper 6x6 block for qdd
and 1e-9 on the tau diagonal; A = dynamics rows [M, -I] (l = u), torque bounds on tau,
position and velocity bounds on qdd (identity rows). The generated code is built as the
controller's would be (OSQP's own sources with -std=c99, the generated memory struct and the
harness with -std=c99 -Wall -Wextra -Werror, -O2) with the C harness
tests/osqp_embedded_harness.c, loaded with ctypes, and compared with the Python extension.
gcc is required: without it these tests fail.
"""

from __future__ import annotations

import ctypes
import re
import shutil
import subprocess
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np
import osqp
import pytest
import scipy.sparse as sp

from forgepath.control.hybrid.osqp_codegen import EmbeddedQp, check_settings, generate_embedded_qp

HARNESS = Path(__file__).with_name("osqp_embedded_harness.c")
STRICT = ("-std=c99", "-Wall", "-Wextra", "-Werror")
NV = 6
STEPS = 200
TORQUE_MAX = 60.0  # N m
# The controller's settings (control/hybrid/qp.py QpSettings) with the rho interval chosen by OSQP at
# setup (0: 4 * check_termination), which must agree too.
SETTINGS = dict(eps_abs=1e-5, eps_rel=1e-5, max_iter=1000, check_termination=5, polishing=False,
                warm_starting=True, adaptive_rho_interval=0)  # fmt: skip


def _pattern_csc(pattern: np.ndarray, dense: np.ndarray) -> sp.csc_matrix:
    """CSC with exactly the entries of `pattern` stored (zeros included), values from `dense`."""
    cols, rows = np.nonzero(pattern.T)
    matrix = sp.csc_matrix((np.ones(len(rows)), (rows, cols)), shape=pattern.shape)
    matrix.data[:] = dense[rows, cols]
    return matrix


P_PATTERN = np.zeros((2 * NV, 2 * NV), dtype=bool)
P_PATTERN[:NV, :NV] = np.triu(np.ones((NV, NV), dtype=bool))
P_PATTERN[NV:, NV:] = np.eye(NV, dtype=bool)
A_PATTERN = np.zeros((4 * NV, 2 * NV), dtype=bool)
A_PATTERN[:NV] = True  # [M, -I]: M dense (tau block: only the diagonal)
A_PATTERN[:NV, NV:] = np.eye(NV, dtype=bool)
A_PATTERN[NV : 2 * NV, NV:] = np.eye(NV, dtype=bool)  # torque bounds
A_PATTERN[2 * NV : 3 * NV, :NV] = np.eye(NV, dtype=bool)  # joint position bounds on qdd
A_PATTERN[3 * NV :, :NV] = np.eye(NV, dtype=bool)  # joint velocity bounds on qdd


def qp_sequence(seed: int, steps: int = STEPS) -> list[dict[str, np.ndarray]]:
    """`steps` slowly changing QPs (random walks on M, the cost, the bias and the bounds) whose
    torque and qdd bounds are active in some steps; Px / Ax in the CSC order of the patterns."""
    rng = np.random.default_rng(seed)
    B, C = rng.normal(size=(2, NV, NV))
    target = rng.normal(scale=6.0, size=NV)  # unconstrained qdd, rad/s^2
    bias = rng.normal(scale=8.0, size=NV)  # h, N m
    width = rng.uniform(7.0, 12.0, size=(2, 2, NV))  # |bounds| on qdd: (position, velocity) x (low, up)
    problems = []
    for _ in range(steps):
        B += rng.normal(scale=0.02, size=B.shape)
        C += rng.normal(scale=0.02, size=C.shape)
        target += rng.normal(scale=0.4, size=NV)
        bias += rng.normal(scale=0.3, size=NV)
        width = np.clip(width + rng.normal(scale=0.2, size=width.shape), 6.0, 14.0)
        M = B @ B.T + 6.0 * np.eye(NV)  # SPD; |M^-1 bias| < 6: always feasible
        H = C @ C.T + np.eye(NV)
        P = np.zeros((2 * NV, 2 * NV))
        P[:NV, :NV], P[NV:, NV:] = H, 1e-9 * np.eye(NV)
        A = np.zeros(A_PATTERN.shape)
        A[:NV, :NV], A[:NV, NV:] = M, -np.eye(NV)
        A[NV : 2 * NV, NV:] = np.eye(NV)
        A[2 * NV : 3 * NV, :NV] = A[3 * NV :, :NV] = np.eye(NV)
        l = np.concatenate([-bias, np.full(NV, -TORQUE_MAX), -width[0, 0], -width[1, 0]])
        u = np.concatenate([-bias, np.full(NV, TORQUE_MAX), width[0, 1], width[1, 1]])
        cols, rows = np.nonzero(P_PATTERN.T)
        a_cols, a_rows = np.nonzero(A_PATTERN.T)
        problems.append(dict(Px=P[rows, cols].copy(), Ax=A[a_rows, a_cols].copy(),
                             q=np.concatenate([-H @ target, np.zeros(NV)]), l=l, u=u, P=P, A=A))  # fmt: skip
    return problems


def python_solver(first: dict[str, np.ndarray]) -> osqp.OSQP:
    solver = osqp.OSQP(algebra="builtin")
    solver.setup(_pattern_csc(P_PATTERN, first["P"]), first["q"], _pattern_csc(A_PATTERN, first["A"]),
                 first["l"], first["u"], **check_settings(SETTINGS))  # fmt: skip
    return solver


def python_results(problems, setup_problem):
    solver = python_solver(setup_problem)
    xs, ys, iters, statuses, rho_updates = [], [], [], [], []
    for p in problems:
        solver.update(q=p["q"], l=p["l"], u=p["u"], Px=p["Px"], Ax=p["Ax"])
        result = solver.solve(raise_error=False)
        xs.append(np.array(result.x))
        ys.append(np.array(result.y))
        iters.append(result.info.iter)
        statuses.append(result.info.status_val)
        rho_updates.append(result.info.rho_updates)
    return np.array(xs), np.array(ys), np.array(iters), np.array(statuses), np.array(rho_updates)


def _gcc() -> str:
    gcc = shutil.which("gcc")
    assert gcc is not None, "gcc is required to build the embedded OSQP code"
    return gcc


def _compile_objects(qp: EmbeddedQp, out: Path, flags: tuple[str, ...], extra: tuple[str, ...] = ()) -> list[Path]:
    """Each source (OSQP's, <prefix>memory.c and the harness) to an object in `out`, in parallel."""
    out.mkdir()
    includes = [f"-I{d}" for d in qp.include_dirs]
    sources = list(qp.sources) + [HARNESS]

    def build(source: Path) -> Path:
        obj = out / (source.stem + ".o")
        strict = STRICT if source == HARNESS or source.name.endswith("memory.c") else ("-std=c99",)
        run = subprocess.run([_gcc(), *strict, *flags, *extra, *includes, "-c", str(source), "-o", str(obj)],
                             capture_output=True, text=True)  # fmt: skip
        assert run.returncode == 0, f"{source.name}:\n{run.stderr}"
        return obj

    with ThreadPoolExecutor(max_workers=2) as pool:
        return list(pool.map(build, sources))


@pytest.fixture(scope="module")
def setup_problem():
    return qp_sequence(seed=100, steps=1)[0]


@pytest.fixture(scope="module")
def generated(tmp_path_factory, setup_problem) -> EmbeddedQp:
    p = setup_problem
    directory = tmp_path_factory.mktemp("embedded") / "qp"
    return generate_embedded_qp(_pattern_csc(P_PATTERN, p["P"]), p["q"], _pattern_csc(A_PATTERN, p["A"]),
                                p["l"], p["u"], SETTINGS, directory)  # fmt: skip


@pytest.fixture(scope="module")
def objects(generated, tmp_path_factory) -> list[Path]:
    return _compile_objects(generated, tmp_path_factory.mktemp("obj") / "o2", ("-O2", "-fPIC"))


class Harness:
    """The harness shared library through ctypes: memories and steps."""

    def __init__(self, library: Path, qp: EmbeddedQp):
        self.lib = ctypes.CDLL(str(library))
        self.lib.mem_size.restype = ctypes.c_size_t
        self.qp = qp

    def memory(self) -> ctypes.Array:
        memory = ctypes.create_string_buffer(self.lib.mem_size())
        self.lib.init(memory)
        return memory

    def step(self, memory, p) -> tuple[np.ndarray, np.ndarray, int, int]:
        x, y = np.zeros(self.qp.n), np.zeros(self.qp.m)
        it, status = ctypes.c_int(), ctypes.c_int()
        ptr = lambda a: np.ascontiguousarray(a, dtype=np.float64).ctypes.data_as(ctypes.c_void_p)  # noqa: E731
        error = self.lib.solve(memory, ptr(p["Px"]), ptr(p["Ax"]), ptr(p["q"]), ptr(p["l"]), ptr(p["u"]),
                               ptr(x), ptr(y), ctypes.byref(it), ctypes.byref(status))  # fmt: skip
        assert error == 0
        return x, y, it.value, status.value

    def run(self, problems, memory=None):
        memory = self.memory() if memory is None else memory
        results = [self.step(memory, p) for p in problems]
        return tuple(np.array([r[i] for r in results]) for i in range(4))  # x, y, iterations, statuses


@pytest.fixture(scope="module")
def harness(objects, generated, tmp_path_factory) -> Harness:
    library = tmp_path_factory.mktemp("lib") / "harness.so"
    subprocess.run([_gcc(), "-shared", *map(str, objects), "-o", str(library), "-lm"], check=True)
    return Harness(library, generated)


def test_generated_files_and_shape(generated):
    d = generated.directory
    assert (generated.n, generated.m, generated.P_nnz, generated.A_nnz) == (12, 24, 27, 60)
    assert generated.header.exists() and all(s.exists() for s in generated.sources)
    assert not list(d.glob("*workspace*")) and not (d / "emosqp.c").exists()  # no global definitions left
    assert not [p for p in d.parent.iterdir() if p.name.startswith(".qp.")]  # staging dir renamed away
    memory_c = (d / "fpqp_memory.c").read_text()
    assert "&m->fpqp_data_P_csc" in memory_c and "m->fpqp_work_xz_tilde_val+" in memory_c
    # the only non-const file-scope definitions left are functions: none of "TYPE name[...] =" / "TYPE name ="
    assert not re.search(r"^(?!static const)\w+\s+\w+\s*(\[\d+\])?\s*=", memory_c, re.M)


def test_embedded_solves_agree_with_the_python_extension(harness, setup_problem):
    problems = qp_sequence(seed=1)
    x_py, y_py, it_py, status_py, rho_updates = python_results(problems, setup_problem)
    x_c, y_c, it_c, status_c = harness.run(problems)
    # the sequence exercises what it should: bounds active, rho adapted, all solved
    tau = x_py[:, NV:]
    assert (np.abs(tau) > TORQUE_MAX - 1e-3).any(axis=1).sum() >= 10
    qdd = x_py[:, :NV]
    upper = np.array([np.minimum(p["u"][2 * NV : 3 * NV], p["u"][3 * NV :]) for p in problems])
    lower = np.array([np.maximum(p["l"][2 * NV : 3 * NV], p["l"][3 * NV :]) for p in problems])
    assert ((qdd > upper - 1e-3) | (qdd < lower + 1e-3)).any(axis=1).sum() >= 10
    assert (rho_updates > 0).sum() >= 5
    assert (status_py == osqp.SolverStatus.OSQP_SOLVED).all()
    relative = np.abs(x_c - x_py).max(axis=1) / np.abs(x_py).max(axis=1)
    print(f"max relative difference of x: {relative.max():.3g}; bitwise equal: x {np.array_equal(x_c, x_py)}, "
          f"y {np.array_equal(y_c, y_py)}; "
          f"iterations {it_py.min()}..{it_py.max()} (median {np.median(it_py):.0f})")  # fmt: skip
    assert relative.max() <= 1e-9
    y_scale = np.maximum(np.abs(y_py).max(axis=1), 1.0)
    assert (np.abs(y_c - y_py).max(axis=1) / y_scale).max() <= 1e-9
    np.testing.assert_array_equal(it_c, it_py)
    np.testing.assert_array_equal(status_c, status_py)


def test_interleaved_memories_share_no_state(harness):
    first, second = qp_sequence(seed=2, steps=60), qp_sequence(seed=3, steps=60)
    alone = [harness.run(first), harness.run(second)]
    a, b = harness.memory(), harness.memory()
    together = [[], []]
    for pa, pb in zip(first, second):
        together[0].append(harness.step(a, pa))
        together[1].append(harness.step(b, pb))
    for run, steps in zip(alone, together):
        np.testing.assert_array_equal(np.array([s[0] for s in steps]), run[0])
        np.testing.assert_array_equal(np.array([s[1] for s in steps]), run[1])
        np.testing.assert_array_equal(np.array([s[2] for s in steps]), run[2])
    assert not np.array_equal(alone[0][0], alone[1][0])  # the two sequences differ


def _writable_sections(obj: Path) -> list[str]:
    """Allocated writable sections (flags W and A) of nonzero size in an object file."""
    listing = subprocess.run(["readelf", "-S", "-W", str(obj)], check=True, capture_output=True, text=True).stdout
    found = []
    for mt in re.finditer(r"\]\s+(\S+)\s+\S+\s+[0-9a-f]+\s+[0-9a-f]+\s+([0-9a-f]+)\s+[0-9a-f]+\s+([A-Za-z]*)", listing):
        name, size, flags = mt.groups()
        if "W" in flags and "A" in flags and int(size, 16) > 0:
            found.append(f"{name} ({int(size, 16)} bytes)")
    return found


def test_no_writable_static_data(objects):
    assert shutil.which("nm") and shutil.which("readelf"), "binutils (nm, readelf) are required"
    for obj in objects:
        symbols = subprocess.run(["nm", str(obj)], check=True, capture_output=True, text=True).stdout
        writable = [line for line in symbols.splitlines() if re.match(r"\S*\s+[BbCDdGgSsVv]\s", line)]
        assert not writable, f"{obj.name}: writable data symbols {writable}"
        assert not _writable_sections(obj), f"{obj.name}: {_writable_sections(obj)}"


def _write_problems(path: Path, sequences) -> None:
    with path.open("wb") as f:
        for problems in sequences:
            for p in problems:
                f.write(np.concatenate([p["Px"], p["Ax"], p["q"], p["l"], p["u"]]).astype("<f8").tobytes())


def test_sanitizers_find_nothing(generated, harness, tmp_path):
    sanitize = ("-fsanitize=address,undefined", "-fno-sanitize-recover=all", "-fno-omit-frame-pointer", "-g", "-O1")
    objects = _compile_objects(generated, tmp_path / "asan", sanitize, ("-DHARNESS_MAIN",))
    exe = tmp_path / "harness_asan"
    subprocess.run([_gcc(), *sanitize, *map(str, objects), "-o", str(exe), "-lm"], check=True)
    sequences = [qp_sequence(seed=4, steps=80), qp_sequence(seed=5, steps=80)]
    _write_problems(tmp_path / "in.bin", sequences)
    env = {"ASAN_OPTIONS": "detect_leaks=1:abort_on_error=0:halt_on_error=1",
           "UBSAN_OPTIONS": "print_stacktrace=1:halt_on_error=1", "PATH": "/usr/bin:/bin"}  # fmt: skip
    run = subprocess.run([str(exe), "check", str(tmp_path / "in.bin"), "2", "80", str(tmp_path / "out.bin")],
                         capture_output=True, text=True, env=env, timeout=120)  # fmt: skip
    assert run.returncode == 0 and not run.stderr, run.stderr
    results = np.fromfile(tmp_path / "out.bin", dtype="<f8").reshape(80, 2, -1)
    for s, problems in enumerate(sequences):  # the same numbers as the -O2 build
        x, y, it, status = harness.run(problems)
        np.testing.assert_array_equal(results[:, s, : generated.n], x)
        np.testing.assert_array_equal(results[:, s, generated.n : generated.n + generated.m], y)
        np.testing.assert_array_equal(results[:, s, -2], it)
        np.testing.assert_array_equal(results[:, s, -1], status)


def test_settings_that_cannot_agree_are_refused(tmp_path, setup_problem):
    p = setup_problem
    args = (_pattern_csc(P_PATTERN, p["P"]), p["q"], _pattern_csc(A_PATTERN, p["A"]), p["l"], p["u"])
    for bad in (dict(polishing=True), dict(polish=True), dict(adaptive_rho=2), dict(solver_type="indirect"),
                dict(time_limit=0.01), dict(sigma=1e-6 / 3)):  # fmt: skip
        with pytest.raises(ValueError):
            generate_embedded_qp(*args, bad, tmp_path / "bad")
    lower = _pattern_csc(P_PATTERN.T, p["P"].T)
    with pytest.raises(ValueError, match="upper triangle"):
        generate_embedded_qp(lower, *args[1:], SETTINGS, tmp_path / "bad")
    (tmp_path / "full").mkdir()
    (tmp_path / "full" / "x").write_text("")
    with pytest.raises(FileExistsError):
        generate_embedded_qp(*args, SETTINGS, tmp_path / "full")
    assert not (tmp_path / "bad").exists()
    # adaptive_rho_interval = 0 is resolved at setup (4 * check_termination), not from timing
    assert check_settings(dict(adaptive_rho_interval=0)) == dict(adaptive_rho_interval=0, verbose=False)
