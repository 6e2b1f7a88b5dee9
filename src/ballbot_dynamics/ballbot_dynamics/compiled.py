"""Optional native compilation of CasADi Functions, cached on disk.

The numeric hot paths (``Model.forward_dynamics``, ``forward_dynamics_batch``, the RK4
step) are several times faster as C than in CasADi's virtual machine. ``compiled(f)``
generates C for ``f``, compiles it once with the system C compiler into a cache
directory keyed by the hash of the source (so later processes only ``dlopen`` it), and
returns ``casadi.external``. Without a compiler, with ``BALLBOT_DYNAMICS_COMPILE=0``, or
on any compile error it returns ``f`` unchanged: results are identical, only slower.

Compiled Functions carry no derivative information; the symbolic ``Model.f_*`` handles
remain the SX Functions, so planners can still differentiate them.

``compiled_nodes(f)`` is the batched variant for a Function of one vector input and one
vector output evaluated at many points ("nodes"), when the number of points changes
from call to call (the shape planner evaluates Gamma at the integration nodes of
whatever duration it is asked for): the generated C gets a loop over the rows of an
(N, n_in) array, so one native call serves any N and no CasADi Map is built per N.
"""
from __future__ import annotations

import ctypes
import hashlib
import os
import pathlib
import shutil
import subprocess
import tempfile
import warnings

import casadi as ca
import numpy as np

__all__ = ["compiled", "compiled_nodes", "NodeBatch", "compiler_available", "cache_dir"]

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




def _library(name: str, source: str) -> pathlib.Path:
    """Path of the shared library built from ``source``; compiled only if not cached."""
    cc = _compiler()
    digest = hashlib.sha1((source + cc + " ".join(_FLAGS) + ca.__version__).encode()).hexdigest()[:16]
    directory = _writable_cache()
    lib = directory / f"{name}_{digest}.so"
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
    return lib


def _source(f: ca.Function) -> str:
    gen = ca.CodeGenerator(f.name() + ".c")
    gen.add(f)
    return gen.dump()


def compiled(f: ca.Function, enabled: bool | None = None) -> ca.Function:
    """Native version of ``f`` (same name, inputs, outputs), or ``f`` itself."""
    if enabled is None:
        enabled = compiler_available()
    if not enabled:
        return f
    try:
        return ca.external(f.name(), str(_library(f.name(), _source(f))))
    except Exception as exc:  # fall back to the (identical, slower) VM Function
        warnings.warn(f"ballbot_dynamics: compiling {f.name()} failed ({exc}); using the CasADi VM")
        return f


# One call evaluates f at every row: the work vectors are allocated once per call.
_NODE_LOOP = """
#include <stdlib.h>
CASADI_SYMBOL_EXPORT int {name}_nodes(casadi_int n, const casadi_real* in, casadi_real* out) {{
  const casadi_real* arg[{sz_arg}] = {{0}};
  casadi_real* res[{sz_res}] = {{0}};
  casadi_int* iw = (casadi_int*) malloc(sizeof(casadi_int) * {sz_iw});
  casadi_real* w = (casadi_real*) malloc(sizeof(casadi_real) * {sz_w});
  int flag = (iw == 0 || w == 0);
  for (casadi_int k = 0; k < n && !flag; ++k) {{
    arg[0] = in + k * {n_in};
    res[0] = out + k * {n_out};
    flag = {name}(arg, res, iw, w, 0);
  }}
  free(iw);
  free(w);
  return flag;
}}
"""


class NodeBatch:
    """``f`` (one dense input of ``n_in``, one dense output of ``n_out`` entries) at each
    row of an (N, n_in) array: ``batch(inputs, out=None) -> (N, n_out)``.

    ``native`` tells whether one C call does the loop (see ``compiled_nodes``); otherwise
    a CasADi Map of ``f`` per N evaluates in the virtual machine (identical results).
    """

    def __init__(self, f: ca.Function, library: pathlib.Path | None = None):
        if f.n_in() != 1 or f.n_out() != 1:
            raise ValueError(f"{f.name()}: a node batch needs one input and one output")
        if not (f.sparsity_in(0).is_dense() and f.sparsity_out(0).is_dense()):
            raise ValueError(f"{f.name()}: input and output must be dense")
        self.f = f
        self.n_in, self.n_out = f.nnz_in(0), f.nnz_out(0)
        self.library = library
        self._maps: dict[int, ca.Function] = {}
        self._call = None
        if library is not None:
            fn = getattr(ctypes.CDLL(str(library)), f"{f.name()}_nodes")
            fn.argtypes = [ctypes.c_longlong, ctypes.c_void_p, ctypes.c_void_p]
            fn.restype = ctypes.c_int
            self._call = fn

    @property
    def native(self) -> bool:
        return self._call is not None

    def __call__(self, inputs: np.ndarray, out: np.ndarray | None = None) -> np.ndarray:
        x = np.ascontiguousarray(inputs, dtype=float).reshape(-1, self.n_in)
        n = x.shape[0]
        if out is None:
            out = np.empty((n, self.n_out))
        elif out.shape != (n, self.n_out) or not out.flags.c_contiguous or out.dtype != float:
            raise ValueError(f"{self.f.name()}: out must be a C-contiguous ({n}, {self.n_out}) array")
        if self._call is not None:
            if self._call(n, x.ctypes.data, out.ctypes.data):
                raise FloatingPointError(f"{self.f.name()}: native evaluation failed")
            return out
        mapped = self._maps.get(n)
        if mapped is None:
            if len(self._maps) > 8:
                self._maps.clear()
            mapped = self._maps[n] = self.f.map(n)
        out[:] = np.asarray(mapped(x.T)).T
        return out


def compiled_nodes(f: ca.Function, enabled: bool | None = None) -> NodeBatch:
    """``NodeBatch`` of ``f`` whose loop over the nodes is C compiled with ``f`` into the
    disk cache (once; later processes only load it), or the VM fallback when disabled,
    without a compiler, or on a compile error."""
    if enabled is None:
        enabled = compiler_available()
    if not enabled:
        return NodeBatch(f)
    try:
        loop = _NODE_LOOP.format(name=f.name(), sz_arg=max(1, f.sz_arg()),
                                 sz_res=max(1, f.sz_res()), sz_iw=max(1, f.sz_iw()),
                                 sz_w=max(1, f.sz_w()), n_in=f.nnz_in(0), n_out=f.nnz_out(0))
        return NodeBatch(f, _library(f.name() + "_nodes", _source(f) + loop))
    except Exception as exc:
        warnings.warn(f"ballbot_dynamics: compiling {f.name()} failed ({exc}); using the CasADi VM")
        return NodeBatch(f)
