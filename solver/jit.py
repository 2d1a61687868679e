"""How the solver's functions are compiled (docs/model.md §11): two decorators, one place for numba's options.

* :func:`compiled` — a numba function of arrays and numbers, callable from Python as well (numba's
  CPython wrapper unboxes its arguments). The band solves, the contact law, the hat's shape.
* :func:`kernel` — a step function of the solver's typed bundles (``TrackArrays``, ``Channels``,
  ``State``, ...), called by other compiled functions. It is compiled *without* the CPython and C
  wrappers: unboxing a bundle of some forty arrays is several times the code of the function itself,
  and was most of the compile time of the step loop (issue 30). Called from Python (the reference
  engine, ``kernel.run_steps.py_func``; the stepper's start; tests), it runs its Python source,
  calling the functions below it the same way, so nothing compiled is ever entered through a
  wrapper it does not have. A kernel is marked for LLVM to inline into its compiled callers
  (``forceinline``), so that the step loop runs as one function, as numba's own IR inliner made it,
  without that inliner's cost (it deep-copies and re-types a function's IR at every call site).
  Kernels are compiled without reference counting (``_nrt=False``):
  they allocate nothing and return no arrays, and a caller compiled the same way pays no atomic
  reference-count calls for the arrays it takes out of its bundles (``allocates=True`` for the
  few that make the scratch arrays).

``inline=True`` inlines the function into its compiled callers at numba's IR level: kept for small
helpers, where a call would cost more than the body, and for the helpers of a ``fastmath`` function,
whose arithmetic must take its caller's flags.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from numba.core import types
from numba.core.registry import CPUDispatcher

__all__ = ["compiled", "kernel"]



def _options(inline: bool, fastmath: bool | set[str]) -> dict[str, Any]:
    opts: dict[str, Any] = {"error_model": "numpy"}
    if inline:
        opts["inline"] = "always"
    if fastmath:
        opts["fastmath"] = fastmath
    return opts


def compiled(fn: Callable | None = None, *, inline: bool = False, fastmath: bool | set[str] = False,
             nrt: bool = True) -> Any:
    """``numba.njit`` with the solver's options (a function of arrays and numbers)."""
    opts = _options(inline, fastmath)
    if not nrt:
        opts["_nrt"] = False

    return _decorator(Compiled, opts, fn)


class Compiled(CPUDispatcher):
    """numba's dispatcher, compiling one machine function per argument *type*: a call from compiled code
    with a constant argument (``small_solve(a, b, m, 1)``) does not compile a version for the value 1,
    as numba does by default (literal types), but takes the one for int64."""

    def get_call_template(self, args: tuple, kws: dict) -> Any:
        return super().get_call_template(tuple(types.unliteral(a) for a in args),
                                         {k: types.unliteral(v) for k, v in kws.items()})


class Kernel(Compiled):
    """A dispatcher without a CPython wrapper: called from Python, it runs the Python source."""

    def __call__(self, *args: Any, **kwargs: Any) -> Any:
        return self.py_func(*args, **kwargs)


def kernel(fn: Callable | None = None, *, inline: bool = False, fastmath: bool | set[str] = False,
           allocates: bool = False, call: bool = False) -> Any:
    """A step function of the solver's bundles (see the module docstring). ``call=True``: its compiled
    callers call it rather than inline it (a kernel run once per recorded row, whose inlined code would
    only lengthen the loop's compile)."""
    opts = _options(inline, fastmath)
    opts.update(nopython=True, no_cpython_wrapper=True, no_cfunc_wrapper=True)
    if not allocates:
        opts["_nrt"] = False
    if not inline and not call:
        opts["forceinline"] = True
    return _decorator(Kernel, opts, fn)


def _decorator(cls: type[Compiled], opts: dict[str, Any], fn: Callable | None) -> Any:
    def deco(f: Callable) -> Any:
        d = cls(py_func=f, locals={}, targetoptions={"nopython": True, **opts})
        d.enable_caching()  # numba's on-disk cache (solver/jit_cache.py keeps it consistent)
        return d

    return deco(fn) if fn is not None else deco
