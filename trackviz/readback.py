"""Reading a trackviz ``.rrd`` back (``rerun.chunk.RrdReader``, pyarrow only).

Used by ``trackviz info`` and by the tests: recording properties, logged components along a
timeline, and scalar series as numpy arrays.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.compute as pc
from rerun.chunk import RrdReader

PROPERTIES = "/__properties"


def _stream(path: str | Path):
    r = RrdReader(str(path))
    try:
        return r.store().stream()  # uses the footer's manifest
    except RuntimeError:  # no footer (a stream that was never closed)
        return r.stream()


def has_footer(path: str | Path) -> bool:
    try:
        RrdReader(str(path)).store()
    except RuntimeError:
        return False
    return True


def read_component(path: str | Path, entity: str, component: str, index: str | None = "step"):
    """``(index values, pyarrow array of the component)`` sorted by ``index``; static rows if index is None."""
    chunks = _stream(path).filter(content=entity, components=component).to_chunks()
    idx, vals = [], []
    for c in chunks:
        if c.entity_path != entity or c.is_static != (index is None):
            continue
        rb = c.to_record_batch()
        if component not in rb.schema.names:
            continue
        vals.append(rb.column(component))
        idx.append(pa.array(np.arange(rb.num_rows)) if index is None else rb.column(index))
    if not vals:
        return np.array([]), pa.array([])
    idx_a, vals_a = pa.concat_arrays(idx), pa.concat_arrays(vals)
    order = pc.sort_indices(idx_a)
    return idx_a.take(order).to_numpy(zero_copy_only=False), vals_a.take(order)


def read_scalars(path: str | Path, entity: str, index: str = "step") -> tuple[np.ndarray, np.ndarray]:
    """``(index (n,), values (n, n_series))`` of a Scalars entity."""
    idx, vals = read_component(path, entity, "Scalars:scalars", index)
    if len(idx) == 0:
        return idx, np.zeros((0, 0))
    return idx, np.stack([np.asarray(v.values) for v in vals])


def entity_paths(path: str | Path) -> list[str]:
    return sorted({c.entity_path for c in _stream(path).to_chunks()})


def properties(path: str | Path) -> dict[str, dict[str, object]]:
    """Recording properties: ``{"trackviz": {...}, "scenario/track": {...}, ...}`` (JSON strings kept)."""
    out: dict[str, dict[str, object]] = {}
    for c in _stream(path).filter(content=f"{PROPERTIES}/**").to_chunks():
        if not c.is_static:
            continue
        rb = c.to_record_batch()
        name = c.entity_path.removeprefix(PROPERTIES).lstrip("/").replace("\\/", "/") or "recording"
        d = out.setdefault(name, {})
        for col in rb.schema.names:
            if col.startswith("rerun.controls"):
                continue
            v = rb.column(col).to_pylist()[-1]
            key = col.split(":", 1)[-1] if name == "recording" else col
            d[key] = v[0] if isinstance(v, list) and len(v) == 1 else v
    return out


def scenario_dict(path: str | Path, base: str = "scenario") -> dict:
    """The scenario a run was made from (``Scenario.from_dict`` accepts it)."""
    return json.loads(properties(path)[base]["json"])


def blueprint_view_names(path: str | Path) -> list[str]:
    """Display names of the views in the stored blueprint(s)."""
    r = RrdReader(str(path))
    names: list[str] = []
    for bp in r.blueprints():
        for c in r.stream(store=bp).to_chunks():
            rb = c.to_record_batch()
            if "ViewBlueprint:display_name" in rb.schema.names:
                names += [v[0] for v in rb.column("ViewBlueprint:display_name").to_pylist() if v]
    return sorted(names)


def _view_name(chunk, batch, names: dict[str, str]) -> None:
    """names[view entity] = the view's latest display name, if this blueprint chunk holds one."""
    if "ViewBlueprint:display_name" in batch.schema.names:
        v = [x for x in batch.column("ViewBlueprint:display_name").to_pylist() if x]
        if v:
            names[chunk.entity_path] = v[-1][0]


def blueprint_view_contents(path: str | Path) -> dict[str, list[str]]:
    """Each view's display name and its contents' query expressions (``/series/contact_force``, ``/runs/**``)."""
    r = RrdReader(str(path))
    names: dict[str, str] = {}
    queries: dict[str, list[str]] = {}
    for bp in r.blueprints():
        for c in r.stream(store=bp).to_chunks():
            rb = c.to_record_batch()
            _view_name(c, rb, names)
            if "ViewContents:query" in rb.schema.names:
                v = [x for x in rb.column("ViewContents:query").to_pylist() if x]
                if v:
                    queries[c.entity_path.removesuffix("/ViewContents")] = list(v[-1])
    return {name: queries.get(view, []) for view, name in names.items()}


def blueprint_view_property(path: str | Path, column: str) -> dict[str, object]:
    """Each view's display name: the last value of one of its blueprint properties (``column``, e.g.
    ``EyeControls3D:tracking_entity``), for the views that set it."""
    r = RrdReader(str(path))
    names: dict[str, str] = {}
    values: dict[str, object] = {}
    for bp in r.blueprints():
        for c in r.stream(store=bp).to_chunks():
            rb = c.to_record_batch()
            _view_name(c, rb, names)
            if column in rb.schema.names:
                v = [x for x in rb.column(column).to_pylist() if x]
                if v:
                    values[c.entity_path.rsplit("/", 1)[0]] = v[-1][0]
    return {names[view]: v for view, v in values.items() if view in names}


def blueprint_legends(path: str | Path) -> dict[str, tuple[bool, int | None]]:
    """Each plot view's display name: (legend visible, legend corner as ``rrb.Corner2D``'s value or None)."""
    r = RrdReader(str(path))
    names: dict[str, str] = {}
    legend: dict[str, dict[str, object]] = {}
    for bp in r.blueprints():
        for c in r.stream(store=bp).to_chunks():
            rb = c.to_record_batch()
            _view_name(c, rb, names)
            for col in ("PlotLegend:visible", "PlotLegend:corner"):
                if col in rb.schema.names:
                    v = [x for x in rb.column(col).to_pylist() if x]
                    if v:
                        legend.setdefault(c.entity_path.removesuffix("/PlotLegend"), {})[col] = v[-1][0]
    return {names[view]: (bool(d.get("PlotLegend:visible", True)), d.get("PlotLegend:corner"))
            for view, d in legend.items() if view in names}


def path_order_key(entity: str) -> tuple[str, ...]:
    """The order rerun 0.41 draws a time-series view's series in: the entity tree's, part by part (a later
    path is drawn over an earlier one, whatever the view's contents order; checked in the web viewer)."""
    return tuple(entity.strip("/").split("/"))


def recording_info(path: str | Path) -> dict[str, object]:
    r = RrdReader(str(path))
    recs = r.recordings()
    return {
        "application_id": recs[0].application_id if recs else None,
        "recording_id": recs[0].recording_id if recs else None,
        "blueprints": len(r.blueprints()),
        "views": blueprint_view_names(path),
        "footer": has_footer(path),
    }
