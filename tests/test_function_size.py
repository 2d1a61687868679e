"""The function size limits of the standards hold in solver/ and trackviz/ (scripts/check_function_size.py),
and the checker finds what breaks them."""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def _checker():
    spec = importlib.util.spec_from_file_location("check_function_size", ROOT / "scripts" / "check_function_size.py")
    mod = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = mod  # (its dataclasses look their module up)
    spec.loader.exec_module(mod)
    return mod


def test_no_function_over_the_limits_in_solver_and_trackviz(capsys) -> None:
    assert _checker().main([]) == 0, capsys.readouterr().out


def test_the_checker_finds_long_and_wide_functions_and_wide_kernels(tmp_path) -> None:
    body = "\n".join(f"    x{i} = {i}" for i in range(80))
    src = (f"def long():\n{body}\n\n"
           "def wide(a, b, c, d, e, f, g, h, i):\n    pass\n\n"
           "def ok(a, b, c, d, e, f, g, *, h):\n    pass\n\n"
           "class C:\n    def method(self, a, b, c, d, e, f, g, h):\n        pass\n\n"
           "    @staticmethod\n    def static(a, b, c, d, e, f, g, h, i):\n        pass\n\n"
           "@kernel(call=True)\ndef kern(a, b, c, d, e, f, g, h, i, j):\n    pass\n\n"
           "@numba.njit\ndef wide_kern(a, b, c, d, e, f, g, h, i, j, *k):\n    pass\n")
    f = tmp_path / "m.py"
    f.write_text(src)
    chk = _checker()
    found = {o.name: o for o in chk.offenders([f], tmp_path)}
    assert set(found) == {"long", "wide", "static", "wide_kern"}
    assert found["long"].lines == 81 and found["wide"].params == 9 and found["wide_kern"].params == 11
    assert found["wide_kern"].compiled and not found["wide"].compiled
    assert chk.main([str(f)]) == 1
