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
  A kernel's LLVM module is kept only to be linked (:class:`LinkOnlyLibrary`): numba would
  optimise it at ``-O3`` with its callees linked in and generate its machine code, at every level
  of the call tree, though only the loop's own machine code ever runs; the loop optimises and
  generates the whole once. Kernels are therefore not cached on their own: the loops are, with
  every kernel in them. Kernels are compiled without reference counting (``_nrt=False``):
  they allocate nothing and return no arrays, and a caller compiled the same way pays no atomic
  reference-count calls for the arrays it takes out of its bundles (``allocates=True`` for the
  few that make the scratch arrays).

A compiled function's module (the loops' among them) is optimised by one ``-O3`` pipeline
(:class:`OnceOptimisedLibrary`), not numba's two. numba's comparison of compile flags, which its typing
makes at every overload it resolves, is replaced by one that gives the same answers faster
(:func:`_config_eq`).

``inline=True`` marks a function for LLVM to inline into its compiled callers (a kernel is so
marked by default); ``inline="ir"`` inlines it at numba's IR level instead, for the helpers of a
``fastmath`` function, whose arithmetic must take its caller's flags, and for the few kernels that
return views of a bundle (``batch_kernel.case_state``, ...).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from numba.core import types
from numba.core.codegen import JITCodeLibrary, JITCPUCodegen
from numba.core.compiler import CompilerBase, DefaultPassBuilder
from numba.core.compiler_machinery import LoweringPass, register_pass
from numba.core.registry import CPUDispatcher
from numba.core.targetconfig import TargetConfig
from numba.core.typed_passes import AnnotateTypes

__all__ = ["compiled", "kernel"]


def _options(inline: bool | str, fastmath: bool | set[str]) -> dict[str, Any]:
    opts: dict[str, Any] = {"error_model": "numpy"}
    if inline == "ir":
        opts["inline"] = "always"
    elif inline:
        opts["forceinline"] = True
    if fastmath:
        opts["fastmath"] = fastmath
    return opts


def compiled(fn: Callable | None = None, *, inline: bool | str = False, fastmath: bool | set[str] = False,
             nrt: bool = True) -> Any:
    """``numba.njit`` with the solver's options (a function of arrays and numbers)."""
    opts = _options(inline, fastmath)
    opts["no_cfunc_wrapper"] = True  # numba's C-callable wrapper: never called, yet lowered, optimised and cached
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


def kernel(fn: Callable | None = None, *, inline: bool | str = False, fastmath: bool | set[str] = False,
           allocates: bool = False, call: bool = False) -> Any:
    """A step function of the solver's bundles (see the module docstring). ``call=True``: its compiled
    callers call it rather than inline it (a kernel run once per recorded row, whose inlined code would
    only lengthen the loop's compile)."""
    opts = _options(inline, fastmath)
    opts.update(nopython=True, no_cpython_wrapper=True, no_cfunc_wrapper=True)
    if not allocates:
        opts["_nrt"] = False
    if inline != "ir" and not call:
        opts["forceinline"] = True
    return _decorator(Kernel, opts, fn)


class LinkOnlyLibrary(JITCodeLibrary):  # (its hooks are numba's internals: see LINK_ONLY)
    """A kernel's LLVM module, kept only to be linked into its compiled callers.

    numba optimises every function's module at ``-O3`` with its callees linked in, and generates its
    machine code. A kernel is never entered natively on its own (it has no wrapper), and its callers
    link its IR and optimise the whole again: done at every level of the call tree, that work grew
    with the depth of the tree times its size, and was most of the step loop's LLVM time. This
    library runs only numba's per-function passes and the linking; the loop's own library (an
    ordinary one) optimises and generates the machine code once, for the whole loop.
    """

    @property
    def codegen(self) -> Any:
        return _NoEnvCodegen(self._codegen)

    def _optimize_final_module(self) -> None:
        pass

    def _finalize_final_module(self) -> None:
        self._finalize_dynamic_globals()
        self._verify_declare_only_symbols()
        self._finalized = True


class _NoEnvCodegen:
    """numba's code generator, except that it does not set a kernel's environment: the kernel has no
    machine code of its own for it to live in (its callers' copies get theirs)."""

    def __init__(self, codegen: Any) -> None:
        self._codegen = codegen

    def set_env(self, env_name: str, env: Any) -> None:
        pass

    def __getattr__(self, name: str) -> Any:
        return getattr(self._codegen, name)


#: how numba names a function's CPython wrapper (``FunctionDescriptor.llvm_cpython_wrapper_name``)
CPYTHON_WRAPPER_PREFIX = "_ZN7cpython"


class OnceOptimisedLibrary(JITCodeLibrary):  # (its hooks are numba's internals: see LINK_ONLY)
    """An ordinary library whose final module is optimised by one ``-O3`` pipeline, not two, and
    whose CPython wrapper is not optimised at all.

    numba runs the whole ``-O3`` module pipeline twice on every library: a "cheap" pass first,
    to inline calls so that its reference-count pruning sees them, then the full one. The
    solver's compiled functions count no references (``_nrt=False`` kernels; the loops are
    compiled the same way), so the first pass only doubles the optimiser's time: about half the
    step loop's LLVM time. The reference-count pruning still runs (in the full pipeline), for the
    few functions that do allocate.

    The wrapper (it unboxes the arguments, a few hundred arrays for the step loop, and calls the
    function) is marked ``optnone``: the step loop's was a fifth of its module, and its optimisation
    and code generation about 4 s of the compile, for code run once per call of many steps.
    """

    def _optimize_functions(self, ll_module: Any) -> None:
        for func in ll_module.functions:
            if func.name.startswith(CPYTHON_WRAPPER_PREFIX) and not func.is_declaration:
                func.add_function_attribute("noinline")  # (optnone requires it)
                func.add_function_attribute("optnone")
        super()._optimize_functions(ll_module)

    def _optimize_final_module(self) -> None:
        mpm, mpb = self._codegen._module_pass_manager()
        with self._recorded_timings.record("Module passes (full optimization)", mpb):
            mpm.run(self._final_module, mpb)


def _pipeline_into(library_class: type, cached: bool) -> type:
    """numba's nopython pipeline (a compiler class), lowering into a library of ``library_class``."""

    @register_pass(mutates_CFG=False, analysis_only=False)
    class _Library(LoweringPass):
        _name = f"trackviz_{library_class.__name__}"

        def __init__(self) -> None:
            LoweringPass.__init__(self)

        def run_pass(self, state: Any) -> bool:
            state.library = library_class(state.targetctx.codegen(), state.func_id.func_qualname)
            if cached:
                state.library.enable_object_caching()  # as numba does for its own, to be cached on disk
            return True

    class _Compiler(CompilerBase):
        def define_pipelines(self) -> list:
            pm = DefaultPassBuilder.define_nopython_pipeline(self.state)
            pm.add_pass_after(_Library, AnnotateTypes)
            pm.finalize()
            return [pm]

    return _Compiler


_KernelCompiler = _pipeline_into(LinkOnlyLibrary, cached=False)
_CompiledCompiler = _pipeline_into(OnceOptimisedLibrary, cached=True)


#: the numba internals LinkOnlyLibrary overrides are there (else kernels compile as numba does: slower,
#: the same machine code)
LINK_ONLY = all(callable(getattr(JITCodeLibrary, name, None)) for name in (
    "_optimize_final_module", "_optimize_functions", "_finalize_final_module", "_finalize_dynamic_globals",
    "_verify_declare_only_symbols")
) and callable(getattr(JITCPUCodegen, "_module_pass_manager", None))


def _config_eq(self: TargetConfig, other: object) -> bool:
    """numba's ``TargetConfig.__eq__``, the same answer: every option's value (set, or its default)
    equal, the same options. numba builds both sides' dicts of values through properties for it, about
    40 µs, and its typing compares the compile's flags at every lookup of an overload's implementation
    (``templates._get_impl``, whose cache keys hold them): some 130 000 times, about 5 s of the step
    loop's compile (issue 30)."""
    if self is other:
        return True
    if not isinstance(other, TargetConfig):
        return NotImplemented
    mine, theirs = self.options, other.options
    if mine.keys() != theirs.keys():
        return False
    a, b = self._values, other._values
    return all(a.get(k, o.default) == b.get(k, theirs[k].default) for k, o in mine.items())


def _config_hash(self: TargetConfig) -> int:
    """numba's ``TargetConfig.__hash__``, the same value (it hashes the sorted option names), without
    building the dict of values first."""
    return hash(tuple(sorted(self.options)))


#: numba's own, for the tests (``tests/test_jit.py``: the patched ones give the same answers)
NUMBA_CONFIG_EQ, NUMBA_CONFIG_HASH = TargetConfig.__eq__, TargetConfig.__hash__
if hasattr(TargetConfig, "options") and hasattr(TargetConfig, "values"):  # the internals they replace
    TargetConfig.__eq__, TargetConfig.__hash__ = _config_eq, _config_hash


def _decorator(cls: type[Compiled], opts: dict[str, Any], fn: Callable | None) -> Any:
    def deco(f: Callable) -> Any:
        if cls is Kernel and LINK_ONLY:  # linked into its callers' cached machine code, never cached on its own
            return cls(py_func=f, locals={}, targetoptions={"nopython": True, **opts},
                       pipeline_class=_KernelCompiler)
        extra = {"pipeline_class": _CompiledCompiler} if LINK_ONLY else {}
        d = cls(py_func=f, locals={}, targetoptions={"nopython": True, **opts}, **extra)
        d.enable_caching()  # numba's on-disk cache (solver/jit_cache.py keeps it consistent)
        return d

    return deco(fn) if fn is not None else deco
