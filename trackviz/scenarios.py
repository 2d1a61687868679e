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

A ``[joint]`` table (or ``preset = "koro-joint"``) makes it a jointed track
(:class:`solver.joint.JointScenario`, SI units as everywhere in the file)::

    preset = "koro-joint"          # the Table 2 track with a suspended joint in the middle (paper §4)
    [joint]
    gap = 0.010                    # [m]
    location = "supported"         # or "suspended"
    height_mismatch = 0.001        # lower rail 1 mm higher (a step up)
    edge_table = "kappa.csv"       # κ/α table: CSV s_mm,kappa,alpha or TOML (relative to this file)
    [joint.bar]
    length = 0.6
    [joint.bolts]
    stiffness = 5e8

``--gap MM`` on a continuous scenario puts the default joint (:class:`solver.joint.RailJoint`) at
the track's middle; ``--joint-location``, ``--step-mm``, ``--dip-mm``/``--dip-length-mm`` and
``--edge-table`` change a jointed scenario's joint; ``--set joint.gap=0.01`` /
``--set joint.bar.length=0.6`` set any joint field.

Vehicles and excitations (docs/model.md §15–16): ``--vehicle bogie|half-car|car`` puts the
Manchester benchmark vehicle on the wheels (the track grows to hold it), ``--roughness SEED`` adds
ISO 3095 limit roughness, ``--flat MM`` a rounded (``--flat-kind new``) flat on the first wheel,
``--corrugation MM`` (``--corrugation-um UM``) corrugation. In TOML::

    [[vehicles]]
    kind = "half-car"            # wheels.positions must match (0, wheelbase), wheels.load = 0
    [excitation.roughness]
    seed = 3
    [[excitation.flats]]
    depth = 0.001
    kind = "rounded"
    [excitation.corrugation]
    wavelength = 0.05
    amplitude = 10e-6

Every problem becomes a :class:`ScenarioError` with a one-line message (the CLI prints it and
exits with code 2).
"""

from __future__ import annotations

import dataclasses
import math
import tomllib
from dataclasses import dataclass
from pathlib import Path

from solver import PRESETS, Contact, Discretisation, RailSection, RunControl, Scenario, Track, Wheels, kmh
from solver.joint import JointScenario, RailJoint
from solver.limits import MAX_GAP_MM
from solver.model.excitation import Excitation
from solver.model.presets import on_vehicle
from solver.model.scenario import ScenarioLike
from solver.model.vehicle import Vehicle
from solver.units import mm, um
from solver.validation import check_name, few

from .joint import edge_table, joint_from_dict

DEFAULT_PRESET = "koro-table2"


class ScenarioError(ValueError):
    """A scenario could not be built; the message is one line for the user."""


#: RailJoint field -> (command-line option, Overrides attribute)
JOINT_FLAGS = {
    "gap": ("--gap", "gap_mm"),
    "location": ("--joint-location", "joint_location"),
    "height_mismatch": ("--step-mm", "step_mm"),
    "dip_depth": ("--dip-mm", "dip_mm"),
    "dip_length": ("--dip-length-mm", "dip_length_mm"),
    "edge_table": ("--edge-table", "edge_table"),
}
IN_MM = {"gap", "height_mismatch", "dip_depth", "dip_length"}  #: options given in mm (fields in m)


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
    joint_location: str | None = None  #: "suspended" or "supported"
    step_mm: float | None = None  #: height mismatch of the lower rail end [mm] (> 0: step up)
    dip_mm: float | None = None  #: dipped joint: depth [mm]
    dip_length_mm: float | None = None  #: dipped joint: length [mm]
    edge_table: str | None = None  #: κ/α table file (CSV or TOML)
    vehicle: str | None = None  #: "bogie", "half-car" or "car" (solver.model.vehicle, Manchester benchmark values)
    roughness_seed: int | None = None  #: ISO 3095 limit roughness with this seed
    flat_mm: float | None = None  #: wheel flat depth on wheel 0 [mm]
    flat_kind: str | None = None  #: "new" or "rounded"
    corrugation_mm: float | None = None  #: corrugation wavelength [mm]
    corrugation_um: float | None = None  #: corrugation amplitude [µm] (default 10)
    settings: tuple[str, ...] = ()  #: "part.field=value" (TOML value syntax)
    contact: Contact | None = None  #: another contact law (the panel's Hertz/linear choice)
    name: str | None = None  #: the scenario's name (default: the preset's or the file's)

    def joint_changes(self) -> dict[str, tuple[str, object]]:
        """The joint overrides given: RailJoint field -> (option name, value in the option's unit)."""
        given = {field: (flag, getattr(self, attr)) for field, (flag, attr) in JOINT_FLAGS.items()}
        return {field: fv for field, fv in given.items() if fv[1] is not None}

    @property
    def joint_options(self) -> dict[str, object]:
        """The joint overrides given (other than the gap), by option name."""
        return {flag: v for field, (flag, v) in self.joint_changes().items() if field != "gap"}

    def name_parts(self) -> list[str]:
        """Short tags for the output file name, in a fixed order."""
        flat = "" if self.flat_kind is None else self.flat_kind
        tags: list[tuple[object, str]] = [
            (self.element, "{}"), (self.elements_per_span, "e{}"), (self.speed_kmh, "v{:g}"),
            (self.gap_mm, "gap{:g}"), (self.joint_location, "{}"), (self.step_mm, "step{:g}"),
            (self.dip_mm, "dip{:g}"), (self.dip_length_mm, "diplen{:g}"),
            (None if self.edge_table is None else Path(self.edge_table).stem, "edge-{}"),
            (self.vehicle, "{}"), (self.roughness_seed, "rough{}"), (self.flat_mm, "flat{:g}" + flat),
            (self.corrugation_mm, "corr{:g}"), (self.dt, "dt{:.3g}"), (self.duration, "t{:g}"),
            (self.length, "l{:g}"), (self.output_every, "every{}"),
        ]
        parts = [fmt.format(value) for value, fmt in tags if value is not None]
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


def preset(name: str, speed_kmh: float | None = None) -> ScenarioLike:
    """A preset, built for ``speed_kmh`` if given and > 0 (a preset sizes its track for its speed;
    a standing wheel keeps the preset's track and gets its speed from the overrides)."""
    if name not in PRESETS:
        raise ScenarioError(f"unknown preset {name!r}: choose one of {', '.join(sorted(PRESETS))} "
                            "or a .toml file")
    if speed_kmh is None or speed_kmh <= 0:
        return PRESETS[name]()
    try:
        return PRESETS[name](speed_kmh=speed_kmh)
    except ValueError as err:
        raise ScenarioError(str(err).splitlines()[0]) from None


def _joint(base: Scenario, joint: RailJoint) -> JointScenario:
    try:
        return JointScenario(base=base, joint=joint)
    except ValueError as err:
        raise ScenarioError(str(err).splitlines()[0]) from None


MAX_SCENARIO_BYTES = 1_000_000  #: a scenario file is a few kB; a larger one is a mistake (or /dev/zero)


def read_text_limited(path: Path, source: str) -> str:
    """The UTF-8 text of a scenario file (a byte-order mark is allowed): a regular file of at most
    :data:`MAX_SCENARIO_BYTES`, read without ever taking more (a device or a pipe fails at once)."""
    import stat

    st = path.stat()  # follows a symlink: /dev/zero behind a link is still a device
    if not stat.S_ISREG(st.st_mode):
        raise ScenarioError(f"{source}: not a regular file (a TOML scenario is a text file)")
    with open(path, "rb") as fh:
        data = fh.read(MAX_SCENARIO_BYTES + 1)
    if len(data) > MAX_SCENARIO_BYTES:
        raise ScenarioError(f"{source}: larger than {MAX_SCENARIO_BYTES / 1e6:g} MB; a scenario file is a few kB")
    return data.decode("utf-8-sig")


def check_stem(name: str, prog: str) -> str:
    """``--name``: a plain file stem (no folder, not hidden, no control characters)."""
    if not name or any(c in name for c in "/\\") or name.startswith("."):
        raise ScenarioError(f"{prog}: --name must be a plain file stem, got {name!r}")
    try:
        check_name("--name", name)
    except ValueError as err:
        raise ScenarioError(f"{prog}: {err}") from None
    return name


def load(source: str | None, speed_kmh: float | None = None) -> ScenarioLike:
    """A preset name, or a path to a ``.toml`` scenario file (None: the default preset).

    A preset is built for ``speed_kmh`` when given (its track long enough for that speed); a
    jointed preset or a ``[joint]`` table gives a :class:`~solver.joint.JointScenario`."""
    if source is None:
        return preset(DEFAULT_PRESET, speed_kmh)
    if source in PRESETS:
        return preset(source, speed_kmh)
    path = Path(source)
    if path.suffix.lower() != ".toml":
        return preset(source, speed_kmh)
    try:
        d = tomllib.loads(read_text_limited(path, source))
    except OSError as err:
        raise ScenarioError(f"cannot read scenario file {source}: {err.strerror}") from None
    except UnicodeDecodeError:
        raise ScenarioError(f"{source}: not a UTF-8 text file (a TOML scenario must be UTF-8)") from None
    except tomllib.TOMLDecodeError as err:
        raise ScenarioError(f"{source}: invalid TOML: {err}") from None
    known = set(Scenario().to_dict())
    unknown = sorted(set(d) - known - {"preset", "joint"})
    if unknown:
        allowed = ", ".join(["joint", "preset", *sorted(known)])
        raise ScenarioError(f"{source}: unknown key(s) {few(unknown)} (allowed: {allowed})")
    base_name = d.pop("preset", None)
    joint_table = d.pop("joint", None)
    start = preset(base_name, speed_kmh) if base_name is not None else Scenario()
    base_joint, base = start.joint, start.base.to_dict()
    if "name" not in d:
        d["name"] = path.stem
    run = d.get("run", {})
    if isinstance(run, dict) and ("duration" in run) != ("end_position" in run):
        run.setdefault("end_position" if "duration" in run else "duration", float("nan"))
    sc = _from_dict(_merge(base, d))
    if joint_table is None and base_joint is None:
        return sc
    if joint_table is not None and not isinstance(joint_table, dict):
        raise ScenarioError(f"{source}: joint must be a table ([joint])")
    try:
        joint = joint_from_dict({k: (None if isinstance(v, float) and math.isnan(v) else v)
                                 for k, v in (joint_table or {}).items()}, base_joint, root=path.parent)
    except (TypeError, ValueError) as err:
        raise ScenarioError(f"{source}: {str(err).splitlines()[0]}".replace("__init__() ", "")) from None
    return _joint(sc, joint)


def _parse_setting(s: str, max_keys: int = 2) -> tuple[list[str], object]:
    key, sep, value = s.partition("=")
    keys = key.strip().split(".")
    if not sep or not 2 <= len(keys) <= max_keys or not all(keys):
        raise ScenarioError(f"--set {s!r}: expected part.field=value, e.g. track.pad_stiffness=80e6")
    try:
        v = tomllib.loads(f"v = {value.strip()}")["v"]
    except tomllib.TOMLDecodeError:
        v = value.strip()  # a bare word: a string
    return keys, v


def build(source: str | None, ov: Overrides) -> ScenarioLike:
    """The one route from any input to a scenario: the CLI's commands and the panel call it.

    ``source`` (a preset's name or a TOML file, :func:`load`) is built for ``ov.speed_kmh`` (a preset
    sizes its track for its speed), then ``ov`` is applied (:func:`apply`)."""
    return apply(load(source, ov.speed_kmh), ov)


def apply(sc: ScenarioLike, ov: Overrides) -> ScenarioLike:
    """``sc`` with the overrides applied (validated by the solver's constructors).

    ``--gap`` turns a continuous scenario into a jointed one (the default joint, at the middle);
    the other joint options need a jointed scenario."""
    joint_settings = tuple(s for s in ov.settings if s.strip().startswith("joint."))
    base_ov = dataclasses.replace(ov, settings=tuple(s for s in ov.settings if s not in joint_settings))
    base, joint = _apply(sc.base, base_ov), sc.joint
    if joint is None:
        if ov.gap_mm is None:
            if ov.joint_options or joint_settings:
                opt = next(iter(ov.joint_options), None) or f"--set {joint_settings[0]}"
                raise ScenarioError(f"{opt} needs a jointed track: give --gap MM or the koro-joint preset")
            return base
        joint = RailJoint()
    return _joint(base, _apply_joint(joint, ov, joint_settings))


def _apply_joint(joint: RailJoint, ov: Overrides, settings: tuple[str, ...]) -> RailJoint:
    if ov.gap_mm is not None and not 0.0 <= ov.gap_mm <= MAX_GAP_MM:  # RailJoint would say it in metres
        raise ScenarioError(f"--gap {ov.gap_mm:g}: the gap is out of range: allowed 0 to {MAX_GAP_MM:g} mm")
    given = ov.joint_changes()
    optional = {f.name for f in dataclasses.fields(RailJoint) if f.default is None}  # nan -> None (the default)
    try:
        changes: dict[str, object] = {field: mm(v) if field in IN_MM else v for field, (_, v) in given.items()}
        if "edge_table" in changes:
            changes["edge_table"] = edge_table(changes["edge_table"])
        d: dict[str, object] = {}
        for s in settings:
            keys, v = _parse_setting(s, max_keys=3)
            if len(keys) == 3 and keys[1] not in ("bar", "bolts"):
                raise ScenarioError(f"--set {s!r}: only joint.bar.FIELD and joint.bolts.FIELD have three parts")
            if len(keys) == 3:
                d.setdefault(keys[1], {})[keys[2]] = v  # type: ignore[index]
            else:
                if keys[1] in changes:
                    raise ScenarioError(f"--set {s!r} and {given[keys[1]][0]} both set joint.{keys[1]}: give one")
                d[keys[1]] = None if keys[1] in optional and isinstance(v, float) and math.isnan(v) else v
        d.update(changes)  # one RailJoint: every field is checked against the others' new values
        return joint_from_dict(d, joint) if d else joint
    except (TypeError, ValueError) as err:
        if isinstance(err, ScenarioError):
            raise
        raise ScenarioError(str(err).splitlines()[0].replace("__init__() ", "")) from None


def _apply(sc: Scenario, ov: Overrides) -> Scenario:
    """The overrides on the scenario's parts, each part rebuilt once by its own constructor, then
    one :class:`Scenario` (which checks the parts together)."""
    if ov.duration is not None and ov.length is not None:
        raise ScenarioError("give at most one of --duration and --length")
    try:
        parts = _parts(sc, ov)
    except ValueError as err:
        raise ScenarioError(str(err).splitlines()[0]) from None
    _apply_settings(parts, ov.settings)
    if ov.length is not None:  # from the first wheel's start, after any --set wheels.positions
        parts["run"] = _part("run", RunControl, parts["run"], {
            "duration": None, "end_position": parts["wheels"].positions[0] + ov.length})
    parts["excitation"] = _part("excitation", Excitation, parts["excitation"], _excitation_changes(ov))
    try:
        sc = sc.replace(**parts)
    except ValueError as err:
        raise ScenarioError(str(err).splitlines()[0]) from None
    if ov.vehicle is None:
        return sc
    try:
        return on_vehicle(sc, Vehicle(kind=ov.vehicle))
    except ValueError as err:
        raise ScenarioError(f"--vehicle {ov.vehicle}: {str(err).splitlines()[0]}") from None


#: the scenario's parts that ``--set part.field=value`` reaches, by name
PARTS = {"rail": RailSection, "track": Track, "wheels": Wheels, "contact": Contact, "discretisation": Discretisation,
         "run": RunControl, "excitation": Excitation}


def _parts(sc: Scenario, ov: Overrides) -> dict:
    """The parts the named overrides change (the others as they are), and the name."""
    parts: dict[str, object] = {name: getattr(sc, name) for name in PARTS}
    disc = {k: v for k, v in (("element", ov.element), ("elements_per_span", ov.elements_per_span), ("dt", ov.dt))
            if v is not None}
    parts["discretisation"] = dataclasses.replace(sc.discretisation, **disc)
    if ov.speed_kmh is not None and kmh(ov.speed_kmh) != sc.wheels.speed:  # a preset is built at its speed already
        parts["wheels"] = dataclasses.replace(sc.wheels, speed=kmh(ov.speed_kmh))
    run: dict[str, object] = {}
    if ov.duration is not None:
        run.update(duration=ov.duration, end_position=None)
    if ov.output_every is not None:
        run["output_every"] = ov.output_every
    parts["run"] = dataclasses.replace(sc.run, **run)
    if ov.contact is not None:
        parts["contact"] = ov.contact
    if ov.name is not None:
        parts["name"] = ov.name
    return parts


def _tuples(v: object) -> object:
    """TOML arrays as the tuples the parts hold."""
    return tuple(_tuples(x) for x in v) if isinstance(v, list | tuple) else v


def _part(name: str, kind: type, part: object, changes: dict) -> object:
    """``part`` with ``changes``, checked by its constructor (a ``ScenarioError`` names the field)."""
    if not changes:
        return part
    try:
        return dataclasses.replace(part, **{k: _tuples(v) for k, v in changes.items()})
    except TypeError as err:
        raise ScenarioError(f"{name}: {err}".replace("__init__() ", "")) from None
    except ValueError as err:
        raise ScenarioError(str(err).splitlines()[0]) from None


def _apply_settings(parts: dict, settings: tuple[str, ...]) -> None:
    """``--set part.field=value``: each part's settings together, into its constructor once."""
    changes: dict[str, dict[str, object]] = {}
    for s in settings:
        (part, field), v = _parse_setting(s)
        if part not in PARTS:
            raise ScenarioError(f"--set {s!r}: unknown part {part!r} (one of {', '.join([*PARTS, 'vehicles'])})")
        if field not in {f.name for f in dataclasses.fields(PARTS[part])}:
            raise ScenarioError(f"--set {s!r}: {part} has no field {field!r}")
        changes.setdefault(part, {})[field] = v
    for part, c in changes.items():
        parts[part] = _part(part, PARTS[part], parts[part], c)


#: default position of a --flat: it first reaches the rail after the wheel has rolled this far [m]
FLAT_POSITION = 1.0


def _excitation_changes(ov: Overrides) -> dict[str, object]:
    """--roughness, --flat, --flat-kind, --corrugation, --corrugation-um as Excitation fields."""
    ex: dict[str, object] = {}
    if ov.roughness_seed is not None:
        ex["roughness"] = {"spectrum": "iso3095", "seed": ov.roughness_seed}
    if ov.flat_kind is not None and ov.flat_mm is None:
        raise ScenarioError("--flat-kind needs --flat MM (the flat's depth)")
    if ov.flat_mm is not None:
        if not 0 < ov.flat_mm <= 4.0:
            raise ScenarioError(f"--flat {ov.flat_mm:g}: the flat's depth is out of range: allowed (0, 4] mm")
        ex["flats"] = [{"wheel": 0, "depth": mm(ov.flat_mm), "kind": ov.flat_kind or "rounded",
                        "position": FLAT_POSITION}]
    if ov.corrugation_um is not None and ov.corrugation_mm is None:
        raise ScenarioError("--corrugation-um needs --corrugation MM (the wavelength)")
    if ov.corrugation_mm is not None:
        amp = 10.0 if ov.corrugation_um is None else ov.corrugation_um
        if not 1.0 <= ov.corrugation_mm <= 2000.0:
            raise ScenarioError(f"--corrugation {ov.corrugation_mm:g}: the wavelength is out of range: "
                                "allowed [1, 2000] mm")
        if not 0.0 <= amp <= 1000.0:
            raise ScenarioError(f"--corrugation-um {amp:g}: the amplitude is out of range: allowed [0, 1000] µm")
        ex["corrugation"] = {"wavelength": mm(ov.corrugation_mm), "amplitude": um(amp)}
    return ex


def output_name(sc: ScenarioLike, ov: Overrides) -> str:
    """File stem from the scenario name and the overrides, e.g. ``koro-table2_tim7_e8_v100``."""
    stem = "_".join([sc.name, *ov.name_parts()])
    return "".join(c if c.isalnum() or c in "-_." else "-" for c in stem)
