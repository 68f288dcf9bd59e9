"""Code generation: the compiled library computes what the SX Function does,
is cached by content, and a missing compiler is a clear error."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from casadi_test_support import assert_close, get_case, random_states
from robot_stack.codegen import CodegenOptions, CompilerNotFoundError, compile_functions


def test_compiled_forward_dynamics_matches_pinocchio_and_is_cached(tmp_path):
    case = get_case("spherical_chain")
    functions = [case.robot.function("aba"), case.robot.function("frame_jacobian", frame="tool", reference="WORLD")]
    first = compile_functions(functions, CodegenOptions(cache_dir=str(tmp_path)), name="chain_test")
    assert not first.cached and first.library.is_file()
    assert first.library.parent.parent == tmp_path
    again = compile_functions(functions, CodegenOptions(cache_dir=str(tmp_path)), name="chain_test")
    assert again.cached and again.library == first.library
    aba = first.functions["aba"]
    # the allocation-free calling path used by the benchmark
    buf, call = aba.buffer()
    q, v, _, tau = random_states(case.model, 31, n=1)[0]
    out = np.zeros(case.model.nv)
    for i, arg in enumerate((q, v, tau)):
        buf.set_arg(i, memoryview(arg))
    buf.set_res(0, memoryview(out))
    call()
    assert_close(out, pin.aba(case.model, case.model.createData(), q, v, tau))
    jac_name = functions[1].name()
    data = case.model.createData()
    pin.computeJointJacobians(case.model, data, q)
    pin.updateFramePlacements(case.model, data)
    assert_close(np.array(first.functions[jac_name](q)),
                 pin.getFrameJacobian(case.model, data, case.model.getFrameId("tool"), pin.WORLD))


def test_other_flags_give_another_library(tmp_path):
    f = get_case("sample_manipulator").robot.function("com")
    a = compile_functions([f], CodegenOptions(cache_dir=str(tmp_path), flags=("-O0",)))
    b = compile_functions([f], CodegenOptions(cache_dir=str(tmp_path), flags=("-O1",)))
    assert a.library != b.library


def test_missing_compiler_is_a_clear_error(tmp_path):
    f = get_case("sample_manipulator").robot.function("com")
    with pytest.raises(CompilerNotFoundError, match="no_such_cc.*not found"):
        compile_functions([f], CodegenOptions(cache_dir=str(tmp_path), compiler="no_such_cc"))


def test_cache_root_follows_environment(monkeypatch, tmp_path):
    from robot_stack.codegen import cache_root

    monkeypatch.setenv("ROBOT_STACK_CACHE", str(tmp_path))
    assert cache_root() == tmp_path / "codegen"
    monkeypatch.delenv("ROBOT_STACK_CACHE")
    assert cache_root().parts[-3:] == (".cache", "robot_stack", "codegen")
