"""NumericFunction: the same numbers as casadi.Function's own call, on persistent numpy buffers."""

import casadi as ca
import numpy as np
import pytest

from robot_stack.models.numeric_function import NumericFunction


def _function() -> ca.Function:
    x, f, m = ca.SX.sym("x", 2), ca.SX.sym("f", 3), ca.SX.sym("m", 2, 2)
    return ca.Function("g", [x, f, m], [ca.vertcat(x[1], ca.sin(x[0]) * f[0] + f[2] ** 2),
                                        ca.mtimes(m, x), ca.dot(f, f)])


def test_matches_the_function_call_bit_for_bit_and_keeps_results_apart():
    g = _function()
    fn = NumericFunction(g)
    rng = np.random.default_rng(3)
    previous = None
    for _ in range(5):
        x, f, m = rng.normal(size=2), rng.normal(size=3), rng.normal(size=(2, 2))
        got = fn(x, f, m)
        want = [np.array(o).reshape(-1, order="F") for o in g(x, f, m)]
        assert len(got) == 3
        for a, b in zip(got, want):
            np.testing.assert_array_equal(a, b)  # the same evaluation: identical bits
        if previous is not None:  # copies: the last call's results are not overwritten
            assert not np.array_equal(previous[0], got[0])
        previous = got


def test_scalars_omitted_inputs_and_buffers():
    a, b = ca.SX.sym("a"), ca.SX.sym("b")
    g = ca.Function("h", [a, b], [ca.vertcat(a + 2 * b, a * b)])
    fn = NumericFunction(g, copy=False)
    np.testing.assert_array_equal(fn(1.5, 2.0)[0], [5.5, 3.0])
    out = fn(1.5)[0]  # b omitted: zero
    np.testing.assert_array_equal(out, [1.5, 0.0])
    fn(2.0, 1.0)
    np.testing.assert_array_equal(out, [4.0, 2.0])  # copy=False: the buffer itself


def test_wrong_sizes_and_sparse_functions_are_rejected():
    fn = NumericFunction(_function())
    with pytest.raises(ValueError, match="input 0 .* has 2 entries"):
        fn(np.zeros(3), np.zeros(3), np.zeros((2, 2)))
    with pytest.raises(ValueError, match="takes 3 inputs"):
        fn(np.zeros(2), np.zeros(3), np.zeros((2, 2)), 1.0)
    with pytest.raises(ValueError, match="got a scalar"):
        fn(1.0)
    x = ca.SX.sym("x", 2)
    sparse = ca.Function("s", [x], [ca.SX(ca.Sparsity.diag(2))])
    with pytest.raises(ValueError, match="sparse"):
        NumericFunction(sparse)
    with pytest.raises(TypeError):
        NumericFunction(lambda v: v)


def test_omitted_inputs_are_zero_after_longer_and_failed_calls():
    """Only the slots an earlier call wrote are cleared for omitted inputs: also those a call
    wrote before it raised on a later input."""
    g = _function()
    fn = NumericFunction(g)
    x, f = np.array([0.3, -1.2]), np.array([0.5, 2.0, -0.7])
    want = [np.array(o).reshape(-1, order="F") for o in g(x, np.zeros(3), np.zeros((2, 2)))]
    fn(x, f, np.ones((2, 2)))
    for a, b in zip(fn(x), want):
        np.testing.assert_array_equal(a, b)
    with pytest.raises(ValueError, match="input 2"):
        fn(x, f, np.zeros(3))  # f written, then m rejected
    for a, b in zip(fn(x), want):
        np.testing.assert_array_equal(a, b)
