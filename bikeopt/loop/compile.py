"""Compile CasADi functions to shared libraries once and reuse them across runs and processes.

CasADi's code generator turns a step map into C source, to which a small loop driver is added
(CasADi's own ``mapaccum`` copies the constant inputs to every step, which dominated the run
time); the source is hashed together with the compiler command and CasADi's version, compiled
with ``gcc -O2`` into a verified cache product (:mod:`bikeopt.products`) and loaded with ctypes.
Identical maps (the same model structure) therefore compile once per machine; later runs and
worker processes load the library in milliseconds. Without a C
compiler (or with ``BIKEOPT_NO_COMPILE=1``), and for a map missing from a cache that cannot be
written, the functions run in CasADi's virtual machine: slower, and bikeopt says so once.
"""

from __future__ import annotations

import hashlib
import os
import shutil
import subprocess
import warnings
from pathlib import Path

import casadi as ca

from bikeopt.products import obtain
from bikeopt.runtime import CacheUnwritableError

FLAGS = ("-O2", "-shared", "-fPIC")
_warned = False


def compiler() -> str | None:
    """The C compiler used, or None when compilation is off or unavailable."""
    if os.environ.get("BIKEOPT_NO_COMPILE", "") not in ("", "0"):
        return None
    return os.environ.get("CC") if os.environ.get("CC") else shutil.which("gcc") or shutil.which(
        "cc")


def _warn_once(reason: str) -> None:
    global _warned
    if not _warned:
        warnings.warn(f"bikeopt: {reason}; CasADi functions run uncompiled (slower)",
                      RuntimeWarning, stacklevel=3)
        _warned = True


class CompileError(RuntimeError):
    """The C compiler rejected a generated step map."""


def build_library(source: str, name: str, cc: str) -> Path | None:
    """The shared library of C ``source``: the verified product ``compiled`` of its hash.

    The key holds the source's SHA-256, the compiler command and flags, and CasADi's version;
    the library is checked against its recorded SHA-256 before it is loaded (a truncated or
    empty file would otherwise crash the process when loaded) and rebuilt when it does not
    verify.

    Parameters
    ----------
    source : str
        C source (CasADi's generated code plus the loop driver).
    name : str
        Function name (the library's file name).
    cc : str
        Compiler command.

    Returns
    -------
    Path or None
        The library, or None when compilation failed or the cache cannot take it (with one
        warning).
    """
    inputs = {"source_sha256": hashlib.sha256(source.encode()).hexdigest(), "compiler": cc,
              "flags": list(FLAGS), "casadi": ca.__version__, "name": name}

    def make(folder: Path) -> None:
        c_file = folder / f"{name}.c"
        c_file.write_text(source)
        proc = subprocess.run([cc, *FLAGS, str(c_file), "-o", str(folder / f"{name}.so"),
                               "-lm"], capture_output=True, text=True)
        c_file.unlink()
        if proc.returncode != 0:
            raise CompileError(proc.stderr.strip()[:200])

    try:
        product = obtain("compiled", inputs, make, describe=f"the compiled step map {name}")
    except CompileError as exc:
        _warn_once(f"compiling {name} failed ({exc})")
        return None
    except CacheUnwritableError as exc:  # a read-only cache still serves the maps it has
        _warn_once(f"{exc}")
        return None
    return product.path(f"{name}.so")


_DRIVER = r"""
#include <stdlib.h>
#include <string.h>
CASADI_SYMBOL_EXPORT int bikeopt_run_@NAME@(const double* z0, const double* U, const double* K,
    const double* P, double* zf, double* out, long n_steps, long nz, long nu, long nout) {
  casadi_int sz_arg, sz_res, sz_iw, sz_w;
  @NAME@_work(&sz_arg, &sz_res, &sz_iw, &sz_w);
  const casadi_real** arg = malloc(sizeof(casadi_real*) * (sz_arg > 4 ? sz_arg : 4));
  casadi_real** res = malloc(sizeof(casadi_real*) * (sz_res > 2 ? sz_res : 2));
  casadi_int* iw = malloc(sizeof(casadi_int) * (sz_iw > 0 ? sz_iw : 1));
  casadi_real* w = malloc(sizeof(casadi_real) * (sz_w > 0 ? sz_w : 1));
  double* za = malloc(sizeof(double) * nz);
  double* zb = malloc(sizeof(double) * nz);
  int flag = 0;
  memcpy(za, z0, sizeof(double) * nz);
  for (long k = 0; k < n_steps; ++k) {
    arg[0] = za; arg[1] = U + k * nu; arg[2] = K; arg[3] = P;
    res[0] = zb; res[1] = out + k * nout;
    if (@NAME@(arg, res, iw, w, 0)) { flag = 1; break; }
    double* t = za; za = zb; zb = t;
  }
  memcpy(zf, za, sizeof(double) * nz);
  free(arg); free(res); free(iw); free(w); free(za); free(zb);
  return flag;
}
"""


class LoopRunner:
    """Runs a step map ``(z, u, K, P) -> (z_next, out)`` over many steps.

    Compiled (a C loop around CasADi's generated step, loaded with ctypes) when a compiler is
    available; otherwise CasADi's ``mapaccum`` in its virtual machine. Call it as
    ``runner(z0, U, K, P)`` with ``U`` of shape (N, n_inputs); it returns ``(z_N, out)`` with
    ``out`` of shape (N, n_outputs).

    Parameters
    ----------
    step : casadi.Function
        The step map, inputs ``(z, u, K, P)`` and outputs ``(z_next, out)``, all column
        vectors; its name names the compiled library.
    """

    def __init__(self, step: ca.Function):
        self.step = step
        self.nz, self.nu = step.size1_in(0), step.size1_in(1)
        self.nout = step.size1_out(1)
        self._lib = None
        self._vm = {}
        cc = compiler()
        if cc is None:
            _warn_once("no C compiler found (or BIKEOPT_NO_COMPILE is set)")
            return
        name = step.name()
        gen = ca.CodeGenerator(f"{name}.c", {"with_header": False})
        gen.add(step)
        source = gen.dump() + _DRIVER.replace("@NAME@", name)
        lib = build_library(source, name, cc)
        if lib is not None:
            import ctypes

            self._lib = ctypes.CDLL(str(lib))
            fn = getattr(self._lib, f"bikeopt_run_{name}")
            dbl = ctypes.POINTER(ctypes.c_double)
            fn.argtypes = [dbl] * 6 + [ctypes.c_long] * 4
            fn.restype = ctypes.c_int
            self._fn = fn

    @property
    def is_compiled(self) -> bool:
        """Whether runs use the compiled C loop (False: CasADi's virtual machine)."""
        return self._lib is not None

    def __call__(self, z0, U, K, P):
        import numpy as np

        U = np.ascontiguousarray(U, dtype=float)
        n_steps = U.shape[0]
        z0 = np.ascontiguousarray(z0, dtype=float)
        K = np.ascontiguousarray(K, dtype=float)
        P = np.ascontiguousarray(P, dtype=float)
        if self._lib is not None:
            import ctypes

            zf = np.empty(self.nz)
            out = np.empty((n_steps, self.nout))
            ptr = ctypes.POINTER(ctypes.c_double)
            flag = self._fn(*(a.ctypes.data_as(ptr) for a in (z0, U, K, P, zf, out)),
                            n_steps, self.nz, self.nu, self.nout)
            if flag:
                raise RuntimeError(f"step map {self.step.name()} failed")
            return zf, out
        return self._run_vm(z0, U, K, P)

    def _block(self, size: int):
        """``(z, U_block, K, P) -> (z_next, out)`` over ``size`` steps in the virtual machine."""
        if size not in self._vm:
            # mapaccum broadcasts K and P to every step; blocks keep that copy small.
            acc = self.step.mapaccum("acc", size)
            z, u = ca.MX.sym("z", self.nz), ca.MX.sym("u", self.nu, size)
            k, p = ca.MX.sym("K", self.step.size1_in(2)), ca.MX.sym("P", self.step.size1_in(3))
            zs, outs = acc(z, u, k, p)
            self._vm[size] = ca.Function("blk", [z, u, k, p], [zs[:, -1], outs])
        return self._vm[size]

    def _run_vm(self, z0, U, K, P, block: int = 100):
        import numpy as np

        n_steps = U.shape[0]
        z = z0
        outs = []
        # Whole blocks, then one block of the remainder: padding the last block with zero
        # inputs would run the state past the last step.
        for start in range(0, n_steps, block):
            size = min(block, n_steps - start)
            z, out = self._block(size)(z, U[start:start + size].T, K, P)
            outs.append(np.asarray(out).T)
        out = np.vstack(outs) if outs else np.empty((0, self.nout))
        return np.asarray(z).ravel(), out
