"""Optional native compilation of CasADi Functions, cached on disk.

The numeric hot paths (``Model.forward_dynamics``, ``forward_dynamics_batch``, the RK4
step) are several times faster as C than in CasADi's virtual machine. ``compiled(f)``
generates C for ``f``, compiles it once with the system C compiler into a cache
directory keyed by the hash of the source (so later processes only ``dlopen`` it), and
returns ``casadi.external``. Without a compiler, with ``BALLBOT_DYNAMICS_COMPILE=0``, or
on any compile error it returns ``f`` unchanged: results are identical, only slower.

Compiled Functions carry no derivative information; the symbolic ``Model.f_*`` handles
remain the SX Functions, so planners can still differentiate them.
"""
from __future__ import annotations

import hashlib
import os
import pathlib
import shutil
import subprocess
import tempfile
import warnings

import casadi as ca

__all__ = ["compiled", "compiler_available", "cache_dir"]

_FLAGS = ["-O2", "-shared", "-fPIC"]


def _compiler() -> str | None:
    return shutil.which(os.environ.get("CC", "cc")) or shutil.which("gcc")


def compiler_available() -> bool:
    return os.environ.get("BALLBOT_DYNAMICS_COMPILE", "1") != "0" and _compiler() is not None


def cache_dir() -> pathlib.Path:
    base = os.environ.get("BALLBOT_DYNAMICS_CACHE")
    if base:
        return pathlib.Path(base)
    xdg = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return pathlib.Path(xdg) / "ballbot_dynamics"


def _writable_cache() -> pathlib.Path:
    for d in (cache_dir(), pathlib.Path(tempfile.gettempdir()) / f"ballbot_dynamics_{os.getuid()}"):
        try:
            d.mkdir(parents=True, exist_ok=True)
            if os.access(d, os.W_OK):
                return d
        except OSError:
            continue
    raise OSError("no writable cache directory for compiled dynamics")


def compiled(f: ca.Function, enabled: bool | None = None) -> ca.Function:
    """Native version of ``f`` (same name, inputs, outputs), or ``f`` itself."""
    if enabled is None:
        enabled = compiler_available()
    if not enabled:
        return f
    try:
        gen = ca.CodeGenerator(f.name() + ".c")
        gen.add(f)
        source = gen.dump()
        cc = _compiler()
        digest = hashlib.sha1((source + cc + " ".join(_FLAGS) + ca.__version__).encode()).hexdigest()[:16]
        directory = _writable_cache()
        lib = directory / f"{f.name()}_{digest}.so"
        if not lib.exists():
            # Compile to private names and rename atomically: several processes may
            # build the same model at once.
            fd, src_tmp = tempfile.mkstemp(suffix=".c", dir=directory)
            with os.fdopen(fd, "w") as stream:
                stream.write(source)
            lib_tmp = src_tmp[:-2] + ".so"
            try:
                subprocess.run([cc, *_FLAGS, "-o", lib_tmp, src_tmp, "-lm"], check=True,
                               capture_output=True, timeout=300)
                os.replace(lib_tmp, lib)
            finally:
                for path in (src_tmp, lib_tmp):
                    if os.path.exists(path):
                        os.remove(path)
        return ca.external(f.name(), str(lib))
    except Exception as exc:  # fall back to the (identical, slower) VM Function
        warnings.warn(f"ballbot_dynamics: compiling {f.name()} failed ({exc}); using the CasADi VM")
        return f
