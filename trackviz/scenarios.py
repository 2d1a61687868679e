"""Building the scenario of a command: a preset or a TOML file, then command-line overrides.

A TOML scenario file holds the tables of :meth:`solver.Scenario.to_dict` (``[track]``,
``[wheels]``, ``[discretisation]``, ``[run]``, …), each optional; ``preset = "koro-table2"`` at the
top starts from a preset instead of the dataclass defaults, ``name = "..."`` names it::

    preset = "koro-table2"
    name = "soft-pads"
    [track]
    pad_stiffness = 30e6
    [run]
    duration = 0.1       # giving duration clears the preset's end_position (and vice versa)

TOML has no null: write ``nan`` to unset a field (``x_grid = nan``).

Every problem becomes a :class:`ScenarioError` with a one-line message (the CLI prints it and
exits with code 2).
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass
from pathlib import Path

from solver import PRESETS, Discretisation, RunControl, Scenario, kmh

DEFAULT_PRESET = "koro-table2"


class ScenarioError(ValueError):
    """A scenario could not be built; the message is one line for the user."""


@dataclass(frozen=True)
class Overrides:
    """Command-line changes to a scenario (None: keep the scenario's value)."""

    speed_kmh: float | None = None
    element: str | None = None
    elements_per_span: int | None = None
    dt: float | None = None
    duration: float | None = None  #: simulated time [s]
    length: float | None = None  #: distance the first wheel travels [m]
    output_every: int | None = None
    gap_mm: float | None = None
    settings: tuple[str, ...] = ()  #: "part.field=value" (TOML value syntax)

    def name_parts(self) -> list[str]:
        """Short tags for the output file name, in a fixed order."""
        parts = []
        if self.element is not None:
            parts.append(self.element)
        if self.elements_per_span is not None:
            parts.append(f"e{self.elements_per_span}")
        if self.speed_kmh is not None:
            parts.append(f"v{self.speed_kmh:g}")
        if self.gap_mm is not None:
            parts.append(f"gap{self.gap_mm:g}")
        if self.dt is not None:
            parts.append(f"dt{self.dt:.3g}")
        if self.duration is not None:
            parts.append(f"t{self.duration:g}")
        if self.length is not None:
            parts.append(f"l{self.length:g}")
        if self.output_every is not None:
            parts.append(f"every{self.output_every}")
        if self.settings:
            parts.append("custom")
        return parts


def _merge(base: dict, extra: dict) -> dict:
    out = dict(base)
    for k, v in extra.items():
        if isinstance(v, dict) and isinstance(out.get(k), dict):
            out[k] = _merge(out[k], v)
        elif isinstance(v, float) and math.isnan(v):
            out[k] = None
        else:
            out[k] = v
    return out


def _from_dict(d: dict) -> Scenario:
    try:
        return Scenario.from_dict(d)
    except TypeError as err:  # unknown field in a table
        raise ScenarioError(f"scenario: {err}".replace("__init__() ", "")) from None
    except ValueError as err:
        raise ScenarioError(str(err).splitlines()[0]) from None


def preset(name: str) -> Scenario:
    if name not in PRESETS:
        raise ScenarioError(f"unknown preset {name!r}: choose one of {', '.join(sorted(PRESETS))} or a .toml file")
    return PRESETS[name]()


def load(source: str | None) -> Scenario:
    """A preset name, or a path to a ``.toml`` scenario file (None: the default preset)."""
    if source is None:
        return preset(DEFAULT_PRESET)
    if source in PRESETS:
        return preset(source)
    path = Path(source)
    if path.suffix.lower() != ".toml":
        return preset(source)
    try:
        d = tomllib.loads(path.read_text(encoding="utf-8"))
    except OSError as err:
        raise ScenarioError(f"cannot read scenario file {source}: {err.strerror}") from None
    except tomllib.TOMLDecodeError as err:
        raise ScenarioError(f"{source}: invalid TOML: {err}") from None
    known = set(Scenario().to_dict())
    unknown = sorted(set(d) - known - {"preset"})
    if unknown:
        allowed = ", ".join(["preset", *sorted(known)])
        raise ScenarioError(f"{source}: unknown key(s) {', '.join(unknown)} (allowed: {allowed})")
    base_name = d.pop("preset", None)
    base = preset(base_name).to_dict() if base_name is not None else Scenario().to_dict()
    if "name" not in d:
        d["name"] = path.stem
    run = d.get("run", {})
    if isinstance(run, dict) and ("duration" in run) != ("end_position" in run):
        run.setdefault("end_position" if "duration" in run else "duration", float("nan"))
    return _from_dict(_merge(base, d))


def _parse_setting(s: str) -> tuple[list[str], object]:
    key, sep, value = s.partition("=")
    keys = key.strip().split(".")
    if not sep or len(keys) != 2 or not all(keys):
        raise ScenarioError(f"--set {s!r}: expected part.field=value, e.g. track.pad_stiffness=80e6")
    try:
        v = tomllib.loads(f"v = {value.strip()}")["v"]
    except tomllib.TOMLDecodeError:
        v = value.strip()  # a bare word: a string
    return keys, v


def apply(sc: Scenario, ov: Overrides) -> Scenario:
    """``sc`` with the overrides applied (validated by the solver's constructors)."""
    if ov.gap_mm is not None and "joint" not in sc.to_dict():
        raise ScenarioError("--gap: the jointed track is not wired into trackviz yet (continuous rail only)")
    if ov.duration is not None and ov.length is not None:
        raise ScenarioError("give at most one of --duration and --length")
    d = sc.to_dict()
    try:
        if ov.element is not None or ov.elements_per_span is not None or ov.dt is not None:
            old = sc.discretisation
            d["discretisation"] = Discretisation(
                element=old.element if ov.element is None else ov.element,
                elements_per_span=old.elements_per_span if ov.elements_per_span is None else ov.elements_per_span,
                dt=old.dt if ov.dt is None else ov.dt,
            ).__dict__.copy()
        if ov.speed_kmh is not None:
            d["wheels"]["speed"] = kmh(ov.speed_kmh)
        run = dict(d["run"])
        if ov.duration is not None:
            run.update(duration=ov.duration, end_position=None)
        if ov.length is not None:
            run.update(duration=None, end_position=sc.wheels.positions[0] + ov.length)
        if ov.output_every is not None:
            run["output_every"] = ov.output_every
        d["run"] = RunControl(**run).__dict__.copy()
        if ov.gap_mm is not None:
            d["joint"]["gap"] = ov.gap_mm * 1e-3
    except ValueError as err:
        raise ScenarioError(str(err).splitlines()[0]) from None
    for s in ov.settings:
        (part, field), v = _parse_setting(s)
        if part not in d or not isinstance(d[part], dict):
            raise ScenarioError(f"--set {s!r}: unknown part {part!r} (one of {', '.join(k for k in d if k != 'name')})")
        if field not in d[part]:
            raise ScenarioError(f"--set {s!r}: {part} has no field {field!r}")
        d[part][field] = v
    return _from_dict(d)


def output_name(sc: Scenario, ov: Overrides) -> str:
    """File stem from the scenario name and the overrides, e.g. ``koro-table2_tim7_e8_v100``."""
    stem = "_".join([sc.name, *ov.name_parts()])
    return "".join(c if c.isalnum() or c in "-_." else "-" for c in stem)
