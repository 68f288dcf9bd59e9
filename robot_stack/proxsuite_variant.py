"""proxsuite, imported with the instruction-set build this project chooses.

proxsuite's package loads its AVX-512, AVX2 or plain (scalar) build at import, the widest
the CPU runs. The vectorised builds give results that depend on where Eigen's buffers fall
in memory (a reduction peels scalars until its data is aligned to the vector width), so one
QP solved in two processes, or by two fresh QP objects, can differ in the last bits, and a
closed loop that amplifies differences (a run near a fall) then ends elsewhere in another
process. The plain build gives every solve bit for bit from its inputs.

`ROBOT_STACK_PROXSUITE` = "plain" (default: reproducible runs) | "auto" (proxsuite's own
choice, e.g. for a real-time set where the ~10-25 % faster solve matters more). Import proxsuite through this module (`from robot_stack.proxsuite_variant import
proxsuite`): once any code has imported proxsuite, its build is fixed for the process, and
`build()` says which one it is.
"""

from __future__ import annotations

import os
import sys
import types

VARIANTS = ("plain", "auto")
DEFAULT = "plain"


def _import_proxsuite():
    variant = os.environ.get("ROBOT_STACK_PROXSUITE", DEFAULT)
    if variant not in VARIANTS:
        raise ValueError(f"ROBOT_STACK_PROXSUITE must be one of {VARIANTS}, got {variant!r}")
    if variant == "plain" and "proxsuite" not in sys.modules:
        # proxsuite's loader asks its `instructionset` module which builds the CPU runs; a stand-in
        # that answers "none" makes it load the plain build (the real module is never imported)
        probe = types.ModuleType("proxsuite.instructionset")
        probe.has_AVX512F = probe.has_AVX2 = lambda: False
        sys.modules["proxsuite.instructionset"] = probe
        try:
            import proxsuite as module
        finally:
            del sys.modules["proxsuite.instructionset"]
        return module
    import proxsuite as module

    return module


proxsuite = _import_proxsuite()


def build() -> str:
    """The loaded build's module name, e.g. 'proxsuite_pywrap' (plain) or 'proxsuite_pywrap_avx2'."""
    return proxsuite._submodule.__name__.rsplit(".", 1)[-1]
