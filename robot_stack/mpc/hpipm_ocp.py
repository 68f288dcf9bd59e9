"""A thin ctypes binding of HPIPM's OCP-QP interface (d_ocp_qp_*), for the AVX2 build of hpipm_libraries.py.

HPIPM solves, for stages k = 0..N with states x_k (nx[k]) and inputs u_k (nu[k]),

    min  sum_k 0.5 [u_k; x_k]' [R_k S_k; S_k' Q_k] [u_k; x_k] + r_k' u_k + q_k' x_k
    s.t. x_{k+1} = A_k x_k + B_k u_k + b_k                      (k < N)
         lbu_k <= u_k[idxbu_k] <= ubu_k,  lbx_k <= x_k[idxbx_k] <= ubx_k
         lg_k <= C_k x_k + D_k u_k <= ug_k

(HPIPM's documented form; matrices column-major, S_k is nu x nx). A solver object
owns the five HPIPM objects (dim, qp, sol, ipm_arg, ipm_ws), each in one 64-byte aligned
block allocated when it is built; a solve allocates nothing:

    lib = load_library()                       # OSError if not installed / wrong build
    s = OcpQpSolver(lib, nx, nu, nbx, nbu, ng, {"mode": "balance", "iter_max": 50})
    s.bind(A=[...], B=[...], ...)              # per-stage float64 arrays, read by set_all()
    s.bind_solution(u=[...], x=[...])          # per-stage arrays get_all() writes into
    s.set_all(); status, iters = s.solve(); s.get_all()

Option names are those of CasADi's hpipm plugin (mode, iter_max, mu0, alpha_min,
res_g_max / res_b_max / res_d_max / res_m_max: the stationarity, equality, inequality
and complementarity tolerances, reg_prim, warm_start, pred_corr, ...); HPIPM's own
setter names (tol_stat, tol_eq, tol_ineq, tol_comp, ric_alg, ...) are accepted too.
Options with a d_ocp_qp_ipm_arg_set_* setter go through it; the rest (stat_max,
itref_pred_max, itref_corr_max, lq_fact, abs_form) are written into the argument
struct as CasADi does, through a mirror of the struct checked against
d_ocp_qp_ipm_arg_strsize().

Loading: CasADi's own hpipm plugin links a libhpipm.so of another HPIPM version under
the same soname. It is loaded first (casadi.load_conic), then these libraries by
absolute path with RTLD_LOCAL, blasfeo before hpipm: each plugin then resolves its own
HPIPM whichever is built first, and `load_library` checks with dladdr that the HPIPM
functions and the BLASFEO they call come from the cache folder.
"""

from __future__ import annotations

import ctypes
import os
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from robot_stack.mpc import hpipm_libraries as libs

MODES = {"speed_abs": 0, "speed": 1, "balance": 2, "robust": 3}
STATUS_NAMES = {0: "SUCCESS", 1: "MAX_ITER", 2: "MIN_STEP", 3: "NAN_SOL", 4: "INCONS_EQ"}
ALIGN = 64  # bytes; HPIPM aligns its floating-point data to cache lines inside each block

_P = ctypes.c_void_p
_I = ctypes.c_int
_SZ = ctypes.c_size_t


class _IpmArg(ctypes.Structure):
    """Mirror of `struct d_ocp_qp_ipm_arg` of the pinned HPIPM build (hpipm_d_ocp_qp_ipm.h)."""

    _fields_ = [(n, ctypes.c_double) for n in ("mu0", "alpha_min", "res_g_max", "res_b_max", "res_d_max",
                                               "res_m_max", "reg_prim", "lam_min", "t_min", "tau_min")] + \
               [(n, _I) for n in ("iter_max", "stat_max", "pred_corr", "cond_pred_corr", "itref_pred_max",
                                  "itref_corr_max", "warm_start", "square_root_alg", "lq_fact", "abs_form",
                                  "comp_dual_sol_eq", "comp_res_exit", "comp_res_pred", "split_step",
                                  "var_init_scheme", "t_lam_min", "mode")] + \
               [("memsize", _SZ)]


# option name -> (setter suffix or None for a struct field, field name, type)
_DOUBLE, _INT = float, int
OPTIONS: dict[str, tuple[str | None, str, type]] = {
    "mu0": ("mu0", "mu0", _DOUBLE),
    "alpha_min": ("alpha_min", "alpha_min", _DOUBLE),
    "res_g_max": ("tol_stat", "res_g_max", _DOUBLE),
    "res_b_max": ("tol_eq", "res_b_max", _DOUBLE),
    "res_d_max": ("tol_ineq", "res_d_max", _DOUBLE),
    "res_m_max": ("tol_comp", "res_m_max", _DOUBLE),
    "reg_prim": ("reg_prim", "reg_prim", _DOUBLE),
    "lam_min": ("lam_min", "lam_min", _DOUBLE),
    "t_min": ("t_min", "t_min", _DOUBLE),
    "tau_min": ("tau_min", "tau_min", _DOUBLE),
    "iter_max": ("iter_max", "iter_max", _INT),
    "warm_start": ("warm_start", "warm_start", _INT),
    "pred_corr": ("pred_corr", "pred_corr", _INT),
    "cond_pred_corr": ("cond_pred_corr", "cond_pred_corr", _INT),
    "ric_alg": ("ric_alg", "square_root_alg", _INT),
    "comp_dual_sol_eq": ("comp_dual_sol_eq", "comp_dual_sol_eq", _INT),
    "comp_res_exit": ("comp_res_exit", "comp_res_exit", _INT),
    "comp_res_pred": ("comp_res_pred", "comp_res_pred", _INT),
    "split_step": ("split_step", "split_step", _INT),
    "var_init_scheme": ("var_init_scheme", "var_init_scheme", _INT),
    "t_lam_min": ("t_lam_min", "t_lam_min", _INT),
    "stat_max": (None, "stat_max", _INT),
    "itref_pred_max": (None, "itref_pred_max", _INT),
    "itref_corr_max": (None, "itref_corr_max", _INT),
    "lq_fact": (None, "lq_fact", _INT),
    "abs_form": (None, "abs_form", _INT),
}
ALIASES = {"tol_stat": "res_g_max", "tol_eq": "res_b_max", "tol_ineq": "res_d_max", "tol_comp": "res_m_max",
           "square_root_alg": "ric_alg"}

_SIGNATURES: dict[str, tuple[type | None, list]] = {
    "d_ocp_qp_dim_strsize": (_SZ, []),
    "d_ocp_qp_dim_memsize": (_SZ, [_I]),
    "d_ocp_qp_dim_create": (None, [_I, _P, _P]),
    "d_ocp_qp_dim_set_all": (None, [_P] * 9),
    "d_ocp_qp_strsize": (_SZ, []),
    "d_ocp_qp_memsize": (_SZ, [_P]),
    "d_ocp_qp_create": (None, [_P, _P, _P]),
    "d_ocp_qp_set_all": (None, [_P] * 26),
    "d_ocp_qp_set_lb_mask": (None, [_I, _P, _P]),
    "d_ocp_qp_set_ub_mask": (None, [_I, _P, _P]),
    "d_ocp_qp_set_lg_mask": (None, [_I, _P, _P]),
    "d_ocp_qp_set_ug_mask": (None, [_I, _P, _P]),
    "d_ocp_qp_sol_strsize": (_SZ, []),
    "d_ocp_qp_sol_memsize": (_SZ, [_P]),
    "d_ocp_qp_sol_create": (None, [_P, _P, _P]),
    "d_ocp_qp_sol_get_all": (None, [_P] * 12),
    "d_ocp_qp_sol_set_u": (None, [_I, _P, _P]),
    "d_ocp_qp_sol_set_x": (None, [_I, _P, _P]),
    "d_ocp_qp_ipm_arg_strsize": (_SZ, []),
    "d_ocp_qp_ipm_arg_memsize": (_SZ, [_P]),
    "d_ocp_qp_ipm_arg_create": (None, [_P, _P, _P]),
    "d_ocp_qp_ipm_arg_set_default": (None, [_I, _P]),
    "d_ocp_qp_ipm_ws_strsize": (_SZ, []),
    "d_ocp_qp_ipm_ws_memsize": (_SZ, [_P, _P]),
    "d_ocp_qp_ipm_ws_create": (None, [_P, _P, _P, _P]),
    "d_ocp_qp_ipm_solve": (None, [_P, _P, _P, _P]),
    "d_ocp_qp_ipm_get_status": (None, [_P, _P]),
    "d_ocp_qp_ipm_get_iter": (None, [_P, _P]),
    "d_ocp_qp_ipm_get_max_res_stat": (None, [_P, _P]),
    "d_ocp_qp_ipm_get_max_res_eq": (None, [_P, _P]),
    "d_ocp_qp_ipm_get_max_res_ineq": (None, [_P, _P]),
    "d_ocp_qp_ipm_get_max_res_comp": (None, [_P, _P]),
}
for _setter, _field, _kind in OPTIONS.values():
    if _setter is not None:
        _SIGNATURES[f"d_ocp_qp_ipm_arg_set_{_setter}"] = (None, [_P, _P])


class _DlInfo(ctypes.Structure):
    _fields_ = [("dli_fname", ctypes.c_char_p), ("dli_fbase", _P), ("dli_sname", ctypes.c_char_p),
                ("dli_saddr", _P)]


def _defining_file(address: int) -> str:
    """The shared object that holds `address` (dladdr), '' if unknown."""
    libc = ctypes.CDLL(None)
    info = _DlInfo()
    if not libc.dladdr(_P(address), ctypes.byref(info)) or not info.dli_fname:
        return ""
    return os.path.realpath(info.dli_fname.decode())


class HpipmLibrary:
    """libhpipm.so and libblasfeo.so of one folder, loaded locally, with typed functions."""

    def __init__(self, directory: Path) -> None:
        self.directory = Path(directory)
        blasfeo_path = os.path.realpath(self.directory / libs.BLASFEO_LIBRARY)
        hpipm_path = os.path.realpath(self.directory / libs.HPIPM_LIBRARY)
        _load_casadi_plugin_first()
        self.blasfeo = ctypes.CDLL(blasfeo_path, mode=os.RTLD_LOCAL | os.RTLD_NOW)
        self.hpipm = ctypes.CDLL(hpipm_path, mode=os.RTLD_LOCAL | os.RTLD_NOW)
        self.f: dict[str, ctypes._CFuncPtr] = {}
        for name, (restype, argtypes) in _SIGNATURES.items():
            try:
                fn = getattr(self.hpipm, name)
            except AttributeError as exc:
                raise OSError(f"{hpipm_path} has no {name}: not the pinned HPIPM build") from exc
            fn.restype, fn.argtypes = restype, argtypes
            self.f[name] = fn
        # The functions and the BLASFEO they call are the cache folder's (not CasADi's).
        try:
            blas_symbol = self.hpipm.blasfeo_dgemm_nt   # looked up in HPIPM's own dependencies
        except AttributeError as exc:
            raise OSError(f"{hpipm_path} does not reach BLASFEO's blasfeo_dgemm_nt") from exc
        solve_file = _defining_file(ctypes.cast(self.f["d_ocp_qp_ipm_solve"], _P).value)
        blas_file = _defining_file(ctypes.cast(blas_symbol, _P).value)
        if solve_file and solve_file != hpipm_path:
            raise OSError(f"d_ocp_qp_ipm_solve resolves to {solve_file}, not {hpipm_path}")
        if blas_file and blas_file != blasfeo_path:
            raise OSError(f"libhpipm's BLASFEO resolves to {blas_file}, not {blasfeo_path}")
        arg_size = self.f["d_ocp_qp_ipm_arg_strsize"]()
        if arg_size != ctypes.sizeof(_IpmArg):
            raise OSError(f"struct d_ocp_qp_ipm_arg has {arg_size} bytes, the binding expects "
                          f"{ctypes.sizeof(_IpmArg)}: not the pinned HPIPM build")
        buf = ctypes.create_string_buffer(256)
        fn = self.blasfeo.blasfeo_processor_library_string
        fn.restype, fn.argtypes = None, [ctypes.c_char_p]
        fn(buf)
        self.blasfeo_features = buf.value.decode(errors="replace").strip()

    def describe(self) -> str:
        """One line: the folder and the CPU features BLASFEO was built for."""
        return f"HPIPM + BLASFEO ({self.blasfeo_features or 'features unknown'}) from {self.directory}"


def _load_casadi_plugin_first() -> None:
    """Load CasADi's hpipm plugin (and its libhpipm.so) before ours, so it never binds to ours."""
    try:
        import casadi
    except ImportError:   # no CasADi: nothing to collide with
        return
    casadi.has_conic("hpipm")  # loads the plugin library (no registration, no warning); False if absent


_LOADED: dict[Path, HpipmLibrary] = {}


def load_library(directory: Path | None = None) -> HpipmLibrary:
    """The libraries of `directory` (default hpipm_libraries.library_dir()), loaded once per process.

    OSError if they are absent, do not load, or are not the pinned build.
    """
    directory = Path(directory or libs.library_dir()).resolve()
    if directory not in _LOADED:
        if not libs.installed(directory):
            raise OSError(f"HPIPM libraries not installed in {directory} (run `{libs.SETUP_HINT}`)")
        _LOADED[directory] = HpipmLibrary(directory)
    return _LOADED[directory]


def _aligned(nbytes: int) -> tuple[np.ndarray, int]:
    """A zeroed byte block of at least `nbytes` and its ALIGN-aligned start address."""
    block = np.zeros(int(nbytes) + ALIGN, dtype=np.uint8)
    address = block.ctypes.data
    return block, address + (-address) % ALIGN


def _address(a: np.ndarray) -> int:
    return int(a.ctypes.data)


class OcpQpSolver:
    """HPIPM's IPM on one OCP-QP of fixed dimensions (see the module docstring).

    nx, nu, nbx, nbu, ng: per-stage sizes, N+1 entries each (nu[N] is normally 0).
    options: CasADi hpipm-plugin option names (OPTIONS, ALIASES); 'mode' picks the
    defaults (default 'robust', as in CasADi's plugin).
    """

    def __init__(self, lib: HpipmLibrary, nx: Sequence[int], nu: Sequence[int], nbx: Sequence[int],
                 nbu: Sequence[int], ng: Sequence[int], options: dict | None = None) -> None:
        self.lib = lib
        f = lib.f
        self.N = N = len(nx) - 1
        if N < 1 or any(len(v) != N + 1 for v in (nu, nbx, nbu, ng)):
            raise ValueError("nx, nu, nbx, nbu, ng need N+1 >= 2 entries each")
        self.nx, self.nu, self.nbx, self.nbu, self.ng = (np.array(v, dtype=np.int32) for v in (nx, nu, nbx, nbu, ng))
        self.nb = self.nbx + self.nbu
        self._zeros = np.zeros(N + 1, dtype=np.int32)
        self._blocks: list[np.ndarray] = []   # every block HPIPM points into, kept alive

        def struct(strsize: str) -> int:
            block, address = _aligned(f[strsize]())
            self._blocks.append(block)
            return address

        def memory(size: int) -> int:
            block, address = _aligned(size)
            self._blocks.append(block)
            return address

        self.dim = struct("d_ocp_qp_dim_strsize")
        f["d_ocp_qp_dim_create"](N, self.dim, memory(f["d_ocp_qp_dim_memsize"](N)))
        f["d_ocp_qp_dim_set_all"](*(_address(v) for v in (self.nx, self.nu, self.nbx, self.nbu, self.ng,
                                                          self._zeros, self._zeros, self._zeros)), self.dim)
        self.qp = struct("d_ocp_qp_strsize")
        f["d_ocp_qp_create"](self.dim, self.qp, memory(f["d_ocp_qp_memsize"](self.dim)))
        self.sol = struct("d_ocp_qp_sol_strsize")
        f["d_ocp_qp_sol_create"](self.dim, self.sol, memory(f["d_ocp_qp_sol_memsize"](self.dim)))
        self.arg = struct("d_ocp_qp_ipm_arg_strsize")
        f["d_ocp_qp_ipm_arg_create"](self.dim, self.arg, memory(f["d_ocp_qp_ipm_arg_memsize"](self.dim)))
        self.options = self._apply_options(dict(options or {}))
        self.ws = struct("d_ocp_qp_ipm_ws_strsize")
        f["d_ocp_qp_ipm_ws_create"](self.dim, self.arg, self.ws, memory(f["d_ocp_qp_ipm_ws_memsize"](self.dim, self.arg)))

        self._status, self._iter = _I(0), _I(0)
        self._p_status, self._p_iter = _address_of(self._status), _address_of(self._iter)
        self._res = np.zeros(4)
        self._set_all_args: tuple | None = None
        self._get_all_args: tuple | None = None
        self._solve_args = (self.qp, self.sol, self.arg, self.ws)
        self._solve_fn, self._status_fn, self._iter_fn = (f["d_ocp_qp_ipm_solve"], f["d_ocp_qp_ipm_get_status"],
                                                          f["d_ocp_qp_ipm_get_iter"])

    # -- options ---------------------------------------------------------------------------
    def _apply_options(self, options: dict) -> dict:
        """set_default(mode), then each option through its setter or struct field; the options applied."""
        f = self.lib.f
        mode = str(options.pop("mode", "robust"))
        if mode not in MODES:
            raise ValueError(f"hpipm mode {mode!r} unknown; use one of {tuple(MODES)}")
        f["d_ocp_qp_ipm_arg_set_default"](MODES[mode], self.arg)
        arg = _IpmArg.from_address(self.arg)
        applied = {"mode": mode}
        for key, value in options.items():
            name = ALIASES.get(key, key)
            if name not in OPTIONS:
                raise ValueError(f"hpipm option {key!r} unknown; known: {sorted(OPTIONS) + sorted(ALIASES)}")
            setter, field, kind = OPTIONS[name]
            value = kind(value)
            if setter is None:
                setattr(arg, field, value)
            else:
                box = ctypes.c_double(value) if kind is float else _I(value)
                f[f"d_ocp_qp_ipm_arg_set_{setter}"](ctypes.byref(box), self.arg)
            applied[name] = value
        return applied

    def arg_value(self, field: str) -> float | int:
        """A field of the IPM argument struct as set now (e.g. 'iter_max', 'res_g_max')."""
        return getattr(_IpmArg.from_address(self.arg), field)

    # -- data ------------------------------------------------------------------------------
    def bind(self, A: Sequence[np.ndarray], B: Sequence[np.ndarray], b: Sequence[np.ndarray],
             Q: Sequence[np.ndarray], S: Sequence[np.ndarray], R: Sequence[np.ndarray],
             q: Sequence[np.ndarray], r: Sequence[np.ndarray],
             idxbx: Sequence[np.ndarray], lbx: Sequence[np.ndarray], ubx: Sequence[np.ndarray],
             idxbu: Sequence[np.ndarray], lbu: Sequence[np.ndarray], ubu: Sequence[np.ndarray],
             C: Sequence[np.ndarray], D: Sequence[np.ndarray], lg: Sequence[np.ndarray],
             ug: Sequence[np.ndarray]) -> None:
        """The per-stage arrays `set_all` reads (A, B, b: N entries; the rest N+1).

        Matrices are flat float64 arrays in column-major order (A nx[k+1] x nx[k], B
        nx[k+1] x nu[k], Q nx x nx, S nu x nx, R nu x nu, C ng x nx, D ng x nu); idx*
        are int32. The arrays are read in place at every `set_all`, so write new data into
        them (views into the caller's buffers) rather than rebinding.
        """
        N, nx, nu, ng, nbx, nbu = self.N, self.nx, self.nu, self.ng, self.nbx, self.nbu
        sizes = {
            "A": [nx[k + 1] * nx[k] for k in range(N)], "B": [nx[k + 1] * nu[k] for k in range(N)],
            "b": [nx[k + 1] for k in range(N)],
            "Q": nx * nx, "S": nu * nx, "R": nu * nu, "q": nx, "r": nu,
            "lbx": nbx, "ubx": nbx, "lbu": nbu, "ubu": nbu, "C": ng * nx, "D": ng * nu, "lg": ng, "ug": ng,
        }
        given = {"A": A, "B": B, "b": b, "Q": Q, "S": S, "R": R, "q": q, "r": r, "lbx": lbx, "ubx": ubx,
                 "lbu": lbu, "ubu": ubu, "C": C, "D": D, "lg": lg, "ug": ug}
        self._bound = {}
        tables = {}
        for name, arrays in given.items():
            want = list(sizes[name])
            arrays = list(arrays)
            if len(arrays) != len(want):
                raise ValueError(f"{name}: {len(arrays)} stages given, {len(want)} expected")
            for k, (a, n) in enumerate(zip(arrays, want)):
                _check_array(a, np.float64, int(n), f"{name}[{k}]")
            tables[name] = self._pointer_table(arrays)
        for name, arrays, want in (("idxbx", idxbx, nbx), ("idxbu", idxbu, nbu)):
            arrays = list(arrays)
            if len(arrays) != N + 1:
                raise ValueError(f"{name}: {len(arrays)} stages given, {N + 1} expected")
            for k, a in enumerate(arrays):
                _check_array(a, np.int32, int(want[k]), f"{name}[{k}]")
            tables[name] = self._pointer_table(arrays)
        # no soft constraints (ns = 0): Zl, Zu, zl, zu, idxs, ls, us are never read
        none = self._pointer_table([self._zeros] * (N + 1))
        self._set_all_args = tuple(_P(v) for v in (
            tables["A"], tables["B"], tables["b"], tables["Q"], tables["S"], tables["R"], tables["q"], tables["r"],
            tables["idxbx"], tables["lbx"], tables["ubx"], tables["idxbu"], tables["lbu"], tables["ubu"],
            tables["C"], tables["D"], tables["lg"], tables["ug"], none, none, none, none, none, none, none,
            self.qp))

    def bind_solution(self, u: Sequence[np.ndarray], x: Sequence[np.ndarray]) -> None:
        """The per-stage float64 arrays `get_all` writes u_k (nu[k]) and x_k (nx[k]) into."""
        N = self.N
        u, x = list(u), list(x)
        if len(u) != N + 1 or len(x) != N + 1:
            raise ValueError("bind_solution needs N+1 arrays for u and for x")
        for k in range(N + 1):
            _check_array(u[k], np.float64, int(self.nu[k]), f"u[{k}]")
            _check_array(x[k], np.float64, int(self.nx[k]), f"x[{k}]")
        # duals land in buffers of their own
        self.pi = [np.zeros(int(self.nx[k + 1])) for k in range(N)] + [np.zeros(0)]
        self.lam_lb = [np.zeros(int(n)) for n in self.nb]
        self.lam_ub = [np.zeros(int(n)) for n in self.nb]
        self.lam_lg = [np.zeros(int(n)) for n in self.ng]
        self.lam_ug = [np.zeros(int(n)) for n in self.ng]
        empty = self._pointer_table([np.zeros(1)] * (N + 1))
        self._get_all_args = tuple(_P(v) for v in (
            self.sol, self._pointer_table(u), self._pointer_table(x), empty, empty, self._pointer_table(self.pi),
            self._pointer_table(self.lam_lb), self._pointer_table(self.lam_ub), self._pointer_table(self.lam_lg),
            self._pointer_table(self.lam_ug), empty, empty))

    def _pointer_table(self, arrays: Sequence[np.ndarray]) -> int:
        """An array of the arrays' data addresses (a C `double **` / `int **`); its address."""
        for a in arrays:
            self._blocks.append(a)
        table = np.array([_address(a) if a.size else _address(self._zeros) for a in arrays], dtype=np.uintp)
        self._blocks.append(table)
        return _address(table)

    def set_all(self) -> None:
        """Copy every bound array into HPIPM's QP (d_ocp_qp_set_all)."""
        if self._set_all_args is None:
            raise RuntimeError("bind() the QP data first")
        self.lib.f["d_ocp_qp_set_all"](*self._set_all_args)

    def set_mask(self, kind: str, stage: int, mask: np.ndarray) -> None:
        """Constraint mask of one stage (1.0 active, 0.0 ignored): kind 'lb' / 'ub' ([u bounds, x
        bounds], nbu + nbx entries) or 'lg' / 'ug' (ng entries)."""
        if kind not in ("lb", "ub", "lg", "ug"):
            raise ValueError(f"mask kind must be lb, ub, lg or ug, got {kind!r}")
        n = int(self.nb[stage] if kind in ("lb", "ub") else self.ng[stage])
        mask = np.ascontiguousarray(mask, dtype=np.float64)
        if mask.size != n:
            raise ValueError(f"{kind} mask of stage {stage}: {mask.size} entries, {n} expected")
        if n:
            self.lib.f[f"d_ocp_qp_set_{kind}_mask"](stage, _address(mask), self.qp)

    def set_initial_guess(self, stage: int, u: np.ndarray, x: np.ndarray) -> None:
        """Primal guess of one stage (read when warm_start >= 1)."""
        u = np.ascontiguousarray(u, dtype=np.float64)
        x = np.ascontiguousarray(x, dtype=np.float64)
        if u.size:
            self.lib.f["d_ocp_qp_sol_set_u"](stage, _address(u), self.sol)
        self.lib.f["d_ocp_qp_sol_set_x"](stage, _address(x), self.sol)

    # -- solve -------------------------------------------------------------------------------
    def solve(self) -> tuple[int, int]:
        """d_ocp_qp_ipm_solve on the QP as set; (status, iterations). Status 0 is SUCCESS."""
        self._solve_fn(*self._solve_args)
        self._status_fn(self.ws, self._p_status)
        self._iter_fn(self.ws, self._p_iter)
        return self._status.value, self._iter.value

    def get_all(self) -> None:
        """Write the solution into the arrays of `bind_solution` (and the duals into pi, lam_*)."""
        if self._get_all_args is None:
            raise RuntimeError("bind_solution() first")
        self.lib.f["d_ocp_qp_sol_get_all"](*self._get_all_args)

    def residuals(self) -> dict[str, float]:
        """Max-norm residuals of the last solve: stationarity, equality, inequality, complementarity."""
        out = {}
        for i, name in enumerate(("stat", "eq", "ineq", "comp")):
            self.lib.f[f"d_ocp_qp_ipm_get_max_res_{name}"](self.ws, _address(self._res[i:]))
            out[name] = float(self._res[i])
        return out


def _address_of(c: ctypes._SimpleCData) -> int:
    return ctypes.addressof(c)


def _check_array(a: np.ndarray, dtype, n: int, what: str) -> None:
    if not isinstance(a, np.ndarray) or a.dtype != dtype or a.ndim != 1 or not a.flags.c_contiguous:
        raise ValueError(f"{what}: need a contiguous 1-D {np.dtype(dtype).name} array")
    if a.size != n:
        raise ValueError(f"{what}: {a.size} entries, {n} expected")
