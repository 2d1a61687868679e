#!/usr/bin/env python3
"""The project's function size limits (the standards): no function over 80 lines or 8 parameters outside
the compiled kernels, and no compiled kernel over 10 parameters (pass typed bundles).

    python scripts/check_function_size.py [PATH ...]     (default: solver trackviz)

Lists every offender as ``path:line: name: ...`` and exits 1 if there is one that is not in
:data:`KNOWN`. A function is a compiled kernel if a decorator is one of :data:`COMPILED_DECORATORS`
(``@kernel``, ``@kernel(call=True)``, ``@compiled``, ``@numba.njit`` ...). Lines are counted from the
``def`` to the function's last line (its docstring included); parameters are all of them (positional,
keyword-only, ``*args``, ``**kwargs``) but a method's ``self``/``cls``.
"""

from __future__ import annotations

import ast
import sys
from dataclasses import dataclass
from pathlib import Path

MAX_LINES = 80
MAX_PARAMS = 8
MAX_KERNEL_PARAMS = 10
COMPILED_DECORATORS = frozenset({"kernel", "compiled", "njit", "jit", "generated_jit", "vectorize", "guvectorize",
                                 "stencil", "cfunc"})
#: offenders known and owned elsewhere, with the size they may not exceed (none: the compiled kernels' last
#: long signatures now take bundles, issue 30)
KNOWN: dict[tuple[str, str], int] = {}


@dataclass(frozen=True)
class Offender:
    path: str
    line: int
    name: str
    lines: int
    params: int
    compiled: bool

    @property
    def known(self) -> bool:
        limit = KNOWN.get((self.path, self.name))
        return limit is not None and self.params <= limit and self.compiled

    def __str__(self) -> str:
        kind = f"compiled kernel, at most {MAX_KERNEL_PARAMS} parameters" if self.compiled else \
            f"at most {MAX_LINES} lines and {MAX_PARAMS} parameters"
        note = " (known: issue 30's kernel bundles)" if self.known else ""
        return f"{self.path}:{self.line}: {self.name}: {self.lines} lines, {self.params} parameters ({kind}){note}"


def _decorator_name(d: ast.expr) -> str:
    if isinstance(d, ast.Call):
        d = d.func
    if isinstance(d, ast.Attribute):
        return d.attr
    return d.id if isinstance(d, ast.Name) else ""


def _n_params(fn: ast.FunctionDef | ast.AsyncFunctionDef, method: bool) -> int:
    a = fn.args
    names = [*a.posonlyargs, *a.args]
    n = len(names) + len(a.kwonlyargs) + (a.vararg is not None) + (a.kwarg is not None)
    static = any(_decorator_name(d) == "staticmethod" for d in fn.decorator_list)
    if method and not static and names and names[0].arg in ("self", "cls"):
        n -= 1
    return n


def offenders_in(path: Path, root: Path) -> list[Offender]:
    """The functions of one file over the limits."""
    tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
    rel = path.resolve().relative_to(root.resolve()).as_posix() if path.resolve().is_relative_to(root.resolve()) \
        else path.as_posix()
    out = []

    def visit(node: ast.AST, in_class: bool) -> None:
        for child in ast.iter_child_nodes(node):
            if isinstance(child, ast.FunctionDef | ast.AsyncFunctionDef):
                compiled = any(_decorator_name(d) in COMPILED_DECORATORS for d in child.decorator_list)
                lines = child.end_lineno - child.lineno + 1
                params = _n_params(child, in_class)
                over = params > MAX_KERNEL_PARAMS if compiled else (lines > MAX_LINES or params > MAX_PARAMS)
                if over:
                    out.append(Offender(rel, child.lineno, child.name, lines, params, compiled))
                visit(child, False)
            else:  # a class's body holds methods; an if/try block keeps what holds it
                visit(child, isinstance(child, ast.ClassDef) or in_class)

    visit(tree, False)
    return out


def offenders(paths: list[Path], root: Path) -> list[Offender]:
    """Every offender under ``paths`` (files or folders of ``.py`` files)."""
    files = sorted({f for p in paths for f in ([p] if p.is_file() else p.rglob("*.py"))})
    return [o for f in files if "__pycache__" not in f.parts for o in offenders_in(f, root)]


def main(argv: list[str] | None = None) -> int:
    root = Path(__file__).resolve().parent.parent
    args = argv if argv is not None else sys.argv[1:]
    paths = [Path(a) for a in args] or [root / "solver", root / "trackviz"]
    found = offenders(paths, root)
    for o in found:
        print(o)
    new = [o for o in found if not o.known]
    print(f"{len(found)} over the limits, {len(new)} of them not known" if found else "no function over the limits")
    return 1 if new else 0


if __name__ == "__main__":
    sys.exit(main())
