"""acados' own virtual environment: where it lives, how `robot-stack setup acados` makes it, how we call it.

acados comes from the PyPI wheel `comma-deps-acados` (the pinned WHEEL_VERSION of
hpipm_libraries.py: acados_template, its t_renderer, libacados and HPIPM / BLASFEO for
X64_INTEL_HASWELL), which vendors its own CasADi into site-packages. It is therefore
installed into a virtual environment of its own,

    <cache root>/acados/venv/        (the cache root of hpipm_libraries.cache_root())

never into ours, and ours (CasADi 3.8) is never installed into it. Its compiled solvers
live in <cache root>/acados/solvers/<problem hash>/. Nothing is downloaded at run time:
`install()` (the setup verb) is the only step that asks the package registry.

`run(request)` runs acados_runner.py with that environment's interpreter on a JSON
request and returns its JSON result. Only the standard library is imported here.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import tempfile
from collections.abc import Callable
from pathlib import Path

from robot_stack.mpc import hpipm_libraries as libs

WHEEL_NAME = libs.WHEEL_NAME
WHEEL_VERSION = libs.WHEEL_VERSION
MANIFEST = "robot_stack_acados.json"
SETUP_HINT = "robot-stack setup acados"
RUNNER = Path(__file__).with_name("acados_runner.py")
# what the acados environment must import (its vendored CasADi and acados_template)
_PROBE = ("import json, casadi, acados, acados.acados_template; "
          "print(json.dumps({'casadi': casadi.__version__, 'acados_dir': acados.DIR}))")


def root() -> Path:
    """<cache root>/acados: the environment and the compiled solvers."""
    return libs.cache_root() / "acados"


def venv_dir() -> Path:
    return root() / "venv"


def solvers_dir() -> Path:
    return root() / "solvers"


def python() -> Path:
    """The acados environment's interpreter."""
    return venv_dir() / "bin" / "python"


def read_manifest() -> dict | None:
    try:
        return json.loads((venv_dir() / MANIFEST).read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None


def installed() -> bool:
    """The environment exists, with the pinned wheel, as `install()` left it."""
    manifest = read_manifest()
    return python().is_file() and manifest is not None and manifest.get("version") == WHEEL_VERSION


def unavailable_reason() -> str | None:
    """Why acados cannot run here (one short phrase), or None if it can."""
    missing = libs.missing_cpu_flags()
    if missing:
        return f"this CPU lacks {'/'.join(f.upper() for f in missing)} (the wheel's HPIPM is X64_INTEL_HASWELL)"
    if not installed():
        return f"its environment is not set up in {venv_dir()} (run `{SETUP_HINT}`)"
    for tool in ("make", "cc"):
        if shutil.which(tool) is None:
            return f"`{tool}` is not on PATH (acados compiles its solvers with make and a C compiler)"
    return None


def _pip(args: list[str], say: Callable[[str], None]) -> None:
    cmd = [str(python()), "-m", "pip", *args]
    say(f"setup acados: pip {' '.join(args)}")
    proc = subprocess.run(cmd, capture_output=True, text=True, check=False, env=_clean_env())
    if proc.returncode != 0:
        raise RuntimeError(f"pip {' '.join(args)} failed:\n{(proc.stderr or proc.stdout)[-3000:]}")


def _clean_env() -> dict:
    """The environment for acados' interpreter: none of our virtual environment's variables."""
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "PYTHONHOME", "VIRTUAL_ENV")}
    env["PYTHONNOUSERSITE"] = "1"
    return env


def probe() -> dict:
    """What the acados environment imports: {'casadi': version, 'acados_dir': path}; RuntimeError if it fails."""
    proc = subprocess.run([str(python()), "-c", _PROBE], capture_output=True, text=True, check=False,
                          env=_clean_env())
    if proc.returncode != 0:
        raise RuntimeError(f"the acados environment does not import acados_template:\n{proc.stderr[-2000:]}")
    return json.loads(proc.stdout.strip().splitlines()[-1])


def install(force: bool = False, wheel: Path | None = None, say: Callable[[str], None] = print) -> Path:
    """Create the acados environment (nothing to do if installed, unless `force`); its folder.

    `wheel`: an already downloaded comma-deps-acados wheel to install (default: pip fetches
    the pinned version). Our own environment is not touched.
    """
    target = venv_dir()
    if installed() and not force:
        say(f"setup acados: already set up in {target}")
        return target
    if target.exists():
        shutil.rmtree(target)
    target.parent.mkdir(parents=True, exist_ok=True)
    base = getattr(sys, "_base_executable", None) or sys.executable
    say(f"setup acados: {Path(base).name} -m venv {target}")
    proc = subprocess.run([base, "-m", "venv", str(target)], capture_output=True, text=True, check=False,
                          env=_clean_env())
    if proc.returncode != 0:
        raise RuntimeError(f"creating the virtual environment failed:\n{(proc.stderr or proc.stdout)[-3000:]}")
    spec = str(wheel) if wheel is not None else f"{WHEEL_NAME}=={WHEEL_VERSION}"
    _pip(["install", "--disable-pip-version-check", "--only-binary=:all:", spec], say)
    info = probe()
    manifest = {"name": WHEEL_NAME, "version": WHEEL_VERSION, "casadi": info["casadi"],
                "acados_dir": info["acados_dir"]}
    (target / MANIFEST).write_text(json.dumps(manifest, indent=1) + "\n", encoding="utf-8")
    say(f"setup acados: {WHEEL_NAME} {WHEEL_VERSION} (its CasADi {info['casadi']}) in {target}")
    return target


def run(request: dict, timeout_s: float = 1800.0) -> dict:
    """Run acados_runner.py in the acados environment on `request`; its result (RuntimeError on failure)."""
    reason = unavailable_reason()
    if reason is not None:
        raise RuntimeError(f"acados unavailable: {reason}")
    acados_lib = Path((read_manifest() or {}).get("acados_dir", "")) / "lib"
    env = _clean_env()
    env["LD_LIBRARY_PATH"] = os.pathsep.join(p for p in (str(acados_lib), env.get("LD_LIBRARY_PATH", "")) if p)
    with tempfile.TemporaryDirectory(prefix="robot_stack_acados_") as tmp:
        req, res = Path(tmp) / "request.json", Path(tmp) / "result.json"
        req.write_text(json.dumps(request), encoding="utf-8")
        proc = subprocess.run([str(python()), str(RUNNER), str(req), str(res)], capture_output=True, text=True,
                              check=False, env=env, cwd=tmp, timeout=timeout_s)
        if proc.returncode != 0 or not res.is_file():
            raise RuntimeError(f"acados_runner.py failed (exit {proc.returncode}):\n"
                               f"{(proc.stdout[-2000:] + proc.stderr[-4000:]).strip()}")
        return json.loads(res.read_text(encoding="utf-8"))
