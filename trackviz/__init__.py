"""trackviz: record the solver's runs for the Rerun viewer.

One module per concern: :mod:`~trackviz.entities` (the entity tree, documented there),
:mod:`~trackviz.recorder` (columnar logging, the ``.rrd`` file's life), :mod:`~trackviz.blueprint`
(stored layouts), :mod:`~trackviz.runner` / :mod:`~trackviz.compare` (one run / several runs),
:mod:`~trackviz.scenarios` (presets, TOML files, overrides), :mod:`~trackviz.readback` (reading
files back), :mod:`~trackviz.cli` (the ``trackviz`` command).
"""

__version__ = "0.1.0"

from .blueprint import compare_blueprint, run_blueprint
from .compare import CompareRun, plan, record_compare
from .entities import Paths
from .recorder import RecordingFile, RunLogger
from .runner import record_run

__all__ = [
    "CompareRun",
    "Paths",
    "RecordingFile",
    "RunLogger",
    "__version__",
    "compare_blueprint",
    "plan",
    "record_compare",
    "record_run",
    "run_blueprint",
]
