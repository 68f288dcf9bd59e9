"""The generated QP data against a stored reference (data/qp_reference.npz, recorded by
record_qp_data.py), the rotation log against Pinocchio's, the plan's parameter vector.

The reference was recorded before the joint position-limit rows: C, l, u are compared without
those rows (`_recorded_rows`; they are checked in test_joint_position_limits.py)."""

from __future__ import annotations

import copy

import casadi as ca
import numpy as np
import pinocchio as pin
import pytest

from robot_stack import codegen
from robot_stack.wbc import WholeBodyController, WholeBodyPlan
from robot_stack.wbc.plan import N_PARAMETERS, PARAMETER_SLICES
from robot_stack.wbc.qp_layout import QP_INFINITY
from robot_stack.wbc.rotation_log import log3

from .record_qp_data import OUTPUTS, load_reference, plan_of

DATA_TOLERANCE = 1e-10    # relative to max(1, the largest finite entry of the matrix)
TORQUE_TOLERANCE = 1e-8   # N m


def _recorded_rows(ctrl, name: str, value: np.ndarray) -> np.ndarray:
    """`value` of QP output `name` without the rows the reference does not have (the
    position-limit rows of C, l, u)."""
    if name not in ("C", "l", "u"):
        return value
    return np.delete(value, np.arange(ctrl.position_rows.start, ctrl.position_rows.stop), axis=0)


def _relative_difference(got: np.ndarray, want: np.ndarray) -> float:
    """Largest |got - want| over the finite entries / max(1, max |want|); the 'no bound'
    entries (QP_INFINITY) must be the same."""
    bound = np.abs(want) >= QP_INFINITY
    assert np.array_equal(np.abs(got) >= QP_INFINITY, bound)
    assert np.array_equal(got[bound], want[bound])
    finite = ~bound
    if not finite.any():
        return 0.0
    return float(np.max(np.abs(got[finite] - want[finite])) / max(1.0, float(np.max(np.abs(want[finite])))))


@pytest.fixture(scope="module")
def reference() -> dict[str, np.ndarray]:
    return load_reference()


def test_reference_covers_the_cases(reference):
    """End-effector target and none, a swing foot, self-collision rows active."""
    assert reference["has_ee_pos_world"].any() and not reference["has_ee_pos_world"].all()
    assert (~reference["stance"]).any()
    assert reference["has_leg_q"].any() and not reference["has_leg_q"].all()
    n_rows = 20 + 19                              # friction, torque rows; then self-collision
    assert reference["C"].shape[1] == n_rows + 6
    assert np.any(reference["C"][:, n_rows:] != 0.0)


def test_qp_data_and_torques_equal_the_stored_assembly(reference):
    """Each recorded segment replayed on a new controller (as it was recorded): H, g, A, b,
    C, l, u to 1e-10 relative, the solution x to 1e-8 relative, tau to 1e-8 N m; and tau
    from the stored x through the generated torque map. Twice: with the position-limit rows
    off (the QP the reference was recorded with: every output), and on (H, g, A, b and the
    recorded rows of C, l, u; the added rows bind where the gripper is past its stop, so x
    and tau differ there)."""
    for rows_on in (False, True):
        overrides = [] if rows_on else ["limits.position_limits=false"]
        worst = {name: 0.0 for name in OUTPUTS}
        worst_tau = worst_tau_of_x = 0.0
        for segment in np.unique(reference["segment"]):
            ctrl = WholeBodyController.from_config_file(overrides=overrides)
            assert (ctrl.position_limits is not None) == rows_on
            for i in np.flatnonzero(reference["segment"] == segment):
                tau = ctrl.step(float(reference["t"][i]), reference["q"][i], reference["v"][i],
                                plan_of(reference, i))
                assert ctrl.status.mode == "qp", ctrl.status
                for name in OUTPUTS:
                    got = _recorded_rows(ctrl, name, getattr(ctrl.qp, name))
                    worst[name] = max(worst[name], _relative_difference(got, reference[name][i]))
                worst_tau = max(worst_tau, float(np.max(np.abs(tau - reference["tau"][i]))))
                C_tau = ctrl.qp.C[ctrl.qp_data.torque_rows]
                tau_of_x = np.clip(C_tau @ reference["x"][i] + ctrl.qp_data.tau_offset, -ctrl.tau_max, ctrl.tau_max)
                worst_tau_of_x = max(worst_tau_of_x, float(np.max(np.abs(tau_of_x - reference["tau"][i]))))
        for name in ("H", "g", "A", "b", "C", "l", "u"):
            assert worst[name] < DATA_TOLERANCE, (rows_on, name, worst[name])
        assert worst_tau_of_x < TORQUE_TOLERANCE, (rows_on, worst_tau_of_x)
        if not rows_on:
            assert worst["x"] < 1e-8, worst["x"]
            assert worst_tau < TORQUE_TOLERANCE, worst_tau


def test_virtual_machine_evaluates_the_same_function(reference):
    """[codegen] codegen = false: CasADi's virtual machine gives the compiled function's numbers."""
    compiled = WholeBodyController.from_config_file(overrides=["self_collision.enabled=false"])
    vm = WholeBodyController.from_config_file(overrides=["self_collision.enabled=false", "codegen.codegen=false"])
    for i in (0, 15, 25):
        for ctrl in (compiled, vm):
            ctrl.step(float(reference["t"][i]), reference["q"][i], reference["v"][i], plan_of(reference, i))
        for name in ("H", "g", "A", "b", "C", "l", "u"):
            assert _relative_difference(getattr(vm.qp, name), getattr(compiled.qp, name)) < 1e-13, name


def test_one_compiled_function_serves_every_config(reference):
    """Gains, weights and limits are an input of the function: a config that changes them
    compiles nothing, and its numbers are in the QP."""
    WholeBodyController.from_config_file()
    before = codegen.COMPILATIONS
    ctrl = WholeBodyController.from_config_file(overrides=["contact.mu=0.5", "tasks.arm.weight=3.0",
                                                           "limits.torque_limit_scale=0.5"])
    assert codegen.COMPILATIONS == before
    i = 0
    ctrl.step(float(reference["t"][i]), reference["q"][i], reference["v"][i], plan_of(reference, i))
    L = ctrl.layout
    fz = L.foot(0).start + 2
    assert ctrl.qp.C[0, fz] == -0.5 and ctrl.qp.C[1, fz] == 0.5
    arm_v = ctrl.arm_task.v_indices
    A_arm, _, w_arm = ctrl.qp_data.task_values()["arm"]
    assert np.all(w_arm == 3.0) and np.array_equal(np.flatnonzero(A_arm.any(axis=0)), np.sort(arm_v))
    h_j = ctrl.qp_data.tau_offset
    np.testing.assert_allclose(ctrl.qp.u[ctrl.qp_data.torque_rows] + h_j, 0.5 * ctrl.model.effortLimit[6:],
                               rtol=1e-12)


def _rotation(axis: np.ndarray, angle: float) -> np.ndarray:
    return pin.exp3(angle * axis / np.linalg.norm(axis))


def test_log3_equals_pinocchio_at_every_angle():
    R = ca.SX.sym("R", 3, 3)
    f = ca.Function("log3", [R], [log3(R)])
    rng = np.random.default_rng(4)
    angles = np.concatenate([rng.uniform(0.0, np.pi - 0.1, 200), [0.0, 1e-12, 1e-8, 1e-5, 1e-4, 2e-4, 0.3]])
    for angle in angles:
        Rn = _rotation(rng.normal(size=3), angle)
        np.testing.assert_allclose(np.array(f(Rn)).reshape(-1), pin.log3(Rn), atol=1e-12, rtol=0)
    # near pi (Pinocchio's own branch there is accurate to ~1e-8) and at pi
    for angle in np.concatenate([np.pi - rng.uniform(0.0, 0.4, 100), [np.pi, np.pi - 1e-9]]):
        for axis in (rng.normal(size=3), np.array([1.0, 0.0, 0.0]), np.array([0.0, -1.0, 1.0])):
            Rn = _rotation(axis, angle)
            got, want = np.array(f(Rn)).reshape(-1), pin.log3(Rn)
            if angle > np.pi - 1e-6:     # theta a = -theta (-a) at pi: either sign
                got, want = np.abs(got), np.abs(want)
            np.testing.assert_allclose(got, want, atol=1e-7, rtol=0)
            np.testing.assert_allclose(pin.exp3(np.array(f(Rn)).reshape(-1)), Rn, atol=1e-9)


def test_plan_pack_writes_the_parameter_layout():
    rng = np.random.default_rng(1)
    plan = WholeBodyPlan(stamp=0.1, base_pos_world=rng.normal(size=3), base_quat_xyzw=[0.0, 0.0, 0.6, 0.8],
                         arm_q=rng.normal(size=6), gripper_q=-0.2, stance=[True, False, True, True],
                         contact_forces_world=rng.normal(size=(4, 3)), ee_pos_world=rng.normal(size=3))
    p = np.full(N_PARAMETERS, np.nan)
    assert plan.pack(p) is None
    S = PARAMETER_SLICES
    for name in ("base_pos_world", "base_quat_xyzw", "arm_q", "ee_pos_world"):
        assert np.array_equal(p[S[name]], getattr(plan, name))
    assert np.array_equal(p[S["contact_forces_world"]], plan.contact_forces_world.reshape(-1))
    assert np.array_equal(p[S["stance"]], [1.0, 0.0, 1.0, 1.0])
    assert p[S["gripper_q"]][0] == -0.2 and p[S["has_ee_pos_world"]][0] == 1.0 and p[S["has_leg_q"]][0] == 0.0
    assert np.all(p[S["leg_q"]] == 0.0) and np.all(p[S["ee_vel_world"]] == 0.0)   # None: zeros
    assert np.all(np.isfinite(p))
    # fields are views into the plan's vector: changed in place, assigned anew, copied
    plan.arm_q[2] = 5.0
    plan.arm_v = np.full(6, 2.0)
    plan.ee_pos_world = None
    copied = copy.deepcopy(plan)
    copied.contact_forces_world[3, 1] = 7.0
    for pl, forces in ((plan, plan.contact_forces_world), (copied, copied.contact_forces_world)):
        assert pl.pack(p) is None
        assert p[S["arm_q"]][2] == 5.0 and np.all(p[S["arm_v"]] == 2.0)
        assert np.all(p[S["ee_pos_world"]] == 0.0) and p[S["has_ee_pos_world"]][0] == 0.0
        assert np.array_equal(p[S["contact_forces_world"]], forces.reshape(-1))
    assert p[S["contact_forces_world"]][10] == 7.0 and plan.contact_forces_world[3, 1] != 7.0
    plan.base_vel_world = None                    # a required field gone: a problem, not a crash
    assert plan.pack(p) == "base_vel_world must have shape (6,)"


def test_qp_data_loaded_by_its_key_equals_the_built_function():
    """A controller whose QP-data library is found by its key (no symbolic graph built) fills
    H, g, A, b, C, l, u, tau_offset, the model terms and the self-collision outputs exactly as
    the function built from the tasks' terms does, at random states and plans; another config
    number is another key, the same config the same key."""
    first = WholeBodyController.from_config_file()       # files the library under its key if new
    ctrl = WholeBodyController.from_config_file()
    assert ctrl.cfg_pin._terms is None                   # loaded by key: the graph was never built
    key = ctrl._qp_data_key(ctrl.cfg_pin.codegen_options)
    assert key == first._qp_data_key(first.cfg_pin.codegen_options)
    other = WholeBodyController.from_config_file(overrides=["tasks.base.kp_position=123.0"])
    assert other._qp_data_key(other.cfg_pin.codegen_options) != key
    built = type(ctrl.qp_data)(ctrl.cfg_pin, ctrl.layout, ctrl.tasks, [ctrl.dynamics, ctrl.contacts],
                               [c for c in ctrl.constraints if c not in (ctrl.dynamics, ctrl.contacts)],
                               ctrl.torque_limits, ctrl.qp, ctrl.cfg_pin.codegen_options, key=None)
    assert ctrl.cfg_pin._terms is not None
    np.testing.assert_array_equal(built.settings, ctrl.qp_data.settings)
    rng = np.random.default_rng(4)
    q0 = pin.neutral(ctrl.model)
    q0[2] = 0.5
    buffers = {"H": ctrl.qp.H, "g": ctrl.qp.g, "A": ctrl.qp.A, "b": ctrl.qp.b, "C": ctrl.qp.C, "l": ctrl.qp.l,
               "u": ctrl.qp.u, "tau_offset": ctrl.qp_data.tau_offset, **ctrl.cfg_pin.buffers}
    if ctrl.self_collision is not None:
        buffers["row_distance_rate"] = ctrl.self_collision.row_distance_rate
        ctrl.self_collision.inputs[:] = rng.normal(size=ctrl.self_collision.inputs.shape)
    for _ in range(5):
        q = pin.randomConfiguration(ctrl.model, -np.ones(ctrl.model.nq), np.ones(ctrl.model.nq))
        ctrl.cfg_pin.q[:], ctrl.cfg_pin.v[:] = q, rng.normal(size=ctrl.model.nv)
        ctrl.qp_data.plan[:] = rng.normal(size=N_PARAMETERS)
        built.plan[:] = ctrl.qp_data.plan
        ctrl.qp_data.update()
        by_key = {name: np.array(a) for name, a in buffers.items()}
        built.update()
        for name, a in buffers.items():
            np.testing.assert_array_equal(a, by_key[name], err_msg=name)
        np.testing.assert_array_equal(built.tau_offset, by_key["tau_offset"])
