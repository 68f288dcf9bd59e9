"""Code generation of casadi.Functions to a shared library, with a compile cache.

`compile_functions([f, g], flags=("-O2",))` writes one C file holding the
functions, compiles it with the C compiler into `lib<name>.so` and loads each
function back with `casadi.external`. Output lives in a cache directory outside
the repository, `$ROBOT_STACK_CACHE/codegen/<hash>/` (default
`~/.cache/robot_stack/codegen/<hash>/`), keyed by a hash of the serialized
functions, the compiler, its version and the flags: an unchanged expression is
compiled once.
"""

from __future__ import annotations

import hashlib
import os
import shutil
import subprocess
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Sequence

import casadi as ca

DEFAULT_FLAGS = ("-O2",)


class CompilerNotFoundError(RuntimeError):
    """No C compiler of the requested name on PATH."""


@dataclass
class CompiledFunctions:
    """Functions loaded from a compiled library, with what it took to get them."""

    functions: dict[str, ca.Function]  # name -> casadi.external
    library: Path
    cached: bool  # True if the library was already in the cache
    codegen_seconds: float  # writing the C file (0 if cached)
    compile_seconds: float  # the compiler run (0 if cached)
    c_bytes: int  # size of the generated C source


def cache_root() -> Path:
    """`$ROBOT_STACK_CACHE/codegen`, default `~/.cache/robot_stack/codegen`."""
    base = os.environ.get("ROBOT_STACK_CACHE")
    root = Path(base) if base else Path.home() / ".cache" / "robot_stack"
    return root / "codegen"


def _compiler_identity(compiler: str) -> str:
    path = shutil.which(compiler)
    if path is None:
        raise CompilerNotFoundError(
            f"C compiler '{compiler}' not found on PATH; code generation needs one "
            f"(e.g. `apt-get install gcc`), or pass another compiler name")
    try:
        version = subprocess.run([path, "--version"], capture_output=True, text=True, timeout=30).stdout
    except (OSError, subprocess.SubprocessError) as err:
        raise CompilerNotFoundError(f"C compiler '{compiler}' at {path} does not run: {err}") from err
    return f"{path}\n{version.splitlines()[0] if version else ''}"


def function_hash(functions: Sequence[ca.Function], compiler_identity: str, flags: Sequence[str]) -> str:
    """sha256 over the serialized functions, casadi version, compiler and flags."""
    h = hashlib.sha256()
    h.update(ca.__version__.encode())
    h.update(compiler_identity.encode())
    h.update("\0".join(flags).encode())
    for f in functions:
        h.update(f.name().encode())
        h.update(f.serialize().encode())
    return h.hexdigest()


def compile_functions(functions: Sequence[ca.Function], name: str | None = None,
                      flags: Sequence[str] = DEFAULT_FLAGS, compiler: str = "gcc",
                      cache_dir: Path | None = None) -> CompiledFunctions:
    """Generate C for `functions`, compile it to a shared library (cached) and
    load each back with casadi.external. `name` names the library (default: the
    first function's name). Raises CompilerNotFoundError if `compiler` is missing
    and RuntimeError with the compiler's output if compilation fails."""
    if not functions:
        raise ValueError("functions must not be empty")
    names = [f.name() for f in functions]
    if len(set(names)) != len(names):
        raise ValueError(f"function names must be unique, got {names}")
    name = name or names[0]
    identity = _compiler_identity(compiler)
    flags = tuple(flags)
    digest = function_hash(functions, identity, flags)
    directory = (cache_dir or cache_root()) / digest[:24]
    library = directory / f"lib{name}.so"
    source = directory / f"{name}.c"
    cached = library.is_file()
    codegen_s = compile_s = 0.0
    if not cached:
        directory.mkdir(parents=True, exist_ok=True)
        t0 = time.perf_counter()
        cg = ca.CodeGenerator(f"{name}.c")
        for f in functions:
            cg.add(f)
        cg.generate(str(directory) + os.sep)
        codegen_s = time.perf_counter() - t0
        # compile to a temporary name, then rename: a concurrent reader never
        # sees a half-written library
        fd, tmp = tempfile.mkstemp(suffix=".so", dir=directory)
        os.close(fd)
        cmd = [shutil.which(compiler), *flags, "-shared", "-fPIC", str(source), "-o", tmp, "-lm"]
        t0 = time.perf_counter()
        proc = subprocess.run(cmd, capture_output=True, text=True)
        compile_s = time.perf_counter() - t0
        if proc.returncode != 0:
            os.unlink(tmp)
            raise RuntimeError(f"compiling {source} failed ({' '.join(cmd)}):\n{proc.stderr[-4000:]}")
        os.replace(tmp, library)
    loaded = {n: ca.external(n, str(library)) for n in names}
    return CompiledFunctions(loaded, library, cached, codegen_s, compile_s, source.stat().st_size if source.exists() else 0)
