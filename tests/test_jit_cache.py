"""The cache guard (solver/jit_cache.py) hashes every solver module with compiled functions: an edit of
one that is missing would leave its inlined equations stale inside the cached step loop."""

from pathlib import Path

from solver import jit_cache


def test_every_module_with_compiled_functions_is_hashed():
    root = Path(jit_cache.__file__).resolve().parent
    compiled = {p.relative_to(root).as_posix() for p in root.rglob("*.py") if "@njit" in p.read_text()}
    missing = compiled - set(jit_cache.SOURCES)
    # modules whose compiled functions the step loop does not call may stay out; none does today
    assert not missing, f"add to jit_cache.SOURCES: {sorted(missing)}"
