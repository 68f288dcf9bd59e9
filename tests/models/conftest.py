"""Fixtures for the CasADi transcription tests (helpers: casadi_test_support)."""

from __future__ import annotations

import pytest

from casadi_test_support import CASE_NAMES, Case, get_case


@pytest.fixture(scope="session", params=CASE_NAMES)
def case(request) -> Case:
    """Each reference model with its CasadiRobot (built once per session)."""
    return get_case(request.param)


@pytest.fixture(scope="session", params=[n for n in CASE_NAMES if "b1_z1" not in n])
def small_case(request) -> Case:
    """The models other than B1 + Z1 (for checks whose B1 + Z1 variant is slow)."""
    return get_case(request.param)
