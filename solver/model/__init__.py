"""What the track is: the scenario's parameters and presets, the mesh and its elements, the components
and the vehicles, and the assembled model (:mod:`.track_model`).

``from solver.model import TrackModel`` (the names of the former ``solver/model.py``) still works: they are
forwarded from :mod:`.track_model` when first asked for (not at import, so that the layers import in any order).
"""

from __future__ import annotations

import importlib


def __getattr__(name: str) -> object:
    module = importlib.import_module(".track_model", __name__)
    try:
        return getattr(module, name)
    except AttributeError:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}") from None
