"""CasADi functions to C, compiled with the system compiler, loaded back; a compile cache.

One mechanism for every part that code-generates (the MPC's stage functions, the
robot models' dynamics):

- `compile_functions([f, g], options)` writes one C file holding the functions,
  compiles it into `lib<name>.so` and loads each function back with
  `casadi.external`; `load_function(f, options)` does it for one function and
  returns `f` itself when `options.codegen` is off (CasADi's virtual machine).
- The cache lives outside the repository, in `options.cache_dir` or
  `$ROBOT_STACK_CACHE/codegen` (default `~/.cache/robot_stack/codegen`), one folder
  per key: the sha256 of the serialized functions, the CasADi version, the compiler
  (path and version line) and the flags. A second start compiles nothing.
- `COMPILATIONS` and `CACHE_HITS` count compiler runs and cache hits in this
  process (tests use them to prove that changing parameter values never recompiles).
- No compiler: `CompilerNotFoundError`, naming it and the `codegen = false` switch.
- Keyed libraries, for functions whose symbolic graph costs more to build than to load
  (the whole-body QP's data: ~0.6 s of Python): `keyed_library(key, options)` finds the
  library and the metadata that `remember_library(key, compiled, meta, options)` filed
  under a key the caller derives from everything the graph is built from (its source
  files by `source_digest`, the model, the config; `library_key` adds the CasADi version,
  the compiler and the flags). A hit loads the compiled code without building the graph;
  a changed source file, model or config is another key, so never a stale library.
"""

from __future__ import annotations

import hashlib
import json
import os
import shutil
import signal
import subprocess
import tempfile
import threading
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Sequence

import casadi as ca

from robot_stack.config import Config

COMPILATIONS = 0  # compiler runs in this process
CACHE_HITS = 0    # libraries found in the cache
_LOCK = threading.Lock()
ALWAYS_FLAGS = ("-shared", "-fPIC")


class CompilerNotFoundError(RuntimeError):
    """No usable C compiler: the message names it and the `codegen = false` switch."""


@dataclass(frozen=True)
class CodegenOptions:
    """How functions are evaluated: compiled C (`codegen`) or CasADi's VM; compiler, flags, cache, timeout."""

    codegen: bool = True
    compiler: str = "gcc"
    flags: tuple[str, ...] = ("-O2",)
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


@dataclass
class CompiledFunctions:
    """Functions loaded from a compiled library, with what it took to get them."""

    functions: dict[str, ca.Function]  # name -> casadi.external
    library: Path
    cached: bool                       # the library was already in the cache
    codegen_seconds: float             # writing the C file (0 if cached)
    compile_seconds: float             # the compiler run (0 if cached)
    c_bytes: int                       # size of the generated C source


def cache_root(options: CodegenOptions | None = None) -> Path:
    """The cache folder: options.cache_dir, else `$ROBOT_STACK_CACHE/codegen`, else `~/.cache/robot_stack/codegen`."""
    if options is not None and options.cache_dir:
        return Path(options.cache_dir).expanduser()
    base = os.environ.get("ROBOT_STACK_CACHE")
    return (Path(base) if base else Path.home() / ".cache" / "robot_stack") / "codegen"


def compiler_identity(compiler: str) -> str:
    """Path and version line of the compiler; CompilerNotFoundError if it is absent or does not run."""
    path = shutil.which(compiler)
    hint = ("install it (e.g. apt-get install gcc), name another compiler ([codegen] compiler), or set "
            "[codegen] codegen = false to run the functions in CasADi's virtual machine (slower)")
    if path is None:
        raise CompilerNotFoundError(f"C compiler {compiler!r} not found on PATH; {hint}")
    try:
        stamp = (path, os.stat(path).st_mtime_ns)
    except OSError as exc:
        raise CompilerNotFoundError(f"C compiler {compiler!r} at {path} does not run ({exc}); {hint}") from exc
    known = _IDENTITIES.get(stamp)    # one `--version` run per compiler binary and process
    if known is not None:
        return known
    try:
        out = subprocess.run([path, "--version"], capture_output=True, text=True, timeout=30)
    except (OSError, subprocess.SubprocessError) as exc:
        raise CompilerNotFoundError(f"C compiler {compiler!r} at {path} does not run ({exc}); {hint}") from exc
    text = out.stdout or out.stderr
    _IDENTITIES[stamp] = f"{path}\n{text.splitlines()[0] if text else ''}"
    return _IDENTITIES[stamp]


_IDENTITIES: dict[tuple[str, int], str] = {}


def function_hash(functions: Sequence[ca.Function], identity: str, flags: Sequence[str]) -> str:
    """sha256 over the serialized functions, the CasADi version, the compiler identity and the flags."""
    h = hashlib.sha256()
    for part in (ca.__version__, identity, "\0".join(flags)):
        h.update(part.encode())
        h.update(b"\0")
    for f in functions:
        h.update(f.name().encode())
        h.update(f.serialize().encode())
    return h.hexdigest()


def compile_functions(functions: Sequence[ca.Function], options: CodegenOptions = CodegenOptions(),
                      name: str | None = None) -> CompiledFunctions:
    """Generate C for `functions`, compile to a shared library (cached), load each with casadi.external.

    `name` names the library (default: the first function's). RuntimeError with the
    compiler's output if compilation fails or exceeds options.timeout_s.
    """
    global COMPILATIONS, CACHE_HITS
    if not functions:
        raise ValueError("functions must not be empty")
    names = [f.name() for f in functions]
    if len(set(names)) != len(names):
        raise ValueError(f"function names must be unique, got {names}")
    name = name or names[0]
    identity = compiler_identity(options.compiler)
    flags = tuple(options.flags)
    directory = cache_root(options) / function_hash(functions, identity, flags)[:24]
    library = directory / f"lib{name}.so"
    source = directory / f"{name}.c"
    codegen_s = compile_s = 0.0
    with _LOCK:
        cached = library.is_file()
        if cached:
            CACHE_HITS += 1
        else:
            directory.mkdir(parents=True, exist_ok=True)
            t0 = time.perf_counter()
            gen = ca.CodeGenerator(f"{name}.c", {"with_header": False})
            for f in functions:
                gen.add(f)
            gen.generate(str(directory) + os.sep)
            codegen_s = time.perf_counter() - t0
            t0 = time.perf_counter()
            _compile(source, library, options.compiler, flags, options.timeout_s)
            compile_s = time.perf_counter() - t0
            COMPILATIONS += 1
    loaded = {n: ca.external(n, str(library)) for n in names}
    return CompiledFunctions(loaded, library, cached, codegen_s, compile_s,
                             source.stat().st_size if source.exists() else 0)


def load_function(f: ca.Function, options: CodegenOptions) -> ca.Function:
    """`f` compiled (from the cache when possible) or, with codegen off, `f` itself."""
    if not options.codegen:
        return f
    return compile_functions([f], options).functions[f.name()]


def source_digest(paths: Sequence[os.PathLike | str]) -> str:
    """sha256 over the named files' paths (as given) and contents, in the given order."""
    h = hashlib.sha256()
    for path in paths:
        h.update(str(path).encode())
        h.update(b"\0")
        h.update(Path(path).read_bytes())
        h.update(b"\0")
    return h.hexdigest()


def library_key(parts: Sequence[str], options: CodegenOptions) -> str:
    """sha256 of `parts` (the caller's description of what its graph is built from) with the
    CasADi version, the compiler identity and the flags: the key of a keyed library."""
    h = hashlib.sha256()
    for part in (ca.__version__, compiler_identity(options.compiler), "\0".join(options.flags), *parts):
        h.update(part.encode())
        h.update(b"\0")
    return h.hexdigest()


def _key_file(key: str, options: CodegenOptions) -> Path:
    return cache_root(options) / "keys" / f"{key[:40]}.json"


def keyed_library(key: str, options: CodegenOptions) -> tuple[dict[str, ca.Function], dict] | None:
    """(functions by name, metadata) filed under `key` by `remember_library`, or None: no entry,
    another key's entry under the same prefix, a library gone from the cache, or codegen off."""
    global CACHE_HITS
    if not options.codegen:
        return None
    try:
        entry = json.loads(_key_file(key, options).read_text())
    except (OSError, ValueError):
        return None
    library = Path(entry.get("library", ""))
    if entry.get("key") != key or not library.is_file():
        return None
    with _LOCK:
        CACHE_HITS += 1
    return {n: ca.external(n, str(library)) for n in entry["names"]}, entry.get("meta", {})


def remember_library(key: str, compiled: CompiledFunctions, meta: dict, options: CodegenOptions) -> None:
    """File `compiled`'s library and `meta` (JSON-serialisable) under `key`; an unwritable cache
    only costs the next process the graph build."""
    path = _key_file(key, options)
    entry = {"key": key, "library": str(compiled.library), "names": sorted(compiled.functions), "meta": meta}
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, partial = tempfile.mkstemp(suffix=".json.part", dir=path.parent)
        with os.fdopen(fd, "w") as f:
            json.dump(entry, f)
        os.replace(partial, path)      # readers never see a half-written entry
    except OSError:
        pass


def _compile(source: Path, target: Path, compiler: str, flags: Sequence[str], timeout_s: float) -> None:
    # build under a unique name next to the target, then rename: no process ever
    # loads a half-written library
    fd, partial = tempfile.mkstemp(suffix=".so.part", dir=target.parent)
    os.close(fd)
    extra = [f for f in ALWAYS_FLAGS if f not in flags]
    cmd = [shutil.which(compiler) or compiler, *flags, *extra, str(source), "-o", partial, "-lm"]
    try:
        # its own process group: on a timeout the compiler's children (cc1, as) die with it
        proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                                start_new_session=True)
    except FileNotFoundError as exc:
        os.unlink(partial)
        raise CompilerNotFoundError(f"C compiler {compiler!r} could not be run: {exc}") from exc
    try:
        _, stderr = proc.communicate(timeout=timeout_s)
    except subprocess.TimeoutExpired as exc:
        os.killpg(proc.pid, signal.SIGKILL)
        proc.communicate()
        os.unlink(partial)
        raise RuntimeError(f"compiling {source.name} took longer than {timeout_s} s "
                           f"([codegen] timeout_s); command: {' '.join(cmd)}") from exc
    if proc.returncode != 0:
        os.unlink(partial)
        raise RuntimeError(f"compiling {source} failed ({' '.join(cmd)}):\n{stderr[-4000:]}")
    os.replace(partial, target)
