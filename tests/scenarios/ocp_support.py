"""Helpers for tests of the scenarios' OCPs."""

from __future__ import annotations

import numpy as np


def parameter_vector(ocp, values: dict) -> np.ndarray:
    """The OCP's default per-stage parameter vector with the named blocks set to `values`."""
    p = ocp.default_parameters().copy()
    for name, v in values.items():
        b = ocp.parameter_block(name)
        p[b.offset: b.offset + b.size] = v
    return p
