"""Shared fixtures: configs, a private compile cache, small OCPs."""

from __future__ import annotations

import casadi as ca
import pytest

from robot_stack.config import Config, repo_configs_dir
from robot_stack.mpc.ocp import Ocp


@pytest.fixture()
def load_cfg() -> Config:
    """The load-object config with N = 10 and the CasADi VM (fast tests)."""
    return Config.load(repo_configs_dir() / "mpc" / "load_object.toml").with_overrides(
        ["ocp.N=10", "solver.codegen.codegen=false"])


@pytest.fixture()
def cache_dir(tmp_path_factory) -> str:
    return str(tmp_path_factory.mktemp("mpc_cache"))


def pendulum_ocp(N: int = 5) -> Ocp:
    """A tiny damped pendulum on a cart-less pivot: cheap to compile (codegen tests)."""
    ocp = Ocp("tiny_pendulum", ["th", "om"], ["tau"])
    ref = ocp.parameter("ref", 1, 0.5)
    w = ocp.parameter("w", 3, [10.0, 1.0, 0.1])
    th, om = ocp.x[0], ocp.x[1]
    ocp.set_dynamics(ca.vertcat(om, -9.81 * ca.sin(th) - 0.1 * om + ocp.u[0]))
    ocp.set_stage_cost(ca.vertcat(th - ref, om, ocp.u[0]), w)
    ocp.set_terminal_cost(ca.vertcat(th - ref, om), w[:2])
    ocp.bound_inputs(["tau"], [-20.0], [20.0])
    ocp.N, ocp.T = N, 0.5
    return ocp
