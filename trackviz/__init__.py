"""trackviz: record the solver's runs for the Rerun viewer.

One module per concern: :mod:`~trackviz.entities` (the entity tree, documented there),
:mod:`~trackviz.recorder` (columnar logging, the ``.rrd`` file's life), :mod:`~trackviz.blueprint`
(stored layouts), :mod:`~trackviz.runner` / :mod:`~trackviz.compare` (one run / several runs), :mod:`~trackviz.sweep`
(a grid of jointed cases in parallel: process pool or Dask) / :mod:`~trackviz.study` (its command),
:mod:`~trackviz.scenarios` (presets, TOML files, overrides), :mod:`~trackviz.readback` (reading
files back), :mod:`~trackviz.cli` (the ``trackviz`` command).
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING

__version__ = "0.1.0"

#: public names and their modules, imported on first use: ``import trackviz`` (and the console
#: command's start, where a Ctrl-C must still be handled) does not load rerun and numpy
_EXPORTS = {
    "compare_blueprint": ".blueprint",
    "run_blueprint": ".blueprint",
    "CompareRun": ".compare",
    "plan": ".compare",
    "record_compare": ".compare",
    "Paths": ".entities",
    "LogOptions": ".recorder",
    "Overlay": ".recorder",
    "RecordingFile": ".recorder",
    "RunLogger": ".recorder",
    "RunHooks": ".runner",
    "record_run": ".runner",
}

if TYPE_CHECKING:
    from .blueprint import compare_blueprint, run_blueprint
    from .compare import CompareRun, plan, record_compare
    from .entities import Paths
    from .recorder import LogOptions, Overlay, RecordingFile, RunLogger
    from .runner import RunHooks, record_run


def __getattr__(name: str) -> object:
    if name in _EXPORTS:
        return getattr(importlib.import_module(_EXPORTS[name], __name__), name)
    raise AttributeError(f"module 'trackviz' has no attribute {name!r}")


__all__ = [
    "CompareRun",
    "LogOptions",
    "Overlay",
    "Paths",
    "RecordingFile",
    "RunHooks",
    "RunLogger",
    "__version__",
    "compare_blueprint",
    "plan",
    "record_compare",
    "record_run",
    "run_blueprint",
]
