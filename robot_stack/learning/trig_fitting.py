"""Frequency search for trigonometric features: greedy grid selection, then Ipopt restarts.

The objective over frequencies has local minima about 1/(input range) apart, so
random starts alone find the best one only by luck (docs/platform-notes.md,
"Learning"). The search
here is deterministic first: frequencies are added one at a time, each chosen
as the best of a grid of candidates (axis-aligned frequencies from 0 up to
`max_cycles` cycles over each input's range, `grid_per_cycle` points per cycle,
plus seeded draws from a Gaussian spectral prior when z has several
dimensions), and all hyperparameters are polished by Ipopt after each addition.
The greedy result is restart 0; restarts 1.. start from frequencies drawn from
the spectral prior. The best objective wins.

Everything is computed with y scaled to unit RMS (so the variance bounds are
relative to the data); callers scale back.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from robot_stack.learning.hyperparameter_solver import HyperparameterSolver
from robot_stack.learning.predictive_objective import HyperLayout
from robot_stack.learning.trig_features import TrigFeatures

ProgressFn = Callable[[str], None]
# builds (objective expression, x symbol, layout) for given features and lambda map
ObjectiveBuilder = Callable[[TrigFeatures, np.ndarray], tuple]


@dataclass
class TrigSearchOptions:
    """Options of the frequency search; variance bounds are relative to the RMS of y squared."""

    n_restarts: int = 3
    bias: bool = False
    tie_lambda: bool = False
    max_cycles: float = 8.0
    grid_per_cycle: int = 8
    n_random_candidates: int | None = None
    spectral_scale: float | None = None
    max_iter: int = 100
    polish_iter: int = 40
    tol: float = 1e-8
    hessian: str = "exact"              # Hessian of the restarts' full solves
    polish_hessian: str = "limited-memory"  # cheap iterations for the greedy/refine polishes
    lam_bounds: tuple[float, float] = (1e-6, 1e4)
    noise_bounds: tuple[float, float] = (1e-6, 1e1)
    init_noise: float = 0.1
    # a candidate frequency is scored at the best of these (new-feature lambda, common noise) levels
    score_lams: tuple[float, ...] = (1.0,)
    score_noises: tuple[float, ...] = (0.01, 0.1)
    # after the greedy pass, each frequency in turn is searched again on the grid with the others fixed
    refine_passes: int = 2
    extra: dict = field(default_factory=dict)

    def __post_init__(self) -> None:
        if int(self.n_restarts) < 1:
            raise ValueError(f"n_restarts must be >= 1, got {self.n_restarts}")
        if self.max_cycles <= 0 or int(self.grid_per_cycle) < 1:
            raise ValueError("max_cycles must be > 0 and grid_per_cycle >= 1")
        for name in ("lam_bounds", "noise_bounds"):
            lo, hi = getattr(self, name)
            if not 0 < lo < hi:
                raise ValueError(f"{name} must satisfy 0 < low < high, got {(lo, hi)}")


def lam_map(n_frequencies: int, tied: bool, bias: bool) -> np.ndarray:
    """Feature-to-lambda map for [sin_1..E, cos_1..E, (1)]: identity, or sin/cos of one frequency tied."""
    e = n_frequencies
    p = 2 * e + (1 if bias else 0)
    if not tied:
        return np.eye(p)
    m = np.zeros((p, e + (1 if bias else 0)))
    for l in range(e):
        m[l, l] = m[e + l, l] = 1.0
    if bias:
        m[2 * e, e] = 1.0
    return m


def _set_log_lam(log_lam: np.ndarray, l: int, e: int, tied: bool, value: float) -> np.ndarray:
    """The free log-lambdas with those of frequency l (of e) set to `value`."""
    out = np.array(log_lam, dtype=float)
    out[l] = value
    if not tied:
        out[e + l] = value
    return out


def _extend_log_lam(log_lam: np.ndarray, e: int, tied: bool, bias: bool, value: float) -> np.ndarray:
    """The free log-lambdas after appending one frequency (its new entries set to `value`)."""
    if tied:
        return np.concatenate([log_lam[:e], [value], log_lam[e:]])
    return np.concatenate([log_lam[:e], [value], log_lam[e:2 * e], [value], log_lam[2 * e:]])


class _Problem:
    """One objective with E frequencies: its solver, layout and bounds."""

    def __init__(self, builder: ObjectiveBuilder, e: int, d: int, opts: TrigSearchOptions,
                 omega_upper: np.ndarray, max_iter: int, hessian: str) -> None:
        fm = TrigFeatures(np.zeros((e, d)), bias=opts.bias)
        expr, x, layout = builder(fm, lam_map(e, opts.tie_lambda, opts.bias))
        self.layout: HyperLayout = layout
        self.solver = HyperparameterSolver(expr, x, max_iter=max_iter, tol=opts.tol, hessian=hessian)
        self.e, self.d = e, d
        lo_om = np.tile(-omega_upper, (e, 1))
        lo_om[:, 0] = 0.0  # sign symmetry: w and -w give the same features up to the sign of K
        hi_om = np.tile(omega_upper, (e, 1))
        lam_lo, lam_hi = np.log(opts.lam_bounds)
        s_lo, s_hi = np.log(opts.noise_bounds)
        self.lbx = layout.pack(lo_om.flatten(order="F"), np.full(layout.n_lam, lam_lo), np.full(layout.n_tasks, s_lo))
        self.ubx = layout.pack(hi_om.flatten(order="F"), np.full(layout.n_lam, lam_hi), np.full(layout.n_tasks, s_hi))

    def pack(self, omega: np.ndarray, log_lam: np.ndarray, log_s2: np.ndarray) -> np.ndarray:
        return self.layout.pack(np.asarray(omega).flatten(order="F"), log_lam, log_s2)

    def unpack(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        th, ll, ls = self.layout.unpack(np.asarray(x))
        return th.reshape((self.e, self.d), order="F"), np.asarray(ll), np.asarray(ls)


def candidate_frequencies(z: np.ndarray, opts: TrigSearchOptions, rng: np.random.Generator) -> np.ndarray:
    """Grid of axis-aligned candidate frequencies (C, d), plus spectral-prior draws for d > 1."""
    d = z.shape[1]
    ranges = _ranges(z)
    n_grid = int(round(opts.max_cycles * opts.grid_per_cycle)) + 1
    cands = []
    for i in range(d):
        w = np.zeros((n_grid, d))
        w[:, i] = np.linspace(0.0, opts.max_cycles / ranges[i], n_grid)
        cands.append(w if i == 0 else w[1:])
    n_rand = opts.n_random_candidates if opts.n_random_candidates is not None else (0 if d == 1 else 32 * d)
    if n_rand:
        w = rng.normal(size=(int(n_rand), d)) * _spectral_scale(z, opts)
        w[w[:, 0] < 0] *= -1.0
        cands.append(w)
    return np.vstack(cands)


def _ranges(z: np.ndarray) -> np.ndarray:
    r = np.ptp(z, axis=0)
    return np.where(r > 0, r, 1.0)


def _spectral_scale(z: np.ndarray, opts: TrigSearchOptions) -> np.ndarray:
    if opts.spectral_scale is not None:
        return np.full(z.shape[1], float(opts.spectral_scale))
    return 2.0 / _ranges(z)


def search_frequencies(builder: ObjectiveBuilder, z_all: np.ndarray, n_frequencies: int, n_tasks: int,
                       seed: int, opts: TrigSearchOptions, progress: ProgressFn | None = None,
                       label: str = "") -> tuple[TrigFeatures, np.ndarray, np.ndarray, dict]:
    """Best (features, free log-lambdas, log noise variances, info) found by greedy search + restarts."""
    say = progress or (lambda s: None)
    rng = np.random.default_rng(seed)
    d = z_all.shape[1]
    omega_upper = 2.0 * opts.max_cycles / _ranges(z_all)
    cands = candidate_frequencies(z_all, opts, rng)
    t0 = time.perf_counter()

    # -- greedy forward selection, one frequency at a time ----------------------------------
    omega = np.zeros((0, d))
    log_lam = np.zeros(1 if opts.bias else 0)
    log_s2 = np.full(n_tasks, np.log(opts.init_noise))
    for e in range(1, n_frequencies + 1):
        prob = _Problem(builder, e, d, opts, omega_upper, opts.polish_iter, opts.polish_hessian)
        # score every candidate at a few neutral (lambda, noise) levels: the noise left
        # by the previous step would hide what a new frequency explains
        levels = [(lv, nv) for lv in opts.score_lams for nv in opts.score_noises]
        xs = np.column_stack([
            prob.pack(np.vstack([omega, c]),
                      _extend_log_lam(log_lam, e - 1, opts.tie_lambda, opts.bias, np.log(lv)),
                      np.full(n_tasks, np.log(nv)))
            for c in cands for lv, nv in levels])
        vals = prob.solver.values(xs)
        vals[~np.isfinite(vals)] = np.inf
        best = int(np.argmin(vals))
        res = prob.solver.solve(xs[:, best], prob.lbx, prob.ubx)
        omega, log_lam, log_s2 = prob.unpack(res.x)
        say(f"{label}greedy: frequency {e}/{n_frequencies} = "
            f"{np.array2string(cands[best // len(levels)], precision=3)} from {len(cands)} candidates "
            f"(score {vals[best]:.5f}) -> objective {res.objective:.5f}")

    # -- refinement: re-search each frequency on the grid with the others fixed ------------
    prob = _Problem(builder, n_frequencies, d, opts, omega_upper, opts.polish_iter, opts.polish_hessian)
    current = prob.solver.value(prob.pack(omega, log_lam, log_s2))
    for sweep in range(int(opts.refine_passes) if n_frequencies > 1 else 0):
        improved = False
        for l in range(n_frequencies):
            levels = [(lv, nv) for lv in opts.score_lams for nv in opts.score_noises]
            xs = []
            for c in cands:
                om = omega.copy()
                om[l] = c
                for lv, nv in levels:
                    xs.append(prob.pack(om, _set_log_lam(log_lam, l, n_frequencies, opts.tie_lambda, np.log(lv)),
                                        np.full(n_tasks, np.log(nv))))
            xs = np.column_stack(xs)
            vals = prob.solver.values(xs)
            vals[~np.isfinite(vals)] = np.inf
            best = int(np.argmin(vals))
            res = prob.solver.solve(xs[:, best], prob.lbx, prob.ubx)
            if res.objective < current - 1e-6:
                omega, log_lam, log_s2 = prob.unpack(res.x)
                current, improved = res.objective, True
                say(f"{label}refine {sweep + 1}: frequency {l + 1} -> "
                    f"{np.array2string(omega[l], precision=3)}, objective {current:.5f}")
        if not improved:
            break

    # -- restarts: the greedy result, then draws from the spectral prior --------------------
    prob = _Problem(builder, n_frequencies, d, opts, omega_upper, opts.max_iter, opts.hessian)
    scale = _spectral_scale(z_all, opts)
    starts = [prob.pack(omega, log_lam, log_s2)]
    for _ in range(1, int(opts.n_restarts)):
        w = np.abs(rng.normal(size=(n_frequencies, d))) * scale
        starts.append(prob.pack(w, np.zeros_like(log_lam), np.full(n_tasks, np.log(opts.init_noise))))
    results = []
    for r, x0 in enumerate(starts):
        tr = time.perf_counter()
        res = prob.solver.solve(x0, prob.lbx, prob.ubx)
        results.append(res)
        om, _, _ = prob.unpack(res.x)
        kind = "greedy start" if r == 0 else "spectral-prior start"
        say(f"{label}restart {r + 1}/{len(starts)} ({kind}): objective {res.objective:.5f}, "
            f"{res.iterations} iterations, {res.status}, {time.perf_counter() - tr:.2f} s, "
            f"omega {np.array2string(om.ravel(), precision=3)}")
    best = min(range(len(results)), key=lambda i: results[i].objective)
    omega, log_lam, log_s2 = prob.unpack(results[best].x)
    info = {"objective": results[best].objective, "best_restart": best,
            "restart_objectives": [r.objective for r in results],
            "n_candidates": int(len(cands)), "time_s": time.perf_counter() - t0}
    return TrigFeatures(omega, bias=opts.bias), log_lam, log_s2, info
