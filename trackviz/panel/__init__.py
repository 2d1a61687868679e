"""``trackviz serve``: a viser control panel that re-runs the solver and streams each run to Rerun.

One idea per module:

* :mod:`~trackviz.panel.params` — :class:`PanelParams` (a snapshot of the controls) → scenario, name;
* :mod:`~trackviz.panel.worker` — one background run at a time (newest wins) and the debouncer;
* :mod:`~trackviz.panel.run` — one run as a new Rerun recording (:class:`RunRecord`);
* :mod:`~trackviz.panel.layout` — the viewer blueprint of a panel run (kept runs on the force plot);
* :mod:`~trackviz.panel.chart` — the contact-force chart (viser's uPlot);
* :mod:`~trackviz.panel.receptance_view` — the receptance chart of the current track (its own thread);
* :mod:`~trackviz.panel.app` — the GUI (:class:`Panel`) and :func:`serve`.
"""

from .app import Panel, Waits, serve
from .params import PanelParams, build_scenario
from .run import RunRecord

__all__ = ["Panel", "PanelParams", "RunRecord", "Waits", "build_scenario", "serve"]
