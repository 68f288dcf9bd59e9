"""Zero-order propagation of the error model's uncertainty along the MPC horizon.

The learned error is e(z) = [phi^j(z)' K^j]_j with K ~ N(K_mean, P) (the Kalman adapter's
mean and posterior covariance; P block-diagonal across components, one block per
component). Linearised on a nominal trajectory (x_k, u_k), k = 0..N (the RTI iterate,
with K at its mean), the discrete dynamics x_{k+1} = F(x_k, u_k, K) give

    dx_{k+1} = A_k dx_k + G_k dK,    A_k = dF/dx (n_x, n_x),  G_k = dF/dK (n_x, n_K).

With the error held constant over the interval (e_k = Phi_k' K, Phi_k' = blockdiag of the
feature rows phi^j(z_k)', shape (n_e, n_K)), G_k = B_e,d Phi_k' where B_e,d = d x_{k+1} / d e
(n_x, n_e) is how the error enters one RK4 step of length dt.

K is ONE random vector shared by every stage, so the stages' errors are correlated and the
exact linear propagation carries the cross-covariance C_k = Cov(x_k, K) (n_x, n_K): the
state augmented with K, K constant over the horizon (mode JOINT, the default):

    Sigma_{k+1} = A_k Sigma_k A_k' + A_k C_k G_k' + G_k C_k' A_k' + G_k P G_k'
    C_{k+1}     = A_k C_k + G_k P                      (Sigma_0 given, C_0 = 0 by default)

which is Cov([x; K]) of the augmented linear system [x; K]_{k+1} = [[A_k, G_k], [0, I]] [x; K]_k.
Equivalently x_k = M_k dK with M_{k+1} = A_k M_k + G_k and Sigma_k = M_k P M_k' (for Sigma_0 = 0).

Mode INDEPENDENT is the approximation of zero-order GP-MPC, where every stage draws its own
error, independent of the other stages:

    Sigma_{k+1} = A_k Sigma_k A_k' + B_e,d Var_k B_e,d',   Var_k = Phi_k' P Phi_k,

i.e. A_k Sigma_k A_k' + G_k P G_k' (Var_k = diag(phi^j(z_k)' P^j phi^j(z_k)) for a
block-diagonal P). It drops the cross terms: an error that is nearly the same at every stage
adds up coherently (variance ~ k^2 through an integrator) but is counted as independent draws
(~ k), so it underestimates the spread of states that integrate the error (and can
overestimate it where the dynamics make successive errors cancel).

Zero-order: Sigma_k is computed at the current iterate and treated as a number for the QP
(no derivative of Sigma with respect to the trajectory); a constrained quantity c(x) gets the
one-sided back-off beta * sqrt(c_x Sigma_k c_x') with beta = Phi^-1(level).

Two implementations of the same recursion: numpy (`propagate`, for tests and for a
preparation in Python) and CasADi (`propagate_casadi` on SX/MX/DM matrices, and
`HorizonPropagation`, a Function of the iterate, the stage parameters and P built from an
`Ocp`: P is an input, so changing it recompiles nothing). Units: Sigma in squared state
units, C in state units times K units, P in squared K units (K units = units of the error
divided by feature units; trig features are dimensionless).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from statistics import NormalDist
from typing import Any

import casadi as ca
import numpy as np

from robot_stack.mpc.ocp import Ocp
from robot_stack.mpc.transcription import rk4

JOINT = "joint"
INDEPENDENT = "independent"
MODES = (JOINT, INDEPENDENT)


# -- small pieces ---------------------------------------------------------------------------
def block_diag(blocks: Sequence[np.ndarray]) -> np.ndarray:
    """The block-diagonal matrix (sum p_j, sum p_j) of square blocks P^j (p_j, p_j)."""
    blocks = [np.atleast_2d(np.asarray(b, dtype=float)) for b in blocks]
    n = sum(b.shape[0] for b in blocks)
    out = np.zeros((n, n))
    i = 0
    for b in blocks:
        if b.ndim != 2 or b.shape[0] != b.shape[1]:
            raise ValueError(f"covariance blocks must be square, got shape {b.shape}")
        p = b.shape[0]
        out[i:i + p, i:i + p] = b
        i += p
    return out


def _covariance_matrix(P: np.ndarray | Sequence[np.ndarray]) -> np.ndarray:
    if isinstance(P, np.ndarray) and P.ndim == 2:
        M = np.asarray(P, dtype=float)
    else:
        M = block_diag(P)
    if M.shape[0] != M.shape[1] or not np.all(np.isfinite(M)):
        raise ValueError(f"P must be a finite square matrix or a list of square blocks, got shape {M.shape}")
    scale = max(float(np.max(np.abs(M))), 1e-300)
    if np.max(np.abs(M - M.T)) > 1e-9 * scale:
        raise ValueError("P must be symmetric")
    return M


def error_sensitivity(B_e_d: np.ndarray, phi: Sequence[np.ndarray]) -> np.ndarray:
    """G_k = B_e,d,k Phi_k' (N, n_x, n_K): d x_{k+1} / d K with the error held over each interval.

    B_e_d: (n_x, n_e) for every stage or (N, n_x, n_e) per stage, d x_{k+1} / d e (state units
    per error unit). phi: per error component j, its feature rows phi^j(z_k) as (N, p_j).
    Columns of G follow the stacked K = [K^1; ...; K^n_e].
    """
    phi = [np.atleast_2d(np.asarray(f, dtype=float)) for f in phi]
    N = phi[0].shape[0]
    if any(f.shape[0] != N for f in phi):
        raise ValueError("every component's features need the same number of stages (rows)")
    B = np.asarray(B_e_d, dtype=float)
    if B.ndim == 2:
        B = np.broadcast_to(B, (N,) + B.shape)
    if B.ndim != 3 or B.shape[0] != N or B.shape[2] != len(phi):
        raise ValueError(f"B_e_d must have shape (n_x, {len(phi)}) or ({N}, n_x, {len(phi)}), got {np.shape(B_e_d)}")
    return np.concatenate([B[:, :, j:j + 1] * f[:, None, :] for j, f in enumerate(phi)], axis=2)


def error_variance(phi: Sequence[np.ndarray], cov_blocks: Sequence[np.ndarray]) -> np.ndarray:
    """Var_k of each error component, phi^j(z_k)' P^j phi^j(z_k): (N, n_e) in squared error units."""
    cols = [np.einsum("ki,ij,kj->k", np.atleast_2d(f), np.asarray(P, float), np.atleast_2d(f))
            for f, P in zip(phi, cov_blocks, strict=True)]
    return np.maximum(np.column_stack(cols), 0.0)


def beta_from_chance(level: float) -> float:
    """beta = Phi^-1(level), the one-sided standard-normal quantile: P(c <= c_nom + beta std) = level.

    level in (0, 1), dimensionless (0.95 gives 1.645).
    """
    level = float(level)
    if not 0.0 < level < 1.0:
        raise ValueError(f"level must be a probability in (0, 1), got {level}")
    return NormalDist().inv_cdf(level)


def backoff(beta: float, std: Any) -> Any:
    """The constraint back-off beta * std (units of the constrained quantity).

    std: numbers (any shape, >= 0) or a CasADi expression; beta a finite number.
    """
    beta = float(beta)
    if not math.isfinite(beta):
        raise ValueError(f"beta must be finite, got {beta}")
    if isinstance(std, (ca.SX, ca.MX, ca.DM)):
        return beta * std
    std = np.asarray(std, dtype=float)
    if not np.all(np.isfinite(std)) or np.any(std < 0):
        raise ValueError("std must be finite and >= 0")
    return beta * std


def std_of(C: np.ndarray, sigma: np.ndarray) -> np.ndarray:
    """sqrt(diag(C_k Sigma_k C_k')): (N+1, n_c) standard deviations of c(x) = C x.

    C: (n_c, n_x) for every stage or (N+1, n_c, n_x) per stage (c_x at the nominal states);
    sigma: (N+1, n_x, n_x).
    """
    sigma = np.asarray(sigma, dtype=float)
    C = np.asarray(C, dtype=float)
    if C.ndim == 2:
        C = np.broadcast_to(C, (sigma.shape[0],) + C.shape)
    return np.sqrt(np.maximum(np.einsum("kci,kij,kcj->kc", C, sigma, C), 0.0))


def std_expression(c: Any, x: Any, sigma: Any, variance_floor: float = 0.0) -> Any:
    """CasADi column sqrt(diag(c_x Sigma c_x') + variance_floor), c_x = dc/dx.

    c (n_c, 1) an expression of the symbol x (n_x, 1); sigma (n_x, n_x) numbers or a symbol
    (a parameter). variance_floor (squared units of c) keeps sqrt differentiable at zero
    variance where the expression is differentiated (inside a stage function).
    """
    C = ca.jacobian(c, x)
    return ca.sqrt(ca.fmax(ca.sum2(ca.mtimes(C, sigma) * C), 0.0) + float(variance_floor))


# -- numpy recursion --------------------------------------------------------------------------
@dataclass
class Propagation:
    """Result of `propagate`: sigma (N+1, n_x, n_x) = Cov(x_k); cross (N+1, n_x, n_K) = Cov(x_k, K)
    (mode JOINT; zeros in mode INDEPENDENT, which does not track it)."""

    sigma: np.ndarray
    cross: np.ndarray
    mode: str

    def std(self, C: np.ndarray) -> np.ndarray:
        """Standard deviations (N+1, n_c) of c(x) = C x; see `std_of`."""
        return std_of(C, self.sigma)

    def variance(self) -> np.ndarray:
        """Per state component, diag(Sigma_k): (N+1, n_x)."""
        return np.einsum("kii->ki", self.sigma).copy()


def _check_mode(mode: str) -> None:
    if mode not in MODES:
        raise ValueError(f"mode must be one of {MODES}, got {mode!r}")


def propagate(A: np.ndarray, G: np.ndarray, P: np.ndarray | Sequence[np.ndarray],
              sigma_x0: np.ndarray | None = None, cross0: np.ndarray | None = None,
              mode: str = JOINT) -> Propagation:
    """Propagate Cov(x_k) over the horizon (see the module docstring for the equations).

    A: (N, n_x, n_x) stage Jacobians dF/dx; G: (N, n_x, n_K) sensitivities dF/dK (for a held
    error, `error_sensitivity(B_e_d, phi)`); P: Cov(K), (n_K, n_K) or the list of per-component
    blocks; sigma_x0: Cov(x_0) (n_x, n_x), default 0 (x_0 measured); cross0: Cov(x_0, K)
    (n_x, n_K), default 0 (mode JOINT only).
    """
    _check_mode(mode)
    A = np.asarray(A, dtype=float)
    G = np.asarray(G, dtype=float)
    if A.ndim != 3 or A.shape[1] != A.shape[2]:
        raise ValueError(f"A must have shape (N, n_x, n_x), got {A.shape}")
    N, nx = A.shape[0], A.shape[1]
    Pm = _covariance_matrix(P)
    nK = Pm.shape[0]
    if G.shape != (N, nx, nK):
        raise ValueError(f"G must have shape ({N}, {nx}, {nK}), got {G.shape}")
    if not (np.all(np.isfinite(A)) and np.all(np.isfinite(G))):
        raise ValueError("A and G must be finite")
    S = np.zeros((nx, nx)) if sigma_x0 is None else np.array(sigma_x0, dtype=float)
    Cx = np.zeros((nx, nK)) if cross0 is None else np.array(cross0, dtype=float)
    if S.shape != (nx, nx) or Cx.shape != (nx, nK):
        raise ValueError(f"sigma_x0 must be ({nx}, {nx}) and cross0 ({nx}, {nK})")
    if mode == INDEPENDENT and np.any(Cx != 0):
        raise ValueError("cross0 is tracked in mode 'joint' only")
    sigma = np.empty((N + 1, nx, nx))
    cross = np.zeros((N + 1, nx, nK))
    sigma[0], cross[0] = S, Cx
    for k in range(N):
        Ak, Gk = A[k], G[k]
        GP = Gk @ Pm
        S_next = Ak @ S @ Ak.T + GP @ Gk.T
        if mode == JOINT:
            AC = Ak @ Cx
            M = AC @ Gk.T
            S_next = S_next + M + M.T
            Cx = AC + GP
            cross[k + 1] = Cx
        S = 0.5 * (S_next + S_next.T)
        sigma[k + 1] = S
    return Propagation(sigma, cross, mode)


# -- CasADi recursion ---------------------------------------------------------------------------
def propagate_casadi(A: Sequence[Any], G: Sequence[Any], P: Any, sigma_x0: Any = None, cross0: Any = None,
                     mode: str = JOINT) -> tuple[list, list]:
    """The recursion of `propagate` on CasADi matrices (SX, MX or DM): lists of Sigma_k and C_k, k = 0..N.

    A, G: per stage k = 0..N-1, (n_x, n_x) and (n_x, n_K); P (n_K, n_K); sigma_x0 (n_x, n_x),
    cross0 (n_x, n_K), default zero. In mode INDEPENDENT every C_k is zero.
    """
    _check_mode(mode)
    if len(A) != len(G) or len(A) == 0:
        raise ValueError("A and G need one matrix per stage (and at least one stage)")
    nx, nK = A[0].shape[0], G[0].shape[1]
    S = ca.DM.zeros(nx, nx) if sigma_x0 is None else sigma_x0
    Cx = ca.DM.zeros(nx, nK) if cross0 is None else cross0
    sigmas, crosses = [S], [Cx]
    for Ak, Gk in zip(A, G, strict=True):
        GP = ca.mtimes(Gk, P)
        S_next = ca.mtimes(ca.mtimes(Ak, S), Ak.T) + ca.mtimes(GP, Gk.T)
        if mode == JOINT:
            AC = ca.mtimes(Ak, Cx)
            M = ca.mtimes(AC, Gk.T)
            S_next = S_next + M + M.T
            Cx = AC + GP
        S = 0.5 * (S_next + S_next.T)
        sigmas.append(S)
        crosses.append(Cx if mode == JOINT else ca.DM.zeros(nx, nK))
    return sigmas, crosses


def pack_covariance(blocks: Sequence[np.ndarray]) -> np.ndarray:
    """The covariance blocks P^j (p_j, p_j) as one vector (sum p_j^2,): each block column-major, in order.

    This is the P input of `HorizonPropagation.function` (e.g. [P.copy() for P in adapter.cov]).
    """
    return np.concatenate([np.asarray(b, dtype=float).ravel(order="F") for b in blocks])


def unpack_covariance(v: Any, sizes: Sequence[int]) -> Any:
    """The block-diagonal CasADi matrix (sum p_j, sum p_j) from a packed vector (see `pack_covariance`)."""
    blocks, i = [], 0
    for p in sizes:
        blocks.append(ca.reshape(v[i:i + p * p], p, p))
        i += p * p
    if i != v.shape[0]:
        raise ValueError(f"packed covariance has {v.shape[0]} entries, blocks of sizes {list(sizes)} need {i}")
    return ca.diagcat(*blocks)


class HorizonPropagation:
    """The propagation of an `Ocp` along a trajectory, as CasADi Functions (nothing depends on P's values).

    The discrete model is the OCP's RK4 step (same dt and sub-steps) of its nominal dynamics
    plus every error term B_e e(z; K); with `error_hold` (default) each error is evaluated
    at the interval's start z_k and held over the interval (G_k = B_e,d Phi_k', the form of
    the module docstring), otherwise it is evaluated inside the RK4 stages exactly as the
    OCP's own transcription (G_k = dF/dK of that step). A_k is the full dF/dx, including the
    error mean's dependence on x through z. `constrained` c(x, p) (n_c, 1), an expression of
    the OCP's x and parameters (not of u), selects the quantities whose std is returned.

    Functions (stage columns k = 0..N, as in the RTI solver's `parameters`):
      step(x (n_x,), u (n_u,), p (n_p,)) -> x_next          the discrete model
      linearisation(x, u, p) -> A (n_x, n_x), G (n_x, n_K)  its Jacobians
      function(X (n_x, N+1), U (n_u, N), p (n_p, N+1), P (n_P,), sigma_x0 (n_x, n_x))
          -> sigma (n_x, n_x (N+1)) [Sigma_0, ..., Sigma_N side by side],
             cross (n_x, n_K (N+1)) [C_0, ..., C_N], std (n_c, N+1)
    with P the packed blocks (`pack_covariance`), one block per component of every error term,
    in the order of `ocp.error_terms`: `cov_sizes` gives their sizes.
    """

    def __init__(self, ocp: Ocp, constrained: Any = None, mode: str = JOINT, error_hold: bool = True) -> None:
        _check_mode(mode)
        ocp.check()
        if not ocp.error_terms:
            raise ValueError(f"OCP {ocp.name!r} has no error model: there is no uncertainty to propagate")
        self.ocp, self.mode, self.error_hold = ocp, mode, bool(error_hold)
        x, u, p = ocp.x, ocp.u, ocp.p
        nx, N = ocp.nx, int(ocp.N)
        k_syms = [ocp.parameter_block(t.parameter).symbol for t in ocp.error_terms]
        K = ca.vertcat(*k_syms)
        self.cov_sizes = [s for t in ocp.error_terms for s in t.model.feature_sizes]
        self.n_K = int(K.shape[0])
        h, steps = ocp.dt / ocp.integrator_steps, int(ocp.integrator_steps)
        if self.error_hold:
            n_e = sum(t.model.n_outputs for t in ocp.error_terms)
            e = ca.SX.sym("e", n_e)
            f_held, i = ocp.f_expl, 0
            for t in ocp.error_terms:
                m = t.model.n_outputs
                f_held = f_held + ca.mtimes(ca.DM(t.B_e), e[i:i + m])
                i += m
            pe = ca.vertcat(p, e)
            f_fun = ca.Function(f"{ocp.name}_f_held", [x, u, pe], [f_held])
            e_mean = ca.vertcat(*[t.model.casadi_mean(t.z, s) for t, s in zip(ocp.error_terms, k_syms, strict=True)])
            x_next = ca.substitute(rk4(f_fun, x, u, pe, h, steps), e, e_mean)
        else:
            f_fun = ca.Function(f"{ocp.name}_f", [x, u, p], [ocp.dynamics()])
            x_next = rk4(f_fun, x, u, p, h, steps)
        self.step = ca.Function(f"{ocp.name}_prop_step", [x, u, p], [x_next], ["x", "u", "p"], ["x_next"])
        self.linearisation = ca.Function(f"{ocp.name}_prop_lin", [x, u, p],
                                         [ca.jacobian(x_next, x), ca.jacobian(x_next, K)],
                                         ["x", "u", "p"], ["A", "G"])
        if constrained is None:
            constrained = ca.SX(0, 1)
        c = ca.SX(constrained)
        if c.shape[1] != 1:
            raise ValueError(f"constrained must be a column, got shape {c.shape}")
        if ca.depends_on(c, u):
            raise ValueError("constrained quantities must not depend on the input u (it is not uncertain)")
        self.n_c = int(c.shape[0])
        c_jac = ca.Function(f"{ocp.name}_prop_cx", [x, p], [ca.jacobian(c, x)], ["x", "p"], ["C"])

        X, U = ca.MX.sym("X", nx, N + 1), ca.MX.sym("U", ocp.nu, N)
        Pm = ca.MX.sym("p", ocp.n_parameters, N + 1)
        Pk = ca.MX.sym("P", sum(s * s for s in self.cov_sizes))
        S0 = ca.MX.sym("sigma_x0", nx, nx)
        As, Gs = self.linearisation.map(N, "serial")(X[:, :N], U, Pm[:, :N])
        sigmas, crosses = propagate_casadi(ca.horzsplit(As, nx), ca.horzsplit(Gs, self.n_K),
                                           unpack_covariance(Pk, self.cov_sizes), S0, None, mode)
        if self.n_c:
            Cs = ca.horzsplit(c_jac.map(N + 1, "serial")(X, Pm), nx)
            std = ca.horzcat(*[ca.sqrt(ca.fmax(ca.sum2(ca.mtimes(C, S) * C), 0.0))
                               for C, S in zip(Cs, sigmas, strict=True)])
        else:
            std = ca.MX(0, N + 1)
        self.function = ca.Function(f"{ocp.name}_propagation", [X, U, Pm, Pk, S0],
                                    [ca.horzcat(*sigmas), ca.horzcat(*crosses), std],
                                    ["X", "U", "p", "P", "sigma_x0"], ["sigma", "cross", "std"])

    @property
    def N(self) -> int:
        return int(self.ocp.N)

    def _stage_arrays(self, X, U, parameters) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        N, nx, nu, n_p = self.N, self.ocp.nx, self.ocp.nu, self.ocp.n_parameters
        X = np.asarray(X, dtype=float)
        U = np.asarray(U, dtype=float)
        par = np.asarray(parameters, dtype=float)
        if X.shape != (N + 1, nx) or U.shape != (N, nu) or par.shape != (n_p, N + 1):
            raise ValueError(f"X must be ({N + 1}, {nx}), U ({N}, {nu}) and parameters ({n_p}, {N + 1}); "
                             f"got {X.shape}, {U.shape}, {par.shape}")
        if not (np.all(np.isfinite(X)) and np.all(np.isfinite(U)) and np.all(np.isfinite(par))):
            raise ValueError("X, U and parameters must be finite")
        return X, U, par

    def linearise(self, X: np.ndarray, U: np.ndarray, parameters: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """A (N, n_x, n_x) and G (N, n_x, n_K) along X (N+1, n_x), U (N, n_u) with stage parameters (n_p, N+1)."""
        X, U, par = self._stage_arrays(X, U, parameters)
        As, Gs = self.linearisation.map(self.N, "serial")(X[:-1].T, U.T, par[:, :-1])
        nx = self.ocp.nx
        A = np.asarray(As).reshape(nx, nx, self.N, order="F").transpose(2, 0, 1)
        G = np.asarray(Gs).reshape(nx, self.n_K, self.N, order="F").transpose(2, 0, 1)
        return A, G

    def evaluate(self, X: np.ndarray, U: np.ndarray, parameters: np.ndarray, cov_blocks: Sequence[np.ndarray],
                 sigma_x0: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """`function` on numpy arrays: (sigma (N+1, n_x, n_x), cross (N+1, n_x, n_K), std (N+1, n_c)).

        X (N+1, n_x), U (N, n_u) as `Layout.split` returns them; parameters (n_p, N+1) as the
        RTI solver's `parameters`; cov_blocks the per-component P^j (e.g. `adapter.cov`).
        """
        X, U, par = self._stage_arrays(X, U, parameters)
        if [np.shape(b) for b in cov_blocks] != [(s, s) for s in self.cov_sizes]:
            raise ValueError(f"cov_blocks must be square blocks of sizes {self.cov_sizes}")
        nx, N = self.ocp.nx, self.N
        S0 = np.zeros((nx, nx)) if sigma_x0 is None else np.asarray(sigma_x0, dtype=float)
        out = self.function(X.T, U.T, par, pack_covariance(cov_blocks), S0)
        sigma = np.asarray(out[0]).reshape(nx, nx, N + 1, order="F").transpose(2, 0, 1)
        cross = np.asarray(out[1]).reshape(nx, self.n_K, N + 1, order="F").transpose(2, 0, 1)
        return sigma, cross, np.asarray(out[2]).T.reshape(N + 1, self.n_c)
