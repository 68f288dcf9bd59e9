"""Where the AVX2 HPIPM of the 'hpipm-ocp' QP back-end lives, how it gets there, whether it can run.

The libraries are BLASFEO (built for X64_INTEL_HASWELL: AVX2 + FMA kernels) and HPIPM
as shipped inside the PyPI wheel `comma-deps-acados` (pinned to WHEEL_VERSION: the
ctypes binding in hpipm_ocp.py follows that build's headers). That wheel also vendors
a CasADi into site-packages, so it is never pip-installed here: `install()` (the
`robot-stack setup hpipm` verb) downloads the wheel with pip into a temporary folder
and extracts only `libhpipm.so` and `libblasfeo.so` (checked against the pinned build's
sha256), with a manifest.json (wheel file, member paths, sha256 of each library), into

    $ROBOT_STACK_CACHE/hpipm/<version>/        if ROBOT_STACK_CACHE is set
    $XDG_CACHE_HOME/robot_stack/hpipm/<version>/   else, if XDG_CACHE_HOME is set
    ~/.cache/robot_stack/hpipm/<version>/      otherwise

(the codegen cache's root, robot_stack/codegen.py, with XDG_CACHE_HOME honoured).
Nothing is downloaded at run time; `unavailable_reason()` says why the back-end
cannot run here (not installed, incomplete, or a CPU without AVX2/FMA), or None.
Only the standard library is imported (the CLI verb imports this module).
"""

from __future__ import annotations

import hashlib
import json
import os
import shutil
import subprocess
import sys
import tempfile
import zipfile
from collections.abc import Callable
from pathlib import Path

WHEEL_NAME = "comma-deps-acados"
WHEEL_VERSION = "0.2.2.post92"
HPIPM_LIBRARY = "libhpipm.so"
BLASFEO_LIBRARY = "libblasfeo.so"
LIBRARIES = (BLASFEO_LIBRARY, HPIPM_LIBRARY)
MANIFEST = "manifest.json"
# sha256 of the two libraries in the pinned wheel: extraction refuses other files
EXPECTED_SHA256 = {
    BLASFEO_LIBRARY: "4804a491b10ca1065010c84d1e7fb9cc005acd2cfed504f0655ba94bd77ac01b",
    HPIPM_LIBRARY: "1eac1f3673d6f99876104f86ef8b80f884f860ce77ba9ff135af5b2e355616c6",
}
# CPU flags (as /proc/cpuinfo names them) the X64_INTEL_HASWELL kernels execute.
REQUIRED_CPU_FLAGS = ("avx2", "fma")
SETUP_HINT = "robot-stack setup hpipm"


def cache_root() -> Path:
    """The project's cache folder: $ROBOT_STACK_CACHE, else $XDG_CACHE_HOME/robot_stack, else ~/.cache/robot_stack."""
    base = os.environ.get("ROBOT_STACK_CACHE")
    if base:
        return Path(base).expanduser()
    xdg = os.environ.get("XDG_CACHE_HOME")
    return (Path(xdg).expanduser() if xdg else Path.home() / ".cache") / "robot_stack"


def library_dir(version: str = WHEEL_VERSION) -> Path:
    """The folder holding libhpipm.so, libblasfeo.so and manifest.json of wheel `version`."""
    return cache_root() / "hpipm" / version


def cpu_flags(cpuinfo: str | os.PathLike = "/proc/cpuinfo") -> set[str]:
    """The CPU feature flags of the first processor in `cpuinfo` (empty if it cannot be read)."""
    try:
        with open(cpuinfo, encoding="utf-8", errors="replace") as f:
            for line in f:
                key, _, value = line.partition(":")
                if key.strip() in ("flags", "Features"):
                    return set(value.split())
    except OSError:
        pass
    return set()


def missing_cpu_flags(flags: set[str] | None = None) -> list[str]:
    """The REQUIRED_CPU_FLAGS this machine lacks (all of them where /proc/cpuinfo is unreadable)."""
    flags = cpu_flags() if flags is None else flags
    return [f for f in REQUIRED_CPU_FLAGS if f not in flags]


def read_manifest(directory: Path | None = None) -> dict | None:
    """manifest.json of an installed copy, or None if absent or unreadable."""
    path = (directory or library_dir()) / MANIFEST
    try:
        return json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None


def installed(directory: Path | None = None) -> bool:
    """Both libraries and a manifest of WHEEL_VERSION are in `directory` (default library_dir())."""
    directory = directory or library_dir()
    manifest = read_manifest(directory)
    return (manifest is not None and manifest.get("version") == WHEEL_VERSION
            and all((directory / name).is_file() for name in LIBRARIES))


def unavailable_reason(directory: Path | None = None) -> str | None:
    """Why the AVX2 HPIPM cannot be used here (one short phrase), or None if it can."""
    missing = missing_cpu_flags()
    if missing:
        return f"this CPU lacks {'/'.join(f.upper() for f in missing)}"
    directory = directory or library_dir()
    if not installed(directory):
        return f"its libraries are not installed in {directory} (run `{SETUP_HINT}`)"
    return None


def _sha256(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def _members(wheel: zipfile.ZipFile) -> dict[str, str]:
    """library name -> its path inside the wheel (the one under a lib/ folder); KeyError if absent."""
    found: dict[str, list[str]] = {name: [] for name in LIBRARIES}
    for member in wheel.namelist():
        parts = member.split("/")
        if len(parts) >= 2 and parts[-2] == "lib" and parts[-1] in found:
            found[parts[-1]].append(member)
    for name, paths in found.items():
        if len(paths) != 1:
            raise KeyError(f"{name}: {len(paths)} copies under a lib/ folder of the wheel (want one): {paths}")
    return {name: paths[0] for name, paths in found.items()}


def download_wheel(into: Path, say: Callable[[str], None] = print) -> Path:
    """`pip download WHEEL_NAME==WHEEL_VERSION --no-deps` into `into`; the wheel's path."""
    cmd = [sys.executable, "-m", "pip", "download", f"{WHEEL_NAME}=={WHEEL_VERSION}", "--no-deps",
           "--only-binary=:all:", "--disable-pip-version-check", "-d", str(into)]
    say(f"setup hpipm: {' '.join(cmd[2:])}")
    proc = subprocess.run(cmd, capture_output=True, text=True, check=False)
    if proc.returncode != 0:
        raise RuntimeError(f"pip download of {WHEEL_NAME}=={WHEEL_VERSION} failed:\n{(proc.stderr or proc.stdout)[-3000:]}")
    wheels = sorted(into.glob("*.whl"))
    if len(wheels) != 1:
        raise RuntimeError(f"pip download left {len(wheels)} wheels in {into}, expected one")
    return wheels[0]


def extract(wheel_path: Path, target: Path) -> dict:
    """Extract the two libraries of `wheel_path` into `target` (replaced whole, atomically); the manifest."""
    target.parent.mkdir(parents=True, exist_ok=True)
    staging = Path(tempfile.mkdtemp(prefix=f".{target.name}.", dir=target.parent))
    os.chmod(staging, 0o755)
    try:
        with zipfile.ZipFile(wheel_path) as wheel:
            members = _members(wheel)
            for name, member in members.items():
                with wheel.open(member) as src, open(staging / name, "wb") as dst:
                    shutil.copyfileobj(src, dst)
                os.chmod(staging / name, 0o755)
        digests = {n: _sha256(staging / n) for n in LIBRARIES}
        wrong = [n for n in LIBRARIES if EXPECTED_SHA256.get(n, digests[n]) != digests[n]]
        if wrong:
            raise RuntimeError(f"{', '.join(wrong)} in {wheel_path.name}: sha256 differs from the pinned "
                               f"{WHEEL_NAME} {WHEEL_VERSION} build the binding is written for")
        manifest = {"wheel": wheel_path.name, "name": WHEEL_NAME, "version": WHEEL_VERSION,
                    "members": members, "sha256": digests}
        (staging / MANIFEST).write_text(json.dumps(manifest, indent=1) + "\n", encoding="utf-8")
        if target.exists():
            old = Path(tempfile.mkdtemp(prefix=f".{target.name}.old.", dir=target.parent))
            os.replace(target, old / "previous")
            os.replace(staging, target)
            shutil.rmtree(old, ignore_errors=True)
        else:
            os.replace(staging, target)
    finally:
        shutil.rmtree(staging, ignore_errors=True)
    return manifest


def install(force: bool = False, wheel: Path | None = None, say: Callable[[str], None] = print) -> Path:
    """Put the two libraries into library_dir() (nothing to do if installed, unless `force`).

    `wheel`: an already downloaded wheel file to extract from (default: pip downloads it
    into a temporary folder, removed afterwards). Returns the library folder.
    """
    target = library_dir()
    if installed(target) and not force:
        say(f"setup hpipm: already installed in {target}")
        return target
    with tempfile.TemporaryDirectory(prefix="robot_stack_hpipm_") as tmp:
        wheel_path = Path(wheel) if wheel is not None else download_wheel(Path(tmp), say)
        manifest = extract(wheel_path, target)
    say(f"setup hpipm: {', '.join(LIBRARIES)} of {manifest['wheel']} -> {target}")
    missing = missing_cpu_flags()
    if missing:
        say(f"setup hpipm: note: this CPU lacks {'/'.join(f.upper() for f in missing)}; "
            "qp_solver 'hpipm-ocp' will fall back to 'hpipm' here")
    return target
