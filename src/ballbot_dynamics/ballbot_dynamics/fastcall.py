"""Low-overhead numeric evaluation of CasADi Functions from Python.

``casadi.Function.__call__`` converts every argument to a DM and back (about 40 us per
call). ``FastFunction`` evaluates through ``Function.buffer()`` into preallocated numpy
arrays instead (a few us). ``BatchFunction`` maps a Function over many states in
fixed-size chunks with CasADi's threaded ``map``, reading (N, k) C-ordered numpy arrays
in place: their memory is exactly the column-major (k, N) matrix CasADi expects.
"""
from __future__ import annotations

import os
import threading

import casadi as ca
import numpy as np

__all__ = ["FastFunction", "BatchFunction"]


def _dense_shape(sp):
    return sp.size1(), sp.size2()


class FastFunction:
    """Numeric f(*args) -> output(s) for a Function with dense inputs and outputs.

    Vector outputs come back 1-D, matrix outputs 2-D. A lock keeps the shared buffers
    consistent if several threads call the same model.
    """

    def __init__(self, f: ca.Function):
        self.f = f
        self._in = [np.zeros(f.nnz_in(i)) for i in range(f.n_in())]
        self._out = [np.zeros(f.nnz_out(i)) for i in range(f.n_out())]
        self._in_shapes = [_dense_shape(f.sparsity_in(i)) for i in range(f.n_in())]
        self._out_shapes = [_dense_shape(f.sparsity_out(i)) for i in range(f.n_out())]
        for i in range(f.n_in()):
            if not f.sparsity_in(i).is_dense():
                raise ValueError(f"{f.name()}: input {i} is not dense")
        for i in range(f.n_out()):
            if not f.sparsity_out(i).is_dense():
                raise ValueError(f"{f.name()}: output {i} is not dense")
        self._buf, self._eval = f.buffer()
        for i, a in enumerate(self._in):
            self._buf.set_arg(i, memoryview(a))
        for i, a in enumerate(self._out):
            self._buf.set_res(i, memoryview(a))
        self._lock = threading.Lock()

    def _result(self, i):
        rows, cols = self._out_shapes[i]
        if cols == 1:
            return self._out[i].copy()
        return self._out[i].reshape((rows, cols), order="F").copy()

    def __call__(self, *args):
        if len(args) != len(self._in):
            raise TypeError(f"{self.f.name()}: expected {len(self._in)} arguments, got {len(args)}")
        with self._lock:
            for dst, (rows, cols), a in zip(self._in, self._in_shapes, args):
                a = np.asarray(a, dtype=float)
                if a.size != dst.size:
                    raise ValueError(f"{self.f.name()}: argument of size {a.size}, expected {rows}x{cols}")
                if a.ndim == 2 and cols > 1:
                    dst[:] = a.ravel(order="F")
                else:
                    dst[:] = a.ravel()
            self._eval()
            if len(self._out) == 1:
                return self._result(0)
            return tuple(self._result(i) for i in range(len(self._out)))


class BatchFunction:
    """Evaluate a Function with column-vector inputs/outputs over (N, k) arrays.

    Outputs are (N, k_out) arrays (a tuple of them when the Function has several).
    """

    def __init__(self, f: ca.Function, chunk: int = 4096, threads: int | None = None):
        for i in range(f.n_in()):
            if f.size2_in(i) != 1:
                raise ValueError(f"{f.name()}: batch inputs must be column vectors")
        for i in range(f.n_out()):
            if f.size2_out(i) != 1:
                raise ValueError(f"{f.name()}: batch outputs must be column vectors")
        self.f = f
        self.chunk = int(chunk)
        threads = threads or max(1, os.cpu_count() or 1)
        self.fmap = f.map(self.chunk, "thread", threads) if threads > 1 else f.map(self.chunk)
        self._buf, self._eval = self.fmap.buffer()
        self._n_in = [f.size1_in(i) for i in range(f.n_in())]
        self._n_out = [f.size1_out(i) for i in range(f.n_out())]
        self._pad_in = [np.zeros((self.chunk, k)) for k in self._n_in]
        self._pad_out = [np.zeros((self.chunk, k)) for k in self._n_out]
        self._lock = threading.Lock()

    def __call__(self, *args):
        arrays = []
        N = None
        for k, a in zip(self._n_in, args):
            a = np.ascontiguousarray(np.asarray(a, dtype=float))
            if a.ndim == 1:
                a = a.reshape(1, -1) if a.size == k else a.reshape(-1, 1)
            if a.shape[1] != k:
                raise ValueError(f"{self.f.name()}: batch argument with {a.shape[1]} columns, expected {k}")
            if N is None:
                N = a.shape[0]
            elif a.shape[0] != N:
                raise ValueError(f"{self.f.name()}: batch arguments of different lengths")
            arrays.append(a)
        outs = [np.empty((N, k)) for k in self._n_out]
        c = self.chunk
        with self._lock:
            for start in range(0, N, c):
                stop = min(start + c, N)
                full = stop - start == c
                for i, a in enumerate(arrays):
                    if full:
                        self._buf.set_arg(i, memoryview(a[start:stop]))
                    else:
                        self._pad_in[i][: stop - start] = a[start:stop]
                        self._buf.set_arg(i, memoryview(self._pad_in[i]))
                for i, o in enumerate(outs):
                    self._buf.set_res(i, memoryview(o[start:stop] if full else self._pad_out[i]))
                self._eval()
                if not full:
                    for i, o in enumerate(outs):
                        o[start:stop] = self._pad_out[i][: stop - start]
        return outs[0] if len(outs) == 1 else tuple(outs)
