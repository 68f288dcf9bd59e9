"""Every scenario x controller x state source reproduces its recorded 2 s closed loop to 1e-9.

The fixtures (scenario_fixtures.py) were recorded from the scenario code before its layer was
redesigned; a change that alters a closed loop on purpose regenerates them in a commit of its
own that states the largest difference and why.
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from .scenario_fixtures import case_name, comparable_summary, fixture_cases, fixture_paths, run_case

TOLERANCE = 1e-9


def _compare_summary(actual, expected, path: str = "") -> list[str]:
    """Differences between two JSON-like summaries beyond TOLERANCE (abs, or relative to the value)."""
    if isinstance(expected, dict):
        if not isinstance(actual, dict) or set(actual) != set(expected):
            return [f"{path}: keys {sorted(actual) if isinstance(actual, dict) else actual} != {sorted(expected)}"]
        return [d for k in expected for d in _compare_summary(actual[k], expected[k], f"{path}.{k}")]
    if isinstance(expected, list):
        if not isinstance(actual, list) or len(actual) != len(expected):
            return [f"{path}: {actual} != {expected}"]
        return [d for i, (a, e) in enumerate(zip(actual, expected)) for d in _compare_summary(a, e, f"{path}[{i}]")]
    if isinstance(expected, bool) or not isinstance(expected, (int, float)) or expected is None:
        return [] if actual == expected else [f"{path}: {actual!r} != {expected!r}"]
    if isinstance(actual, bool) or not isinstance(actual, (int, float)):
        return [f"{path}: {actual!r} != {expected!r}"]
    if math.isnan(expected):
        return [] if math.isnan(actual) else [f"{path}: {actual} != nan"]
    return [] if abs(actual - expected) <= TOLERANCE * max(1.0, abs(expected)) else [f"{path}: {actual!r} != {expected!r}"]


def _qp_fallback(scenario: str) -> str | None:
    """Why this machine cannot run the scenario's qp_solver 'hpipm-ocp' (its fixtures were
    recorded with it; the fallback's QP differs at 1e-10..1e-4), or None."""
    from robot_stack.mpc import SolverOptions
    from robot_stack.mpc.qp_backend import hpipm_ocp_library
    from robot_stack.scenarios import scenario as get_scenario

    if SolverOptions.from_config(get_scenario(scenario).settings().solver).qp_solver != "hpipm-ocp":
        return None
    return hpipm_ocp_library()[0]


@pytest.mark.parametrize("scenario,controller,state_source", fixture_cases(),
                         ids=[case_name(*c) for c in fixture_cases()])
def test_closed_loop_equals_its_fixture(tmp_path, scenario, controller, state_source):
    reason = _qp_fallback(scenario)
    if reason is not None:
        pytest.skip(f"recorded with qp_solver 'hpipm-ocp', which falls back here: {reason}")
    npz, js = fixture_paths(scenario, controller, state_source)
    summary, arrays = run_case(scenario, controller, state_source, tmp_path)
    expected_summary = json.loads(js.read_text())
    # the summary as it would be written (JSON round trip: tuples become lists)
    actual_summary = json.loads(json.dumps(comparable_summary(summary)))
    # every field of the fixture, equal (a summary may have gained fields since it was recorded)
    missing = sorted(set(expected_summary) - set(actual_summary))
    assert not missing, f"the summary lost fields {missing}"
    diffs = _compare_summary({k: actual_summary[k] for k in expected_summary}, expected_summary)
    assert not diffs, "\n".join(diffs[:20])
    with np.load(npz) as expected:
        assert set(expected.files) <= set(arrays)
        np.testing.assert_array_equal(arrays["status"], expected["status"])
        for key in expected.files:
            if key == "status":
                continue
            a, e = arrays[key], expected[key]
            assert a.shape == e.shape, (key, a.shape, e.shape)
            np.testing.assert_allclose(a, e, rtol=TOLERANCE, atol=TOLERANCE, equal_nan=True, err_msg=key)
