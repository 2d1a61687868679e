"""solver/jit.py: the two ways a solver function is compiled (docs/model.md §11, "How the loop is compiled")."""

from typing import NamedTuple

import llvmlite.binding as llvm
import numpy as np
import pytest
from numba import typeof, types
from numba.core import errors

from solver import jit
from solver.jit import Kernel, by_ref, compiled
from solver.jit import kernel as kernel_deco
from solver.jit_views import column, flat
from solver.step import contact_newton, kernel, linalg, rows, woodbury


@compiled
def _scaled_sum(a, k):
    s = 0.0
    for i in range(a.size):
        s += a[i] * k
    return s


@compiled
def _three_constants(a):
    return _scaled_sum(a, 1) + _scaled_sum(a, 2) + _scaled_sum(a, 3)


@kernel_deco
def _bundle_sum(bundle, k):
    return _scaled_sum(bundle[0], k) + bundle[1].sum()


@compiled
def _calls_kernel(bundle):
    return _bundle_sum(bundle, 2)


def test_constant_arguments_share_one_machine_function():
    a = np.arange(4.0)
    assert _three_constants(a) == 6.0 * 6.0
    # what a compiled caller asks for (numba types a constant argument as a literal), compiled or loaded
    # from numba's cache: the int64 version, for every constant
    for k in (1, 2, 3):
        _scaled_sum.get_call_template((typeof(a), types.literal(k)), {})
    assert len(_scaled_sum.signatures) == 1
    assert _scaled_sum.signatures[0][0] == typeof(a) and _scaled_sum.signatures[0][1] == types.int64


def test_a_kernel_called_from_python_runs_its_source_and_compiled_callers_compile_it():
    b = (np.arange(3.0), np.ones(2))
    assert isinstance(_bundle_sum, Kernel)
    assert _bundle_sum(b, 2) == 2 * 3.0 + 2.0  # from Python: the Python source, nothing compiled
    assert _bundle_sum.signatures == []
    assert _calls_kernel(b) == 8.0  # from compiled code: compiled (without a CPython wrapper) ...
    _bundle_sum.get_call_template((typeof(b), types.int64), {})  # (... or loaded from numba's cache)
    assert len(_bundle_sum.signatures) == 1
    assert _bundle_sum.targetoptions["no_cpython_wrapper"] and _bundle_sum.targetoptions["forceinline"]


def test_the_step_functions_of_bundles_are_kernels_and_the_array_functions_callable():
    for f in (kernel.begin_step, kernel.finish_step, rows.record, woodbury.woodbury,
              contact_newton.solve_compressions, woodbury.apply_increment):
        assert isinstance(f, Kernel), f
    for f in (linalg.band_solve, linalg.small_solve, kernel.run_steps):
        assert not isinstance(f, Kernel), f


@kernel_deco
def _chain_inner(bundle, i):
    return bundle[0][i] * bundle[1][i % 2]


@kernel_deco
def _chain_outer(bundle):
    s = 0.0
    for i in range(bundle[0].size):
        s += _chain_inner(bundle, i)
    return s


@compiled
def _calls_chain(bundle):
    return _chain_outer(bundle) + 1.0


def test_kernels_are_kept_only_for_linking_and_the_loop_runs_their_code():
    b = (np.arange(5.0), np.array([2.0, -1.0]))
    expected = 0 * 2 - 1 * 1 + 2 * 2 - 3 * 1 + 4 * 2 + 1.0  # 9
    assert _calls_chain(b) == expected == _calls_chain.py_func(b)
    sig = (typeof(b),)
    _chain_outer.get_call_template(sig, {})
    lib = _chain_outer.overloads[sig].library
    assert jit.LINK_ONLY and isinstance(lib, jit.LinkOnlyLibrary)
    # no machine code of its own: the caller's library holds the kernel's code
    assert lib.get_pointer_to_function(_chain_outer.overloads[sig].fndesc.llvm_func_name) == 0


def test_a_compiled_function_is_optimised_by_one_module_pipeline(monkeypatch):
    from numba.core.codegen import JITCPUCodegen
    from numba.core.compiler import Flags, compile_extra
    from numba.core.registry import cpu_target

    built = []
    make = JITCPUCodegen._module_pass_manager

    def counted(self, **kwargs):
        built.append(kwargs.get("cost", "full"))
        return make(self, **kwargs)

    monkeypatch.setattr(JITCPUCodegen, "_module_pass_manager", counted)
    b = (np.arange(5.0), np.array([2.0, -1.0]))
    flags = Flags()
    flags.no_cfunc_wrapper = True
    cres = compile_extra(cpu_target.typing_context, cpu_target.target_context, _calls_chain.py_func,
                         (typeof(b),), None, flags, {}, pipeline_class=jit._CompiledCompiler)
    assert isinstance(cres.library, jit.OnceOptimisedLibrary)
    assert built == ["full"]  # numba's own library builds a "cheap" -O3 pipeline and runs it first
    assert cres.entry_point(b) == 9.0
    assert _calls_chain.targetoptions["no_cfunc_wrapper"]  # numba's C wrapper: never called, not generated
    # the CPython wrapper (it unboxes the arguments) is not optimised; the function itself is
    module = llvm.parse_assembly(cres.library.get_llvm_str())
    attrs = {f.name: " ".join(a.decode() for a in f.attributes).split() for f in module.functions
             if not f.is_declaration}
    wrappers = [n for n in attrs if n.startswith(jit.CPYTHON_WRAPPER_PREFIX)]
    assert len(wrappers) == 1 and "optnone" in attrs[wrappers[0]]
    assert cres.fndesc.llvm_func_name in attrs and "optnone" not in attrs[cres.fndesc.llvm_func_name]


def test_the_function_passes_build_one_pipeline_per_module_and_skip_declarations(monkeypatch):
    from numba.core.codegen import JITCPUCodegen

    built, ran = [], []
    make = JITCPUCodegen._function_pass_manager

    def counted(self, **kwargs):
        fpm, pb = make(self, **kwargs)
        built.append(1)
        run = fpm.run
        fpm.run = lambda func, pb: (ran.append(func.is_declaration), run(func, pb))[1]
        return fpm, pb

    monkeypatch.setattr(JITCPUCodegen, "_function_pass_manager", counted)
    module = llvm.parse_assembly("""
        declare double @ext(double)
        define double @f(double %x) { %y = call double @ext(double %x)  ret double %y }
        define double @g(double %x) { %y = fadd double %x, 1.0  ret double %y }""")
    from numba.core.registry import cpu_target

    lib = jit.LinkOnlyLibrary(cpu_target.target_context.codegen(), "probe")
    lib._optimize_functions(module)
    assert built == [1] and ran == [False, False]  # numba's: a pipeline per function, declarations too


class _Inner(NamedTuple):
    v: np.ndarray
    scale: float


class _Outer(NamedTuple):
    n: int
    a: np.ndarray
    flags: np.ndarray
    inner: _Inner


@compiled
def _inner_sum(inner):
    return inner.scale * inner.v.sum()


@kernel_deco
def _ref_leaf(outer, i):
    outer.a[i] += outer.inner.scale  # written through the array: seen by the caller
    return outer.a[i] * outer.inner.v[i % 2] + (1.0 if outer.flags[i] else 0.0)


@kernel_deco
def _ref_mid(outer, inner):
    s = 0.0
    for i in range(outer.n):
        s += _ref_leaf(outer, i)
    return s + _inner_sum(inner)  # a compiled function of the bundle: given the bundle's value


@compiled
def _ref_top(outer):
    ref = by_ref(outer)
    return _ref_mid(ref, ref.inner)


@kernel_deco(call=True)
def _ref_called(outer):
    return outer.a.sum()


@compiled
def _ref_calls(outer):
    return _ref_called(by_ref(outer))


def _ref_case():
    return _Outer(3, np.array([1.0, 2.0, 3.0]), np.array([True, False, True]), _Inner(np.array([2.0, -1.0]), 0.5))


def test_a_bundle_by_reference_reads_its_fields_and_writes_through_its_arrays():
    """``by_ref``: the kernels read the fields (scalars, arrays, a nested bundle) where they are
    used, and write into the arrays in place, as with the bundle's value; in Python it is the bundle."""
    b = _ref_case()
    assert by_ref(b) is b
    expected = _ref_top.py_func(b)  # the same source, interpreted (numpy arrays: the same writes)
    a_after = b.a.copy()
    assert expected == 1.5 * 2 + 1 + 2.5 * -1 + 3.5 * 2 + 1 + 0.5 * 1.0  # 10
    c = _ref_case()
    assert _ref_top(c) == expected
    np.testing.assert_array_equal(c.a, a_after)
    # the kernels are compiled for references, the compiled function for the bundle Python passes
    # (what the compiled caller asks for: compiled now, or loaded from numba's cache with its caller)
    refs = (jit.BundleRef(typeof(c)), jit.BundleRef(typeof(c.inner)))
    _ref_mid.get_call_template(refs, {})
    assert _ref_mid.signatures == [refs]
    assert _inner_sum.signatures == [(typeof(c.inner),)]


def test_a_called_kernel_takes_the_bundle_by_value_and_is_not_inlined():
    b = _ref_case()
    assert _ref_calls(b) == 6.0
    _ref_called.get_call_template((jit.BundleRef(typeof(b)),), {})  # what its compiled caller asks for
    assert _ref_called.signatures == [(typeof(b),)]  # (a reference would let the caller's bundle escape)
    assert not _ref_called.targetoptions["forceinline"]  # set, so not inherited from an inlined caller
    lib = _ref_called.overloads[_ref_called.signatures[0]].library
    if jit.LINK_ONLY:
        import llvmlite.binding as llvm

        assert isinstance(lib, jit.CalledLibrary)
        fn = llvm.parse_assembly(lib.get_llvm_str()).get_function(
            _ref_called.overloads[_ref_called.signatures[0]].fndesc.llvm_func_name)
        assert b"noinline" in list(fn.attributes)


def test_numbas_flag_comparison_is_replaced_by_one_that_gives_the_same_answers():
    """numba compares compile flags at every overload its typing resolves; the solver's comparison
    (``jit._config_eq``, about 10x faster) answers as numba's own does: set and unset options, an
    option set to its default, other types."""
    from numba.core.compiler import Flags

    from solver import jit

    def variants():
        yield Flags()
        f = Flags()
        f.nrt = True
        yield f
        f = Flags()
        f.nrt = False  # set, to its default
        yield f
        f = Flags()
        f.nrt, f.no_cpython_wrapper = True, True
        yield f
        f = Flags()
        f.error_model = "numpy"
        yield f

    flags = list(variants())
    assert Flags.__eq__ is jit._config_eq and Flags.__hash__ is jit._config_hash
    answers = set()
    for a in flags:
        assert hash(a) == jit.NUMBA_CONFIG_HASH(a)
        for b in flags:
            assert (a == b) == jit.NUMBA_CONFIG_EQ(a, b), (a, b)
            answers.add(a == b)
        assert jit._config_eq(a, 1) is NotImplemented
    assert answers == {True, False}  # the variants include equal and unequal pairs


def test_a_builtins_call_type_is_remembered_only_where_numbas_own_templates_type_it():
    """numba's typing resolves every call by trying the function's templates in turn; the solver
    remembers the answer (``jit._remembered_call_type``) for a builtin typed by numba's own
    templates, and gives numba's answer: array items read and written, arithmetic, ``bool``. A call
    an overload resolves (``max``) is compiled for the compile's flags, and is not remembered."""
    import operator

    from numba.core.registry import cpu_target

    ctx = cpu_target.typing_context
    ctx.refresh()
    a1, a2 = types.float64[::1], types.float64[:, ::1]
    i, ij = types.intp, types.UniTuple(types.intp, 2)
    cases = [(operator.getitem, (a1, i), True), (operator.getitem, (a2, ij), True),
             (operator.getitem, (a1, types.slice2_type), True), (operator.getitem, (a2, i), True),
             (operator.setitem, (a1, i, types.float64), True), (operator.setitem, (a2, ij, types.int64), True),
             (operator.mul, (types.float64, types.int64), True), (operator.add, (i, i), True),
             (operator.sub, (a1, a1), True), (bool, (types.int64,), True),
             (max, (types.float64, types.float64), False), (min, (i, i), False)]
    for fn, args, remembered in cases:
        fnty = ctx.resolve_value_type(fn)
        first, again = fnty.get_call_type(ctx, args, {}), fnty.get_call_type(ctx, args, {})
        numbas = jit.NUMBA_GET_CALL_TYPE(fnty, ctx, args, {})
        assert first == again == numbas and numbas is not None, (fn, args, first, numbas)
        memo = getattr(fnty, "_trackviz_call_types", {})
        assert any(k[2] == args for k in memo) is remembered, (fn, args)
    with pytest.raises(errors.TypingError):  # no template types it: an error, as numba's own gives
        ctx.resolve_value_type(operator.getitem).get_call_type(ctx, (types.float64, i), {})


RECURRENCE = """
import numpy as np
from solver.jit import compiled
import llvmlite.binding as llvm
for option in {options!r}:
    llvm.set_option("test", option)

@compiled
def recurrence(a, b):  # a loop of a run-time count that cannot be vectorised (a float recurrence)
    x = 0.0
    for i in range(a.size):
        x = x * a[i] + b[i]
    return x

recurrence(np.ones(3), np.ones(3))
print(recurrence.inspect_llvm(recurrence.signatures[0]))
"""


def test_llvm_does_not_unroll_loops_of_a_run_time_count(tmp_path):
    """``jit.LLVM_OPTIONS``: the loop unroller leaves a loop whose count is known only at run time
    as it is (x86's default unrolls it and adds a remainder loop, LLVM's ``.epil`` blocks)."""
    import os
    import subprocess
    import sys
    from pathlib import Path

    root = Path(__file__).resolve().parents[1]

    def llvm_ir(options: tuple[str, ...]) -> str:
        script = tmp_path / "recurrence.py"  # (numba caches a function of a file)
        script.write_text(RECURRENCE.format(options=options))
        env = dict(os.environ, PYTHONPATH=str(root), NUMBA_CACHE_DIR=str(tmp_path / f"cache{len(options)}"))
        p = subprocess.run([sys.executable, str(script)], capture_output=True, text=True, timeout=300, env=env)
        assert p.returncode == 0, p.stderr[-2000:]
        return p.stdout

    assert "-unroll-runtime=false" in jit.LLVM_OPTIONS
    assert ".epil" not in llvm_ir(())
    assert ".epil" in llvm_ir(("-unroll-runtime=true",))  # numba's default, set back: unrolled


def test_a_compile_collects_garbage_rarely_and_restores_the_thresholds():
    import gc

    from numba.core import event

    seen = []

    class Listener(event.Listener):
        def on_start(self, ev):
            seen.append(gc.get_threshold())

        def on_end(self, ev):
            pass

    def add_one(x):
        return x + 1.0

    def bad(x):
        return x.no_such_attribute

    before = gc.get_threshold()
    assert before != jit.COMPILE_GC_THRESHOLDS
    # (dispatchers of the module's kind without numba's disk cache: each compiles here, not loads)
    fresh = jit.Compiled(py_func=add_one, locals={}, targetoptions={"nopython": True})
    with event.install_listener("numba:compile", Listener()):
        assert fresh(1.0) == 2.0
    assert seen == [jit.COMPILE_GC_THRESHOLDS] and gc.get_threshold() == before
    failing = jit.Compiled(py_func=bad, locals={}, targetoptions={"nopython": True})
    with pytest.raises(errors.TypingError):
        failing(1.0)
    assert gc.get_threshold() == before
    with jit.collecting_rarely():  # nested, as a function's callees compile while it is typed
        with jit.collecting_rarely():
            assert gc.get_threshold() == jit.COMPILE_GC_THRESHOLDS
        assert gc.get_threshold() == jit.COMPILE_GC_THRESHOLDS
    assert gc.get_threshold() == before


def test_the_row_writer_hands_its_bundles_on_by_reference():
    """``rows.record`` (a called kernel: its bundles come by value) hands them on by reference, so that
    the kernels it shares with the loop (the rail's deflection under a wheel, the hat's compliance,
    the dot product over a segment) are compiled once, for references, as the loop calls them, not
    a second time for values (issue 30: each a few tenths of a second of the cold compile)."""
    from solver import koro_table2
    from solver.model.track_model import TrackModel
    from solver.run.stepper import Stepper
    from solver.step import channels, hat

    s = Stepper(TrackModel(koro_table2()))
    bundles = (typeof(s.track), typeof(s.ch), typeof(s.st))
    # what the loop asks for (its references), compiled here: a kernel is never cached on its own
    refs = tuple(jit.BundleRef(b) for b in bundles)
    rows.record.get_call_template((*refs, typeof(s._rows(2, True)), types.int64, types.int64), {})
    assert rows.record.signatures[0][:3] == bundles  # (a called kernel takes values)
    for f in (channels.rail_deflection, hat.series_compliance, woodbury.local_dot):
        assert f.signatures, f
        for sig in f.signatures:
            assert not any(isinstance(t, types.BaseNamedTuple) for t in sig), (f, sig)
            assert any(isinstance(t, jit.BundleRef) for t in sig), (f, sig)


@compiled
def _column_and_flat(v, c):
    a, b = column(v), flat(c)
    a[2, 0] += 1.0  # views: the caller's arrays change
    b[1] += 10.0
    return a.shape[0], a.shape[1], a.strides[0], a.strides[1], b.shape[0], b.strides[0], a.sum() + 2.0 * b.sum()


def test_column_and_flat_are_numpys_views_of_the_callers_data():
    """The loops' in-place views (``jit_views.column``, ``jit_views.flat``) against numpy's reshape, in Python
    and compiled."""
    for f in (_column_and_flat, _column_and_flat.py_func):
        v, c = np.arange(5.0), np.arange(6.0).reshape(3, 2)
        col, fl = v.reshape(5, 1), c.reshape(6)
        want = (*col.shape, *col.strides, *fl.shape, *fl.strides, col.sum() + 1.0 + 2.0 * (fl.sum() + 10.0))
        assert tuple(float(x) for x in f(v, c)) == tuple(float(x) for x in want)
        assert v[2] == 3.0 and c[0, 1] == 11.0
    with pytest.raises(errors.TypingError):
        _column_and_flat(np.arange(10.0)[::2], np.zeros((3, 2)))  # not C order: no view of that shape
