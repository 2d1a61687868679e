"""The cache guard (solver/jit_cache.py) hashes every solver module with compiled functions: an edit of
one that is missing would leave its inlined equations stale inside the cached step loop."""

from pathlib import Path

from solver import jit_cache


def test_every_module_with_compiled_functions_is_hashed():
    root = Path(jit_cache.__file__).resolve().parent
    marks = ("@njit", "@compiled", "@kernel")  # solver/jit.py's decorators, and numba's own
    compiled = {p.relative_to(root).as_posix() for p in root.rglob("*.py")
                if any(m in p.read_text() for m in marks)}
    # the marks still find the step loop
    assert {"step/kernel.py", "step/woodbury.py", "step/linalg.py", "step/contact.py"} <= compiled
    missing = compiled - set(jit_cache.SOURCES)
    # modules whose compiled functions the step loop does not call may stay out; none does today
    assert not missing, f"add to jit_cache.SOURCES: {sorted(missing)}"


def test_the_decorators_module_is_hashed():
    """solver/jit.py holds the compile options of every step function: an edit must recompile them."""
    assert "jit.py" in jit_cache.SOURCES
