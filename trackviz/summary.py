"""``trackviz info FILE``: what a recording holds, in a few lines with units (``--full`` prints everything).

Reads only the recording properties (:func:`trackviz.readback.properties`): how the file was made,
the scenario in the units people use (km/h, µs, mm, kN), and the result (status, peak, warnings);
a comparison or a study gets one line per run.
"""

from __future__ import annotations

import json
from pathlib import Path

from solver.units import to_kmh, to_kn, to_mm


def _json(v: object, default: object = None) -> object:
    if isinstance(v, str):
        try:
            return json.loads(v)
        except ValueError:
            return v
    return default if v is None else v


def _float(v: object) -> float:
    try:
        return float(_json(v))  # type: ignore[arg-type]
    except (TypeError, ValueError):
        return float("nan")


def scenario_line(props: dict[str, dict], base: str = "scenario") -> str:
    """``tim7-hat, 3 elements per span, Δt = 62.5 µs, 50 km/h, Hertz contact, 8687 steps``."""
    d, w, c = props.get(f"{base}/discretisation", {}), props.get(f"{base}/wheels", {}), props.get(f"{base}/contact", {})
    n = props.get(base, {}).get("n_steps", "?")
    return (f"{_json(d.get('element'), '?')}, {_json(d.get('elements_per_span'), '?')} elements per span, "
            f"Δt = {_float(d.get('dt')) * 1e6:.4g} µs, {to_kmh(_float(w.get('speed'))):.4g} km/h, "
            f"{_json(c.get('law'), '?')} contact, {n} steps")


def vehicle_excitation_lines(props: dict[str, dict], base: str = "scenario") -> list[str]:
    """``vehicle  car (Manchester benchmark) on wheels 0–3`` and ``excitation  roughness ISO 3095, seed 3;
    flat 1 mm (rounded) on wheel 0``, where the scenario has them."""
    d = _json(props.get(base, {}).get("json"), {}) or {}
    if not isinstance(d, dict):
        return []
    out = []
    for v in d.get("vehicles") or []:
        first = int(v.get("first_wheel", 0))
        n = {"car": 4, "bogie": 2, "half-car": 2}.get(v.get("kind"), 0)
        wheels = f" on wheels {first}–{first + n - 1}" if n > 1 else ""
        out.append(f"vehicle      {v.get('kind', '?')}{wheels}, body {_float(v.get('body_mass')) / 1e3:.3g} t")
    ex = d.get("excitation") or {}
    parts = []
    if ex.get("roughness"):
        r = ex["roughness"]
        parts.append(f"roughness {str(r.get('spectrum', '?')).upper().replace('ISO', 'ISO ')}, seed {r.get('seed')}"
                     + (f", {_float(r.get('level_offset_db')):+g} dB" if _float(r.get("level_offset_db")) else ""))
    if ex.get("corrugation"):
        c = ex["corrugation"]
        parts.append(f"corrugation {_float(c.get('amplitude')) * 1e6:.3g} µm, "
                     f"wavelength {to_mm(_float(c.get('wavelength'))):.3g} mm")
    for f in ex.get("flats") or []:
        parts.append(f"flat {to_mm(_float(f.get('depth'))):.3g} mm ({f.get('kind', '?')}) on wheel {f.get('wheel', 0)}")
    if parts:
        out.append("excitation   " + "; ".join(parts))
    return out


def result_line(r: dict) -> str:
    """``finished; peak contact force 110.98 kN at t = 0.0559 s, x = 6.391 m; solver 0.12 s``."""
    if not r:
        return "no result stored"
    text = str(r.get("status", "?"))
    f = _float(r.get("peak_force_N"))
    if f == f:
        text += (f"; peak contact force {to_kn(f):.2f} kN at t = {_float(r.get('peak_time_s')):.4f} s, "
                 f"x = {_float(r.get('peak_position_m')):.3f} m")
    el = _float(r.get("solver_elapsed_s"))
    if el == el:
        text += f"; solver {el:.2f} s"
    return text


def _runs(props: dict[str, dict]) -> list[str]:
    return [str(x) for x in (_json(props.get("trackviz", {}).get("runs"), []) or [])]


def summary_lines(path: Path, size: str, props: dict[str, dict], info: dict) -> list[str]:
    """The short summary of ``trackviz info``."""
    tv = props.get("trackviz", {})
    kind = tv.get("kind", "?")
    lines = [f"file         {path} ({size}), rerun-sdk {tv.get('rerun_sdk_version', '?')}",
             f"made by      {tv.get('command', '?')}  ({tv.get('created_utc', '?')})"]
    if kind in ("run", "panel"):
        lines.append(f"scenario     {props.get('scenario', {}).get('name', '?')} ({tv.get('track', 'continuous')} "
                     f"track): {scenario_line(props)}")
        lines += vehicle_excitation_lines(props)
        j = props.get("joint")
        if j:
            lines.append(f"joint        gap {_float(j.get('gap_mm')):.3g} mm, {j.get('location', '?')}, at x = "
                         f"{_float(j.get('centre_m')):.3f} m")
        lines.append(f"result       {result_line(props.get('result', {}))}")
        for w in _json(props.get("result", {}).get("warnings"), []) or []:
            lines.append(f"warning      {w}")
    elif kind == "study-map":
        m = props.get("map", {})
        n_v, n_g = len(str(m.get("speeds_kmh", "")).split(",")), len(str(m.get("gaps_mm", "")).split(","))
        lines.append(f"kind         study-map: {tv.get('cases', '?')} cases, speeds {m.get('speeds_kmh', '?')} km/h "
                     f"({n_v}) x gaps {m.get('gaps_mm', '?')} mm ({n_g})")
        lines.append(f"result       peak force on the lower rail {_float(m.get('vmin_kN')):.2f} to "
                     f"{_float(m.get('vmax_kN')):.2f} kN; {tv.get('failed', '?')} failed, {tv.get('warned', '?')} "
                     f"with a warning; static wheel load {_float(m.get('static_load_kN')):.2f} kN")
        lines.append(f"layout       {'stored' if info.get('blueprints') else 'none'}: {len(info.get('views', []))} "
                     "views (the heat map, the grid as a tensor and as a table)")
        return lines
    else:
        lines.append(f"kind         {kind}: {len(_runs(props))} runs (each under /runs/<label>)")
        lines.append(f"{'run':<22} {'status':<10} {'peak [kN]':>10} {'rms ΔP [kN]':>12}  scenario")
        for lab in _runs(props):
            r = props.get(f"runs/{lab}/result", {})
            rms = _float(r.get("rms_diff_N"))
            lines.append(f"{lab:<22} {r.get('status', '?')!s:<10} {to_kn(_float(r.get('peak_force_N'))):>10.2f} "
                         f"{(f'{to_kn(rms):.3f}' if rms == rms else '-'):>12}  {scenario_line(props, f'runs/{lab}')}")
    lines.append("units        forces kN, displacements mm (u down +, plotted as −u: down is drawn down), "
                 f"3D scene m with vertical × {_float(tv.get('exaggeration')):g}; "
                 "timelines sim_time [s], step, wheel_x_mm [mm]")
    lines.append(f"layout       {'stored' if info.get('blueprints') else 'none'}: {len(info.get('views', []))} views")
    return lines
