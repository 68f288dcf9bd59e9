"""proxsuite's plain build solves bit for bit whatever the alignment of its
inputs and whichever QP object solves (the vectorised builds do not: docs/platform-notes.md)."""

from __future__ import annotations

import os

import numpy as np
import pytest

from robot_stack import proxsuite_variant


def _random_qp(rng: np.random.Generator, n: int = 40, n_eq: int = 18, n_in: int = 40):
    M = rng.normal(size=(n, n))
    C = rng.normal(size=(n_in, n))
    return (M @ M.T + np.eye(n), rng.normal(size=n), rng.normal(size=(n_eq, n)), rng.normal(size=n_eq),
            C, -1.0 - np.abs(rng.normal(size=n_in)), 1.0 + np.abs(rng.normal(size=n_in)))


def _at_offset(a: np.ndarray, k: int) -> np.ndarray:
    """A copy of a whose data starts k float64 entries into a fresh buffer (another alignment)."""
    buf = np.empty(a.size + 8)
    view = buf[k:k + a.size].reshape(a.shape)
    view[...] = a
    return view


@pytest.mark.skipif(os.environ.get("ROBOT_STACK_PROXSUITE", proxsuite_variant.DEFAULT) != "plain",
                    reason="the plain build is not the one selected")
def test_plain_build_is_loaded_and_solves_bit_for_bit_at_every_alignment():
    assert proxsuite_variant.build() == "proxsuite_pywrap"
    pq = proxsuite_variant.proxsuite.proxqp
    rng = np.random.default_rng(11)
    for _ in range(3):
        data = _random_qp(rng)
        solutions = []
        for k in range(8):
            qp = pq.dense.QP(data[0].shape[0], data[2].shape[0], data[4].shape[0])
            qp.settings.eps_abs = 1e-9
            qp.settings.verbose = False
            qp.init(*(_at_offset(a, k) for a in data))
            qp.solve()
            assert qp.results.info.status == pq.QPSolverOutput.PROXQP_SOLVED
            solutions.append(qp.results.x.copy())
        for x in solutions[1:]:
            assert np.array_equal(x, solutions[0])


def test_an_unknown_variant_is_refused(monkeypatch):
    monkeypatch.setenv("ROBOT_STACK_PROXSUITE", "fastest")
    with pytest.raises(ValueError, match="ROBOT_STACK_PROXSUITE must be one of"):
        proxsuite_variant._import_proxsuite()
