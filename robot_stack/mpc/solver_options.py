"""Options of the RTI solver and its reference solvers, read from a `[solver]` / `[codegen]` config."""

from __future__ import annotations

from dataclasses import dataclass, field

from robot_stack.config import Config
from robot_stack.codegen import CodegenOptions
from robot_stack.mpc.qp_backend import QP_SOLVERS


@dataclass
class SolverOptions:
    """qp_solver: 'hpipm' | 'proxqp' | 'proxqp-casadi' | 'hpipm-ocp' (qp_backend.py); shift: warm
    start by shifting the plan after each feedback.

    hpipm / proxqp: options handed to the QP solver (see CasADi's conic plugins; 'hpipm-ocp'
        takes the hpipm table, the same option names);
    sqp_max_iter, sqp_tol: full-SQP mode stops when max |dw| < sqp_tol;
    ipopt: options for the Ipopt reference solve (nlpsol keys, e.g. 'ipopt.tol'; a config's
        [ipopt] table holds Ipopt's own option names, prefixed on load);
    sqpmethod: options for CasADi's sqpmethod (benchmark comparison).
    """

    qp_solver: str = "hpipm"
    shift: bool = True
    hpipm: dict = field(default_factory=lambda: {"mode": "balance", "iter_max": 50})
    proxqp: dict = field(default_factory=lambda: {"eps_abs": 1e-8, "max_iter": 1000})
    sqp_max_iter: int = 100
    sqp_tol: float = 1e-9
    ipopt: dict = field(default_factory=lambda: {"ipopt.tol": 1e-12, "ipopt.max_iter": 500})
    sqpmethod: dict = field(default_factory=lambda: {"qpsol": "qrqp", "max_iter": 50})
    codegen: CodegenOptions = field(default_factory=CodegenOptions)

    def __post_init__(self) -> None:
        if self.qp_solver not in QP_SOLVERS:
            raise ValueError(f"qp_solver {self.qp_solver!r} unknown; use one of {QP_SOLVERS}")
        if self.sqp_max_iter < 1 or not self.sqp_tol > 0:
            raise ValueError("sqp_max_iter must be >= 1 and sqp_tol > 0")

    @classmethod
    def from_config(cls, cfg: Config) -> "SolverOptions":
        """From a table with keys qp_solver, shift, sqp_max_iter, sqp_tol and sub-tables
        hpipm, proxqp, ipopt, sqpmethod (passed through) and codegen."""
        d = cls()
        return cls(
            qp_solver=cfg.string("qp_solver", d.qp_solver, choices=QP_SOLVERS),
            shift=cfg.get("shift", d.shift, type=bool),
            hpipm={**d.hpipm, **cfg.table("hpipm", {}).to_dict()},
            proxqp={**d.proxqp, **cfg.table("proxqp", {}).to_dict()},
            sqp_max_iter=cfg.integer("sqp_max_iter", d.sqp_max_iter, min=1),
            sqp_tol=cfg.positive("sqp_tol", d.sqp_tol),
            ipopt={**d.ipopt, **_flat(cfg.table("ipopt", {}).to_dict(), "ipopt.")},
            sqpmethod={**d.sqpmethod, **_flat(cfg.table("sqpmethod", {}).to_dict())},
            codegen=CodegenOptions.from_config(cfg.table("codegen", {})),
        )


def _flat(d: dict, prefix: str = "") -> dict:
    """{'ipopt': {'tol': 1}} -> {'ipopt.tol': 1} (TOML tables to nlpsol's dotted option names)."""
    out = {}
    for k, v in d.items():
        if isinstance(v, dict):
            out.update(_flat(v, f"{prefix}{k}."))
        else:
            out[f"{prefix}{k}"] = v
    return out
