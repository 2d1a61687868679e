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

The loops hand their bundles to the kernels by reference (:func:`by_ref`): a pointer, whose fields
are loaded where they are read. numba passes a named tuple by value, flattened into its arrays'
fields (``TrackArrays`` alone is 376 LLVM arguments), and every kernel and every call of one
unpacked and repacked them all. A function called from Python as well (the band solves of a
``BandFactor``), or a kernel its callers call rather than inline (``call=True``), still takes the
bundle's value, loaded whole at the call: one version is compiled for Python and the loops alike,
and a called kernel does not let its caller's bundles escape (LLVM then keeps their fields in
registers).

A compiled function's module (the loops' among them) is optimised by one ``-O3`` pipeline
(:class:`OnceOptimisedLibrary`), not numba's two. numba's comparison of compile flags, which its typing
makes at every overload it resolves, is replaced by one that gives the same answers faster
(:func:`_config_eq`). While numba compiles, Python's garbage collector runs rarely
(:func:`collecting_rarely`).

``inline=True`` marks a function for LLVM to inline into its compiled callers (a kernel is so
marked by default); ``inline="ir"`` inlines it at numba's IR level instead, for the helpers of a
``fastmath`` function, whose arithmetic must take its caller's flags, and for the few kernels that
return a reference to a view of a bundle (``batch_kernel.case_state``, ...: the view is stored in the
calling loop's frame).
"""

from __future__ import annotations

import gc
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from typing import Any

import llvmlite.binding as llvm
from numba.core import cgutils, types
from numba.core.codegen import JITCodeLibrary, JITCPUCodegen
from numba.core.compiler import CompilerBase, DefaultPassBuilder
from numba.core.compiler_lock import global_compiler_lock
from numba.core.compiler_machinery import LoweringPass, register_pass
from numba.core.imputils import impl_ret_borrowed, lower_builtin, lower_cast, lower_getattr_generic
from numba.core.registry import CPUDispatcher
from numba.core.target_extension import get_local_target
from numba.core.targetconfig import TargetConfig
from numba.core.typed_passes import AnnotateTypes
from numba.core.types.functions import BaseFunction
from numba.core.typing.templates import AttributeTemplate
from numba.extending import infer_getattr, models, register_model, type_callable

__all__ = ["by_ref", "compiled", "kernel"]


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

    #: compiled for references to bundles (:func:`by_ref`) where its callers pass them, else for the bundles
    takes_refs = False

    def compile(self, sig: Any) -> Any:
        with global_compiler_lock, collecting_rarely():  # (numba's lock is re-entrant: it orders the depth count)
            return super().compile(sig)

    def get_call_template(self, args: tuple, kws: dict) -> Any:
        return super().get_call_template(tuple(self._formal(a) for a in args),
                                         {k: self._formal(v) for k, v in kws.items()})

    def _formal(self, arg: types.Type) -> types.Type:
        """The type the function is compiled for, given an argument of type ``arg``. For a reference to a
        bundle, the bundle itself unless :attr:`takes_refs`: a function called from Python as well (the
        band solves of a ``BandFactor``) is compiled once, for the bundles Python passes, and a kernel
        its callers call (``kernel(call=True)``) does not let their bundles' memory escape, which would
        keep LLVM from holding their fields in registers."""
        arg = types.unliteral(arg)
        return arg.dtype if isinstance(arg, BundleRef) and not self.takes_refs else arg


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
    if inline != "ir":
        opts["forceinline"] = not call  # (set either way: numba's callee inherits its caller's if unset)
    return _decorator(Kernel, opts, fn, called=call)


class SolverLibrary(JITCodeLibrary):  # (its hooks are numba's internals: see LINK_ONLY)
    """numba's library, whose per-function passes build their pipeline once per module, not once per
    function, and run it on the functions the module defines only (numba builds a pass builder and
    its pipeline for every function, declarations included: some 13 % of those passes' time)."""

    def _optimize_functions(self, ll_module: Any) -> None:
        ll_module.data_layout = self._codegen._data_layout
        fpm, pb = self._codegen._function_pass_manager()
        for func in ll_module.functions:
            if not func.is_declaration:
                with self._recorded_timings.record(f"Function passes on {func.name!r}", pb):
                    fpm.run(func, pb)


class LinkOnlyLibrary(SolverLibrary):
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


class CalledLibrary(LinkOnlyLibrary):
    """A :class:`LinkOnlyLibrary` whose function LLVM does not inline into its callers (``noinline``):
    a kernel run once per recorded row (``kernel(call=True)``), called, so that its code is optimised
    once, not once more in every loop that calls it."""

    def _optimize_functions(self, ll_module: Any) -> None:
        for func in ll_module.functions:
            if not func.is_declaration and b"alwaysinline" not in list(func.attributes):
                func.add_function_attribute("noinline")
        super()._optimize_functions(ll_module)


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


class OnceOptimisedLibrary(SolverLibrary):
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


#: LLVM's options for the process's compiles (``llvmlite.binding.set_option``), the loop optimiser's
#: two that only multiplied the code (docs/model.md §11, "How the loop is compiled"):
#:
#: * ``-unroll-runtime=false``: x86's defaults let the ``-O3`` loop unroller unroll every loop whose
#:   trip count is known only at run time, four to eight times, with a remainder loop after it;
#:   the step loop has some hundred such loops, over a band's width, a wheel's channels, the
#:   sleepers, and each is run a few times per step. Off, the step loop's LLVM time went 16.8 →
#:   9.4 s, and its one-wheel step was 6–15 % faster (a smaller loop, fewer branches);
#: * ``-force-vector-interleave=1``: a vectorised loop runs one vector per iteration, not two to
#:   four side by side (9.4 → 7.0 s; the step as fast).
#:
#: Loops of a constant count are still unrolled in full, and loops still vectorised.
LLVM_OPTIONS = ("-unroll-runtime=false", "-force-vector-interleave=1")
for _option in LLVM_OPTIONS:
    llvm.set_option("trackviz", _option)


#: Python's garbage-collector thresholds while a compile runs (:func:`collecting_rarely`); its defaults are
#: (700, 10, 10)
COMPILE_GC_THRESHOLDS = (20_000, 20, 20)
_compile_depth = 0


@contextmanager
def collecting_rarely() -> Iterator[None]:
    """Python's cyclic garbage collector run rarely while numba compiles (:data:`COMPILE_GC_THRESHOLDS`),
    the process's thresholds restored when the outermost compile ends.

    numba's compile allocates millions of small objects (its IR, llvmlite's IR, types), most of them
    alive until the compile ends: at Python's default threshold (a collection every 700 net
    allocations) the collector ran thousands of times over them, a tenth of the step loop's cold
    compile (issue 30, docs/verification.md). A collection every 20 000 costs some 15 MB more at
    the peak. Called under numba's compiler lock (compiles are nested: a function's callees compile
    while it is typed)."""
    global _compile_depth
    saved = gc.get_threshold() if _compile_depth == 0 else None
    if saved is not None:
        gc.set_threshold(*COMPILE_GC_THRESHOLDS)
    _compile_depth += 1
    try:
        yield
    finally:
        _compile_depth -= 1
        if saved is not None:
            gc.set_threshold(*saved)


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
_CalledKernelCompiler = _pipeline_into(CalledLibrary, cached=False)
_CompiledCompiler = _pipeline_into(OnceOptimisedLibrary, cached=True)


#: the numba internals LinkOnlyLibrary overrides are there (else kernels compile as numba does: slower,
#: the same machine code)
LINK_ONLY = all(callable(getattr(JITCodeLibrary, name, None)) for name in (
    "_optimize_final_module", "_optimize_functions", "_finalize_final_module", "_finalize_dynamic_globals",
    "_verify_declare_only_symbols")
) and all(callable(getattr(JITCPUCodegen, name, None)) for name in ("_module_pass_manager", "_function_pass_manager"))


def _config_eq(self: TargetConfig, other: object) -> bool:
    """numba's ``TargetConfig.__eq__``, the same answer: every option's value (set, or its default)
    equal, the same options. numba builds both sides' dicts of values through properties for it, about
    40 µs, and its typing compares the compile's flags at every lookup of an overload's implementation
    (``templates._get_impl``, whose cache keys hold them): some 120 000 times, about 5 s of the step
    loop's compile (issue 30). Two configurations of one class differ only in the options one of them
    sets (an option neither sets is its default in both)."""
    if self is other:
        return True
    if not isinstance(other, TargetConfig):
        return NotImplemented
    mine, theirs = self.options, other.options
    a, b = self._values, other._values
    if mine is theirs:
        return a == b or all(a.get(k, mine[k].default) == b.get(k, mine[k].default) for k in a.keys() | b.keys())
    if mine.keys() != theirs.keys():
        return False
    return all(a.get(k, o.default) == b.get(k, theirs[k].default) for k, o in mine.items())


def _config_hash(self: TargetConfig) -> int:
    """numba's ``TargetConfig.__hash__``, the same value (it hashes the sorted option names), without
    building the dict of values first."""
    return hash(tuple(sorted(self.options)))


#: numba's own, for the tests (``tests/test_jit.py``: the patched ones give the same answers)
NUMBA_CONFIG_EQ, NUMBA_CONFIG_HASH = TargetConfig.__eq__, TargetConfig.__hash__
if hasattr(TargetConfig, "options") and hasattr(TargetConfig, "values"):  # the internals they replace
    TargetConfig.__eq__, TargetConfig.__hash__ = _config_eq, _config_hash


def _remembered_call_type(self: BaseFunction, context: Any, args: tuple, kws: dict) -> Any:
    """numba's ``BaseFunction.get_call_type``, the same answer, remembered where it depends only on
    its arguments' types: a builtin typed by numba's own templates (an array's ``getitem`` and
    ``setitem``, arithmetic, ``bool``), whose implementation is looked up by the builtin itself.

    numba resolves a call by trying the function's templates in turn (``operator.getitem`` has a
    dozen), each an overload that compiles, fails and records why, at every call site and at every
    pass of its type propagation: the step loop's typing resolved ``getitem`` 2 300 times for some 40
    distinct argument types, about 5 s in all with the arithmetic (issue 30). A call resolved by an
    overload (``max``, a numpy function) is not remembered: its implementation is compiled for the
    compile's flags."""
    try:
        key = (context, get_local_target(context), tuple(args), tuple(kws.items()))
        memo = self.__dict__.setdefault("_trackviz_call_types", {})
        sig = memo.get(key)
    except TypeError:  # an unhashable argument type: not remembered
        return NUMBA_GET_CALL_TYPE(self, context, args, kws)
    if sig is None:
        sig = NUMBA_GET_CALL_TYPE(self, context, args, kws)
        if sig is not None and self._impl_keys.get(sig.args) is self.typing_key:
            memo[key] = sig
    return sig


#: numba's own, for the tests (``tests/test_jit.py``: the remembered answers are numba's)
NUMBA_GET_CALL_TYPE = BaseFunction.get_call_type
if "_impl_keys" in BaseFunction.__init__.__code__.co_names:  # the internal it reads
    BaseFunction.get_call_type = _remembered_call_type


def _decorator(cls: type[Compiled], opts: dict[str, Any], fn: Callable | None, called: bool = False) -> Any:
    def deco(f: Callable) -> Any:
        if cls is Kernel and LINK_ONLY:  # linked into its callers' cached machine code, never cached on its own
            d = cls(py_func=f, locals={}, targetoptions={"nopython": True, **opts},
                    pipeline_class=_CalledKernelCompiler if called else _KernelCompiler)
        else:
            extra = {"pipeline_class": _CompiledCompiler} if LINK_ONLY else {}
            d = cls(py_func=f, locals={}, targetoptions={"nopython": True, **opts}, **extra)
            d.enable_caching()  # numba's on-disk cache (solver/jit_cache.py keeps it consistent)
        d.takes_refs = cls is Kernel and not called
        return d

    return deco(fn) if fn is not None else deco


def by_ref(bundle: Any) -> Any:
    """``bundle`` (a named tuple), passed by reference to the compiled functions it is handed on to.

    In Python it is ``bundle`` itself. In compiled code it is a pointer to the bundle, stored once in
    the caller's frame, whose fields are loaded where they are read (a field that is a bundle is
    again a reference to it). numba passes a named tuple by value, flattened: the step loop's
    ``TrackArrays`` alone is 376 LLVM arguments, and every kernel and every call of one unpacked and
    repacked all of them (issue 30). A reference is one argument: the step loop compiled about 7 %
    faster, and its one-wheel step was about 10 % faster (docs/verification.md). The bundles' arrays
    are written in place, never the bundles, so a reference sees what the value would.
    """
    return bundle


class BundleRef(types.Type):
    """The numba type of ``by_ref(bundle)``: a pointer to a named tuple's data (``dtype``)."""

    def __init__(self, dtype: types.BaseNamedTuple) -> None:
        self.dtype = dtype
        super().__init__(name=f"ref[{dtype}]")

    def can_convert_to(self, typingctx: Any, other: types.Type) -> Any:
        """To the bundle's value (loaded whole), for a function compiled for it (``Compiled._formal``)."""
        return types.Conversion.safe if other == self.dtype else None


register_model(BundleRef)(models.PointerModel)


@type_callable(by_ref)
def _type_by_ref(context: Any) -> Callable:
    def typer(bundle: types.Type) -> types.Type | None:
        if isinstance(bundle, types.BaseNamedTuple):
            return BundleRef(bundle)
        return bundle if isinstance(bundle, BundleRef) else None

    return typer


@lower_builtin(by_ref, types.BaseNamedTuple)
def _store_bundle(context: Any, builder: Any, sig: Any, args: tuple) -> Any:
    model = context.data_model_manager[sig.args[0]]
    slot = cgutils.alloca_once(builder, model.get_data_type())  # in the function's entry block
    builder.store(_as_data(model, builder, args[0]), slot)
    return slot


def _as_data(model: Any, builder: Any, value: Any) -> Any:
    """numba's ``model.as_data``, the value itself where it is its data (a bundle of arrays and 8-byte numbers:
    numba would take it apart and put it together again, member by member, some 400 instructions of IR
    built in Python for a ``TrackArrays``)."""
    return value if model.get_value_type() == model.get_data_type() else model.as_data(builder, value)


def _load_data(model: Any, builder: Any, ptr: Any) -> Any:
    """numba's ``model.load_from_data_pointer``, one load where the value is its data (:func:`_as_data`)."""
    if model.get_value_type() == model.get_data_type():
        return builder.load(ptr)
    return model.load_from_data_pointer(builder, ptr)


@lower_builtin(by_ref, BundleRef)
def _same_ref(context: Any, builder: Any, sig: Any, args: tuple) -> Any:
    return args[0]


@infer_getattr
class _BundleRefAttributes(AttributeTemplate):
    key = BundleRef

    def generic_resolve(self, ref: BundleRef, attr: str) -> types.Type | None:
        fields = ref.dtype.fields
        if attr not in fields:
            return None
        t = ref.dtype.types[fields.index(attr)]
        return BundleRef(t) if isinstance(t, types.BaseNamedTuple) else t


@lower_getattr_generic(BundleRef)
def _load_field(context: Any, builder: Any, ref: BundleRef, value: Any, attr: str) -> Any:
    i = ref.dtype.fields.index(attr)
    ptr = cgutils.gep_inbounds(builder, value, 0, i)
    t = ref.dtype.types[i]
    if isinstance(t, types.BaseNamedTuple):
        return ptr
    return impl_ret_borrowed(context, builder, t, _load_data(context.data_model_manager[t], builder, ptr))


@lower_cast(BundleRef, types.BaseNamedTuple)
def _load_bundle(context: Any, builder: Any, fromty: BundleRef, toty: types.Type, value: Any) -> Any:
    return _load_data(context.data_model_manager[toty], builder, value)

