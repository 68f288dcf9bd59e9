"""CasADi functions to C, compiled with the system compiler, loaded back; a compile cache.

`load_function(f, options)` returns a function with the same inputs and outputs as
`f`: with `options.codegen` the CasADi C code generator writes `f` to C, the
compiler builds a shared library and `casadi.external` loads it; otherwise `f`
itself is returned (it runs in CasADi's virtual machine).

The cache lives in `options.cache_dir` (default `$ROBOT_STACK_CACHE/mpc` or
`~/.cache/robot_stack/mpc`), one library per key; the key is the sha256 of the
generated C source, the compiler command and flags, the compiler's version line and
the CasADi version. A second start with the same expressions compiles nothing.
`COMPILATIONS` counts compiler runs in this process (tests use it to prove that
changing parameter values never recompiles).
"""

from __future__ import annotations

import hashlib
import os
import shutil
import subprocess
import tempfile
import threading
from dataclasses import dataclass
from pathlib import Path

import casadi as ca

from robot_stack.config import Config

# Number of compiler runs in this process (read by tests and the benchmark).
COMPILATIONS = 0
# Number of libraries loaded from the cache without compiling.
CACHE_HITS = 0
_LOCK = threading.Lock()


class CompilerNotFoundError(RuntimeError):
    """No C compiler: the message names the missing compiler and the `codegen = false` switch."""


@dataclass(frozen=True)
class CodegenOptions:
    """How the solver's functions are evaluated: compiled C (`codegen`) or CasADi's VM."""

    codegen: bool = True
    compiler: str = "gcc"
    flags: tuple[str, ...] = ("-O2", "-fPIC", "-shared")
    cache_dir: str | None = None
    timeout_s: float = 600.0

    @classmethod
    def from_config(cls, cfg: Config) -> "CodegenOptions":
        """Read a `[codegen]` table: codegen (bool), compiler, flags (list), cache_dir, timeout_s."""
        codegen = cfg.get("codegen", True, type=bool)
        flags = cfg.get("flags", list(cls.flags), type=list)
        if not all(isinstance(f, str) for f in flags):
            raise ValueError(f"{cfg.source}: key '{cfg.path}.flags' must be a list of strings")
        return cls(codegen=codegen, compiler=cfg.string("compiler", cls.compiler),
                   flags=tuple(flags), cache_dir=cfg.get("cache_dir", None, type=str),
                   timeout_s=cfg.positive("timeout_s", cls.timeout_s))


def cache_dir(options: CodegenOptions) -> Path:
    """The directory holding compiled libraries (created if absent)."""
    if options.cache_dir:
        d = Path(options.cache_dir).expanduser()
    else:
        root = os.environ.get("ROBOT_STACK_CACHE") or os.path.join(os.path.expanduser("~"), ".cache", "robot_stack")
        d = Path(root) / "mpc"
    d.mkdir(parents=True, exist_ok=True)
    return d


def compiler_version(compiler: str) -> str:
    """First line of `compiler --version`; CompilerNotFoundError if the compiler is absent."""
    path = shutil.which(compiler)
    if path is None:
        raise CompilerNotFoundError(
            f"C compiler {compiler!r} not found on PATH; install it (e.g. apt-get install gcc), set "
            f"[codegen] compiler to one that exists, or set [codegen] codegen = false to run the MPC "
            f"functions in CasADi's virtual machine (slower, no compiler needed)")
    out = subprocess.run([path, "--version"], capture_output=True, text=True, check=False)
    return (out.stdout or out.stderr).splitlines()[0] if (out.stdout or out.stderr) else path


def load_function(f: ca.Function, options: CodegenOptions) -> ca.Function:
    """`f` compiled (from the cache when possible) or, with codegen off, `f` itself."""
    if not options.codegen:
        return f
    global COMPILATIONS, CACHE_HITS
    version = compiler_version(options.compiler)
    with tempfile.TemporaryDirectory(prefix="robot_stack_cg_") as tmp:
        c_name = f"{f.name()}.c"
        gen = ca.CodeGenerator(c_name, {"with_header": False})
        gen.add(f)
        gen.generate(tmp + os.sep)
        source = Path(tmp, c_name).read_bytes()
        h = hashlib.sha256()
        for part in (source, options.compiler.encode(), " ".join(options.flags).encode(),
                     version.encode(), ca.__version__.encode()):
            h.update(part)
            h.update(b"\0")
        key = h.hexdigest()[:32]
        target = cache_dir(options) / f"{f.name()}_{key}.so"
        with _LOCK:
            if target.is_file():
                CACHE_HITS += 1
            else:
                _compile(Path(tmp, c_name), target, options)
                COMPILATIONS += 1
    return ca.external(f.name(), str(target))


def _compile(source: Path, target: Path, options: CodegenOptions) -> None:
    # Build next to the target under a unique name, then rename: a concurrent process
    # never loads a half-written library.
    partial = target.with_name(f"{target.name}.{os.getpid()}.part")
    cmd = [options.compiler, *options.flags, str(source), "-o", str(partial), "-lm"]
    try:
        proc = subprocess.run(cmd, capture_output=True, text=True, timeout=options.timeout_s, check=False)
    except FileNotFoundError as exc:
        raise CompilerNotFoundError(f"C compiler {options.compiler!r} could not be run: {exc}") from exc
    except subprocess.TimeoutExpired as exc:
        raise RuntimeError(f"compiling {source.name} took longer than {options.timeout_s} s "
                           f"([codegen] timeout_s); command: {' '.join(cmd)}") from exc
    if proc.returncode != 0:
        partial.unlink(missing_ok=True)
        raise RuntimeError(f"compiling {source.name} failed ({' '.join(cmd)}):\n{proc.stderr[-2000:]}")
    os.replace(partial, target)
