"""The ``trackviz`` command: ``run``, ``compare``, ``study``, ``study-map``, ``edge-table``, ``receptance``,
``flat-study``, ``info``, ``view``, ``demo``, ``serve``.

Exit codes: 0 finished, 1 the solver failed, 2 bad arguments (one-line message, no traceback),
130 stopped with Ctrl-C (the recording is still complete and under its final name).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import re
import shlex
import subprocess
import sys
from collections.abc import Sequence
from pathlib import Path

from solver.analysis.resolution import check_time_step
from solver.model.params import ELEMENT_CHOICES
from solver.model.scenario import ScenarioLike
from solver.units import to_kmh, to_kn, to_mm

from . import flat_study, joint_sensitivity, study_map
from . import scenarios as S
from .argtypes import csv_list as _csv_list
from .argtypes import exaggeration
from .argtypes import nonneg_float as _nonneg_float
from .argtypes import nonneg_int as _nonneg_int
from .argtypes import port as _port
from .argtypes import positive_float as _positive_float
from .argtypes import positive_int as _positive_int
from .atomic import atomic_path, check_writable_folder, free_name
from .compare import CompareRun, plan, record_compare
from .convergence import check_convergence
from .convergence import describe as describe_convergence
from .demo import CASES, PENDING, StudyPlan, output_path, shorten
from .edge_table import cmd_edge_table
from .edge_table import configure_parser as edge_table_configure_parser
from .export import write_csv
from .progress import Progress
from .receptance import cmd_receptance
from .receptance import configure_parser as receptance_configure_parser
from .recorder import DEFAULT_EXAGGERATION, DEFAULT_GEOMETRY_EVERY, OVERLAY_GEOMETRY_EVERY, LogOptions
from .runner import LARGE_FILE_BYTES, LONG_RUN_S, RunHooks, record_run, run_estimate
from .signals import first_signal_cancels, interrupts
from .spectrum import check_png_path, write_spectrum
from .study import cmd_study, run_and_record
from .study import configure_parser as study_configure_parser
from .viewer import Viewer, ViewerError, has_display, open_command, serve_file_command, view_hint

DEFAULT_DIR = Path("recordings")
EXIT_OK, EXIT_FAILED, EXIT_USAGE, EXIT_INTERRUPTED = 0, 1, 2, 130


class UsageError(Exception):
    """Bad arguments: printed as one line, exit code 2."""


class _Parser(argparse.ArgumentParser):
    def __init__(self, *args: object, **kwargs: object) -> None:
        super().__init__(*args, **kwargs)  # type: ignore[arg-type]
        # "-1e-5" is a (bad) number, not an option: argparse's own pattern misses the exponent form
        self._negative_number_matcher = re.compile(r"^-(\d+\.?\d*|\.\d+)([eE][-+]?\d+)?$")

    def error(self, message: str) -> None:  # one line instead of usage + message
        raise UsageError(f"{self.prog}: {message}")


def _add_scenario_args(p: argparse.ArgumentParser, discretisation: bool = True) -> None:
    p.add_argument("scenario", nargs="?", default=None,
                   help=f"a preset ({', '.join(sorted(S.PRESETS))}) or a .toml scenario file")
    p.add_argument("--speed", type=_nonneg_float, metavar="KMH", help="wheel speed [km/h]")
    p.add_argument("--gap", type=_nonneg_float, metavar="MM",
                   help="rail-joint gap [mm]: a continuous scenario becomes a jointed track (joint in the middle)")
    _add_joint_args(p)
    _add_vehicle_args(p)
    if discretisation:
        p.add_argument("--element", choices=ELEMENT_CHOICES, help="rail element formulation")
        p.add_argument("--elements-per-span", type=_positive_int, metavar="N", help="elements per sleeper span")
    p.add_argument("--dt", type=_positive_float, metavar="S", help="time step [s]")
    g = p.add_mutually_exclusive_group()
    g.add_argument("--duration", type=_positive_float, metavar="S", help="simulated time [s]")
    g.add_argument("--length", type=_positive_float, metavar="M", help="distance the first wheel travels [m]")
    p.add_argument("--output-every", type=_positive_int, metavar="K", help="record every K-th solver step")
    p.add_argument("--set", action="append", default=[], metavar="PART.FIELD=VALUE", dest="settings",
                   help="any scenario field, e.g. --set track.pad_stiffness=80e6 (repeatable)")
    p.add_argument("--geometry-every", type=_positive_int, default=None, metavar="K",
                   help=f"log 3D geometry every K-th recorded step (default {DEFAULT_GEOMETRY_EVERY}; "
                        f"compare: {OVERLAY_GEOMETRY_EVERY})")
    p.add_argument("--exaggeration", type=exaggeration, default=DEFAULT_EXAGGERATION, metavar="X",
                   help=f"vertical exaggeration of displacements in 3D (default {DEFAULT_EXAGGERATION:g})")
    p.add_argument("-o", "--out", type=Path, metavar="FILE.rrd", help="output file (default recordings/<name>.rrd)")
    v = p.add_mutually_exclusive_group()
    v.add_argument("--spawn", action="store_true", help="also show it live in the native viewer (needs a display)")
    v.add_argument("--serve", action="store_true", help="also serve the web viewer on 127.0.0.1 and print its URL")
    p.add_argument("--web-port", type=_port, default=9090, help="web viewer port for --serve")
    p.add_argument("--grpc-port", type=_port, default=9876, help="gRPC port for --serve / --spawn")
    p.add_argument("-q", "--quiet", action="store_true", help="no progress bar")


def _add_joint_args(p: argparse.ArgumentParser) -> None:
    j = p.add_argument_group("rail joint (a jointed scenario: koro-joint, a TOML [joint] table, or --gap)")
    j.add_argument("--joint-location", choices=("suspended", "supported"), help="joint between / over sleepers")
    j.add_argument("--step-mm", type=float, metavar="MM", help="lower rail end higher by MM (< 0: a step down)")
    j.add_argument("--dip-mm", type=_nonneg_float, metavar="MM", help="dipped joint: depth [mm]")
    j.add_argument("--dip-length-mm", type=_nonneg_float, metavar="MM", help="dipped joint: length [mm]")
    j.add_argument("--edge-table", metavar="FILE", help="κ(s), α(s) table for contact at the rail ends (CSV/TOML)")


def _add_vehicle_args(p: argparse.ArgumentParser) -> None:
    e = p.add_argument_group("vehicle and excitations (docs/model.md §15-16)")
    e.add_argument("--vehicle", choices=("bogie", "half-car", "car"),
                   help="the Manchester benchmark vehicle (one side) on the wheels; the track grows to hold it")
    e.add_argument("--roughness", type=_nonneg_int, metavar="SEED", dest="roughness_seed",
                   help="random rail roughness at the ISO 3095 limit spectrum, from this seed")
    e.add_argument("--flat", type=_positive_float, metavar="MM", dest="flat_mm",
                   help="a wheel flat of this depth on the first wheel (reaches the rail after 1 m)")
    e.add_argument("--flat-kind", choices=("rounded", "new"), help="flat shape (default rounded)")
    e.add_argument("--corrugation", type=_positive_float, metavar="MM", dest="corrugation_mm",
                   help="sinusoidal rail corrugation of this wavelength over the whole rail")
    e.add_argument("--corrugation-um", type=_nonneg_float, metavar="UM", help="corrugation amplitude (default 10 µm)")


def build_parser() -> argparse.ArgumentParser:
    ap = _Parser(prog="trackviz", description="Railway-track vibration (Koro et al. 2004) recorded for Rerun.")
    sub = ap.add_subparsers(dest="command", required=True, parser_class=_Parser)
    run = sub.add_parser("run", help="run one scenario into an .rrd recording")
    _add_scenario_args(run)
    run.add_argument("--csv", type=Path, metavar="FILE", help="also write the per-step histories as CSV")
    run.add_argument("--spectrum", type=Path, metavar="FILE.png", help="also write the contact-force spectrum")
    run.add_argument("--colour-by", choices=("none", "deflection", "moment", "shear"), default="none",
                     help="colour the 3D rail by deflection, bending moment or shear force")
    run.add_argument("--check-convergence", action="store_true",
                     help="also run the scenario at dt/2, dt/4 and at 2x, 4x the elements per span (not recorded) "
                          "and print each peak's Richardson error estimates (observed orders, limit, error bar)")
    run.add_argument("--yes", action="store_true",
                     help=f"start a run estimated to take over {LONG_RUN_S / 60:g} min or to write over "
                          f"{LARGE_FILE_BYTES / 1e9:g} GB (refused otherwise)")
    cmp_ = sub.add_parser("compare", help="run several formulations / meshes / speeds into one recording")
    _add_scenario_args(cmp_, discretisation=False)
    cmp_.add_argument("--elements", type=_csv_list(str), default=list(ELEMENT_CHOICES),
                      help=f"comma-separated formulations (default {','.join(ELEMENT_CHOICES)})")
    cmp_.add_argument("--meshes", type=_csv_list(_positive_int), default=[3],
                      help="comma-separated elements per span (default 3)")
    cmp_.add_argument("--speeds", type=_csv_list(_nonneg_float), default=None, help="comma-separated speeds [km/h]")
    cmp_.add_argument("--reference-mesh", default="12",
                      help="add tim7-hat at this many elements per span as the finest run ('none' or 0: no extra run)")
    flat_study.configure_parser(sub.add_parser("flat-study", help="wheel-flat impact force against speed, "
                                               "for several depths (CSV and PNG)"))
    info = sub.add_parser("info", help="what a recording holds: a short summary with units (--full: every parameter)")
    info.add_argument("file", type=Path)
    info.add_argument("--full", action="store_true", help="print every stored property (how the file was made)")
    info.add_argument("--json", action="store_true", help="print the properties as JSON")
    view = sub.add_parser("view", help="open a recording in the Rerun viewer (native with a display, else web)")
    view.add_argument("file", type=Path)
    view.add_argument("--web", action="store_true", help="serve the web viewer on 127.0.0.1 even with a display")
    view.add_argument("--web-port", type=_port, default=9090, help="web viewer port (default 9090)")
    view.add_argument("--grpc-port", type=_port, default=9876, help="viewer data port (default 9876)")
    view.add_argument("--dry-run", action="store_true", help="print the viewer command instead of running it")
    serve = sub.add_parser("serve", help="interactive panel (viser) that re-runs the solver into a Rerun web viewer")
    serve.add_argument("--host", default="127.0.0.1", help="panel address (default 127.0.0.1)")
    serve.add_argument("--port", type=_port, default=8080, help="panel port (default 8080)")
    serve.add_argument("--web-port", type=_port, default=9090, help="Rerun web viewer port, on 127.0.0.1")
    serve.add_argument("--grpc-port", type=_port, default=9876, help="Rerun gRPC port, on 127.0.0.1")
    serve.add_argument("--out-dir", type=Path, default=DEFAULT_DIR, help="where 'Save current run' writes <name>.rrd")
    serve.add_argument("--no-viewer", action="store_true", help="no Rerun web viewer (runs are still recorded)")
    serve.add_argument("--no-token", action="store_true",
                       help="with a --host beyond loopback: let anyone who can reach it connect, without the "
                            "random token the URL otherwise carries (not recommended)")
    study = sub.add_parser("study", help="rail-joint impact study: speeds x gaps in parallel (table, CSV, PNG, .rrd)")
    study_configure_parser(study)
    study_map.configure_parser(sub.add_parser(
        "study-map", help="rail-joint impact over a speed x gap grid: heat map of the peak lower-rail force "
                          "(CSV, PNG, .rrd)"))
    joint_sensitivity.configure_parser(sub.add_parser(
        "joint-sensitivity", help="what the paper's joint-impact trends hinge on: the joint's unstated parameters "
                                  "one at a time on the paper's six cases (tornado PNG, CSV, .rrd)"))
    receptance_configure_parser(sub.add_parser(
        "receptance", help="the track's receptance, decay rate and operating shapes (CSV, PNG, .rrd)"))
    edge = sub.add_parser("edge-table", help="κ(s), α(s) of the contact at a rail end, from contact mechanics "
                                             "(CSV, PNG, .rrd of the pressure patch)")
    edge_table_configure_parser(edge)
    demo = sub.add_parser("demo", help="regenerate the teaching set of recordings")
    demo.add_argument("--out-dir", type=Path, default=DEFAULT_DIR)
    demo.add_argument("--only", type=_csv_list(str), default=None,
                      help=f"comma-separated cases ({', '.join(c.name for c in CASES)})")
    demo.add_argument("--duration", type=_positive_float, default=None, help="cut every run to S seconds (quick look)")
    demo.add_argument("-q", "--quiet", action="store_true", help="one line per recording: no progress, no tables")
    return ap


# --- helpers ---------------------------------------------------------------------------------------------
def _overrides(a: argparse.Namespace) -> S.Overrides:
    return S.Overrides(
        speed_kmh=a.speed, element=getattr(a, "element", None), elements_per_span=getattr(a, "elements_per_span", None),
        dt=a.dt, duration=a.duration, length=a.length, output_every=a.output_every, gap_mm=a.gap,
        joint_location=a.joint_location, step_mm=a.step_mm, dip_mm=a.dip_mm, dip_length_mm=a.dip_length_mm,
        edge_table=a.edge_table, vehicle=getattr(a, "vehicle", None),
        roughness_seed=getattr(a, "roughness_seed", None), flat_mm=getattr(a, "flat_mm", None),
        flat_kind=getattr(a, "flat_kind", None), corrugation_mm=getattr(a, "corrugation_mm", None),
        corrugation_um=getattr(a, "corrugation_um", None),
        settings=tuple(a.settings),
    )


def _out_path(a: argparse.Namespace, stem: str) -> Path:
    out = a.out if a.out is not None else DEFAULT_DIR / f"{stem}.rrd"
    if out.suffix != ".rrd":
        raise UsageError(f"trackviz: output file must end in .rrd, got {out}")
    if out.exists() and out.is_dir():
        raise UsageError(f"trackviz: output {out} is a directory")
    csv = getattr(a, "csv", None)
    if csv is not None:
        if csv.exists() and csv.is_dir():
            raise UsageError(f"trackviz: --csv {csv} is a directory")
        if csv.resolve() == out.resolve():
            raise UsageError(f"trackviz: --csv {csv} is the recording's own file")
        if not csv.parent.is_dir():
            raise UsageError(f"trackviz: --csv {csv}: the folder {csv.parent} does not exist")
        _writable(csv.parent, "--csv folder")
    _writable(out.parent, "output folder")
    return out


def _writable(folder: Path, what: str) -> None:
    try:
        check_writable_folder(folder, what)
    except OSError as err:
        raise UsageError(f"trackviz: {err}") from None


def _ctrl_c_cancels():
    """First Ctrl-C, SIGTERM or SIGHUP sets the event: the run stops at the next step and the file
    is completed; a second one raises ``KeyboardInterrupt`` (the file is still completed)."""
    return first_signal_cancels("trackviz: stopping (Ctrl-C again to abort at once)")


def _viewer(a: argparse.Namespace) -> Viewer | None:
    try:
        if a.serve:
            v = Viewer.serve(web_port=a.web_port, grpc_port=a.grpc_port)
            print(f"web viewer: {v.web_url}", file=sys.stderr, flush=True)
            return v
        if a.spawn:
            return Viewer.spawn(grpc_port=a.grpc_port)
    except ViewerError as err:
        raise UsageError(f"trackviz: {err}") from None
    return None


def _size(p: Path) -> str:
    n = p.stat().st_size
    return f"{n / 1e6:.1f} MB" if n >= 1e5 else f"{n / 1e3:.1f} kB"


def _describe(sc) -> str:
    base = sc.base  # a JointScenario's continuous part
    d = base.discretisation
    text = (f"{sc.name}: {d.element} {d.elements_per_span}/span, dt = {d.dt:.4g} s, "
            f"{to_kmh(base.wheels.speed):g} km/h, {sc.n_steps} steps")
    if base is not sc:
        j = sc.joint
        text += (f"; joint at x = {sc.joint_centre:.3f} m, gap {to_mm(j.gap):g} mm, {j.location}"
                 + (f", step {to_mm(j.height_mismatch):g} mm" if j.height_mismatch else "")
                 + (f", dip {to_mm(j.dip_depth):g} mm over {to_mm(j.dip_length):g} mm" if j.dip_depth else ""))
    return text


def _finish_viewer(v: Viewer | None, serve: bool, stopped: bool = False) -> None:
    """Keep serving the recording until Ctrl-C (``--serve``), unless a signal already ``stopped``
    the run: one signal ends ``run --serve``."""
    if v is None or not serve:
        return
    if stopped:
        v.stop()
        return
    print(f"serving at {v.web_url} — Ctrl-C to stop", file=sys.stderr, flush=True)
    try:
        with interrupts():
            v.wait()
    finally:
        v.stop()


def _state_the_run(sim, a: argparse.Namespace) -> None:
    """Say how long the run will take and how large its file will be; refuse a long or large one
    without ``--yes`` (before any file is opened)."""
    seconds, size = run_estimate(sim, a.geometry_every or DEFAULT_GEOMETRY_EVERY)
    text = (f"about {_duration(seconds)} and a {size / 1e6:.3g} MB recording "
            f"({sim.n_steps} steps × {sim.model.n_dof} unknowns)")
    if (seconds > LONG_RUN_S or size > LARGE_FILE_BYTES) and not a.yes:
        raise UsageError(f"trackviz run: this run would take {text}: add --yes to start it, or make it smaller "
                         "(a larger --dt, a shorter --duration, --output-every, --geometry-every)")
    if seconds > 10 or not a.quiet:
        print(f"estimate    {text}", file=sys.stderr, flush=True)


def _duration(seconds: float) -> str:
    return f"{seconds:.0f} s" if seconds < 120 else f"{seconds / 60:.0f} min" if seconds < 7200 else \
        f"{seconds / 3600:.1f} h"


def _replaced_note(path: Path, requested: Path | None, replaced: bool) -> str:
    if requested is not None and path != requested:
        return f"; the run did not finish, so the earlier {requested} was kept"
    return f"; replaced the earlier {path.name}" if replaced else ""


def _command_line(argv: Sequence[str] | None) -> str:
    return shlex.join(["trackviz", *(sys.argv[1:] if argv is None else argv)])


# --- commands --------------------------------------------------------------------------------------------
def _check_dt(sc: ScenarioLike, prog: str) -> None:
    """Refuse a time step beyond the hard limit of solver.analysis.resolution (a one-line message naming --dt)."""
    try:
        check_time_step(sc)
    except ValueError as err:
        raise UsageError(f"{prog}: --dt: {err}") from None


def cmd_run(a: argparse.Namespace, command: str) -> int:
    ov = _overrides(a)
    sc = S.build(a.scenario, ov)
    _check_dt(sc, "trackviz run")
    out = _out_path(a, S.output_name(sc, ov))
    if a.spectrum is not None:
        check_png_path(a.spectrum)
    viewer = _viewer(a)
    try:
        return _run_with(a, sc, out, command, viewer)
    finally:
        if viewer is not None and a.serve:
            viewer.stop()


def _run_with(a: argparse.Namespace, sc, out: Path, command: str, viewer: Viewer | None) -> int:
    bar = Progress(sc.n_steps, sc.name, enabled=False if a.quiet else None)
    try:
        with _ctrl_c_cancels() as cancel:
            options = LogOptions(exaggeration=a.exaggeration, geometry_every=a.geometry_every or DEFAULT_GEOMETRY_EVERY,
                                 colour_by=a.colour_by)
            o = record_run(sc, out, options=options, grpc_url=viewer.grpc_url if viewer else None, command=command,
                           hooks=RunHooks(cancel, bar.update, lambda sim: _state_the_run(sim, a)))
            stopped = cancel.is_set()
    finally:
        bar.close()
    res = o.result
    print(f"scenario    {_describe(sc)}")
    print(f"status      {res.status}" + (f" ({res.message})" if res.message else ""))
    if res.n_rows:
        sampled = " (of the recorded steps)" if sc.base.run.output_every > 1 else ""
        for w in range(res.contact_force.shape[1]):
            pk = res.peak(w)
            who = f"wheel {w}  " if res.contact_force.shape[1] > 1 else "peak force  "
            print(f"{who}{to_kn(pk['force']):.2f} kN at t = {pk['time']:.4f} s, x = {pk['position']:.3f} m{sampled}")
        if res.rail_contact_force is not None:
            xj = res.extra["joint"]["centre"]
            for r, rail in enumerate(("upper", "lower")):
                f = res.rail_contact_force[:, 0, r]
                i = int(f.argmax())
                print(f"  {rail} rail  {to_kn(f[i]):.2f} kN at t = {res.time[i]:.4f} s, "
                      f"{to_mm(res.wheel_x[i, 0] - xj):+.1f} mm from the joint")
    if res.extra.get("sub_stepped", 0):
        n_s = sc.base.discretisation.landing_substeps
        print(f"landings    {res.extra['lifts']} lost contact; {res.extra['sub_stepped']} steps taken as {n_s} "
              "sub-steps each, from the loss to one contact period after the landing")
    if getattr(a, "check_convergence", False) and res.status == "finished":
        for line in describe_convergence(check_convergence(sc, res, quiet=a.quiet)):
            print(line)
    steps = int(res.step[-1]) if res.n_rows else 0
    for w in res.extra.get("warnings", []):
        print(f"warning     {w}", file=sys.stderr)
    print(f"run time    {o.wall_time:.2f} s with recording, solver {res.elapsed:.2f} s "
          f"({steps / max(o.wall_time, 1e-9):.0f} steps/s)")
    print(f"recording   {o.path} ({_size(o.path)}){_replaced_note(o.path, o.requested, o.replaced)}; "
          f"look at it: {view_hint(o.path)}")
    if a.csv is not None:
        csv = a.csv if res.status == "finished" or not a.csv.exists() else free_name(a.csv, res.status)
        with atomic_path(csv) as f:
            write_csv(res, f.tmp)
        print(f"csv         {csv}{_replaced_note(csv, a.csv, f.existed)}")
    if a.spectrum is not None:
        print(f"spectrum    {write_spectrum(res, a.spectrum)}")
    _finish_viewer(viewer, a.serve, stopped)
    return {"finished": EXIT_OK, "cancelled": EXIT_INTERRUPTED}.get(res.status, EXIT_FAILED)


def _reference_mesh(s: str) -> int | None:
    if s.strip().lower() in ("none", "0", ""):
        return None
    try:
        v = int(s)
    except ValueError:
        raise UsageError(f"trackviz compare: --reference-mesh: not an integer or 'none': {s!r}") from None
    if v < 1:
        raise UsageError(f"trackviz compare: --reference-mesh must be >= 1, got {v}")
    return v


def _print_compare(outcome) -> None:
    print(f"{'run':<24} {'status':<10} {'peak [kN]':>10} {'max|ΔP| [kN]':>13} {'rms ΔP [kN]':>12}  reference")
    for r in outcome.runs:
        if r.result is None:
            continue
        pk = to_kn(r.result.peak()["force"]) if r.result.n_rows else float("nan")
        print(f"{r.label:<24} {r.result.status:<10} {pk:>10.2f} {to_kn(r.max_abs_diff):>13.3f} "
              f"{to_kn(r.rms_diff):>12.3f}  {r.reference or '(itself)'}")
    warned = dict.fromkeys(w for r in outcome.runs if r.result is not None for w in r.result.extra.get("warnings", []))
    for w in warned:
        print(f"warning     {w}", file=sys.stderr)


def _compare_into(runs: list[CompareRun], out: Path, name: str, a: argparse.Namespace, command: str,
                  viewer: Viewer | None = None):
    bars: list[Progress] = []

    def on_run(run: CompareRun, k: int, n: int):
        for b in bars:
            b.close()
        bars.append(Progress(run.scenario.n_steps, f"[{k + 1}/{n}] {run.label}", enabled=False if a.quiet else None))
        return bars[-1].update

    try:
        with _ctrl_c_cancels() as cancel:
            options = LogOptions(exaggeration=getattr(a, "exaggeration", DEFAULT_EXAGGERATION),
                                 geometry_every=getattr(a, "geometry_every", None) or OVERLAY_GEOMETRY_EVERY)
            return record_compare(runs, out, name=name, options=options, grpc_url=viewer.grpc_url if viewer else None,
                                  cancel=cancel, on_run=on_run, command=command)
    finally:
        for b in bars:
            b.close()


def cmd_compare(a: argparse.Namespace, command: str) -> int:
    if a.speed is not None and a.speeds is not None:
        raise UsageError("trackviz compare: give --speed or --speeds, not both")
    ov = _overrides(a)
    fastest = max(a.speeds) if a.speeds else a.speed  # a preset's track must be long enough for every run
    base = S.build(a.scenario if a.scenario is not None else "koro-table1", dataclasses.replace(ov, speed_kmh=fastest))
    if base.joint is not None:
        raise UsageError("trackviz compare: a jointed scenario: compare speeds and gaps with `trackviz study`")
    for el in a.elements:
        if el not in ELEMENT_CHOICES:
            raise UsageError(f"trackviz compare: --elements: unknown formulation {el!r} ({', '.join(ELEMENT_CHOICES)})")
    try:
        runs = plan(base, a.elements, a.meshes, a.speeds, _reference_mesh(a.reference_mesh))
    except ValueError as err:
        raise S.ScenarioError(str(err).splitlines()[0]) from None
    for r in runs:
        _check_dt(r.scenario, "trackviz compare")
    stem = "_".join(["compare", base.name, *ov.name_parts()])
    out = _out_path(a, stem)
    viewer = _viewer(a)
    try:
        outcome = _compare_into(runs, out, stem, a, command, viewer)
        _print_compare(outcome)
        print(f"run time    {outcome.wall_time:.2f} s")
        print(f"recording   {outcome.path} ({_size(outcome.path)}); look at it: {view_hint(outcome.path)}")
        _finish_viewer(viewer, a.serve)
    finally:
        if viewer is not None and a.serve:
            viewer.stop()
    return {"finished": EXIT_OK, "cancelled": EXIT_INTERRUPTED}.get(outcome.status, EXIT_FAILED)


def cmd_info(a: argparse.Namespace) -> int:
    from .readback import properties, recording_info

    if not a.file.is_file():
        raise UsageError(f"trackviz info: no such file: {a.file}")
    import warnings

    try:
        with warnings.catch_warnings(record=True) as caught:  # rerun's RerunWarning: one line from us instead
            warnings.simplefilter("always")
            rinfo = recording_info(a.file)
            props = properties(a.file)
    except Exception as err:  # rerun raises various errors on files that are not .rrd
        footer = any("no footer" in str(w.message) for w in caught)
        why = "no footer: the file is truncated or was not finished" if footer else type(err).__name__
        raise UsageError(f"trackviz info: {a.file} is not a readable .rrd recording ({why})") from None
    for w in caught:
        print(f"trackviz info: note: {str(w.message).splitlines()[0]}", file=sys.stderr)
    if a.json:
        print(json.dumps({"recording": rinfo, "properties": props}, indent=2, default=str))
        return EXIT_OK
    if not a.full:
        from .summary import summary_lines

        for line in summary_lines(a.file, _size(a.file), props, rinfo):
            print(line)
        print(f"look at it   {view_hint(a.file)}")
        print(f"every value  trackviz info --full {a.file}")
        return EXIT_OK
    print(f"file          {a.file} ({_size(a.file)})")
    print(f"recording     {props.get('recording', {}).get('name', '?')}  "
          f"(application {rinfo['application_id']}, id {rinfo['recording_id']})")
    print(f"blueprint     {'stored' if rinfo['blueprints'] else 'none'}; footer {'yes' if rinfo['footer'] else 'no'}")
    if rinfo["views"]:
        print(f"views         {'; '.join(rinfo['views'])}")
    for name in sorted(props):
        if name == "recording":
            continue
        print(f"[{name}]")
        for k, v in props[name].items():
            if k == "json":
                continue
            print(f"  {k:<22} {v}")
    return EXIT_OK


def cmd_view(a: argparse.Namespace) -> int:
    """Open a recording: the native viewer with a display, else the web viewer on 127.0.0.1 (until Ctrl-C).
    The viewer is the rerun-sdk's own binary, found by absolute path: no activated venv needed."""
    if not a.file.is_file():
        raise UsageError(f"trackviz view: no such file: {a.file}")
    if a.file.suffix != ".rrd":
        raise UsageError(f"trackviz view: expected an .rrd recording, got {a.file}")
    web = a.web or not has_display()
    try:
        cmd = serve_file_command(a.file, a.web_port, a.grpc_port) if web else open_command(a.file)
    except ViewerError as err:
        raise UsageError(f"trackviz view: {err}") from None
    if a.dry_run:
        print(shlex.join(cmd))
        return EXIT_OK
    if not web:
        return subprocess.call(cmd)
    try:
        v = Viewer.serve_file(a.file, web_port=a.web_port, grpc_port=a.grpc_port)
    except ViewerError as err:
        raise UsageError(f"trackviz view: {err}") from None
    if not a.web:
        print("trackviz view: no display (DISPLAY / WAYLAND_DISPLAY unset): serving the web viewer instead",
              file=sys.stderr)
    _finish_viewer(v, serve=True)
    return EXIT_OK


def cmd_demo(a: argparse.Namespace, command: str) -> int:
    names = {c.name for c in CASES}
    for n in a.only or []:
        if n not in names:
            raise UsageError(f"trackviz demo: --only: unknown case {n!r} (one of {', '.join(sorted(names))})")
    status = EXIT_OK
    for case in CASES:
        if a.only and case.name not in a.only:
            continue
        item = case.build()
        if a.duration is not None:
            try:
                item = shorten(item, a.duration)
            except ValueError as err:
                raise S.ScenarioError(str(err).splitlines()[0]) from None
        out = output_path(a.out_dir, case)
        print(f"== {case.name}: {case.description}")
        if isinstance(item, StudyPlan):
            study = run_and_record(item.runs, out, name=f"demo-{case.name}", quiet=a.quiet, command=command)
            ok = "finished" if all(r.status == "finished" for r in study.rows) else "failed"
        elif isinstance(item, list):
            outcome = _compare_into(item, out, f"demo-{case.name}", a, command)
            if not a.quiet:
                _print_compare(outcome)
            ok = outcome.status
        else:
            bar = Progress(item.n_steps, case.name, enabled=False if a.quiet else None)
            with _ctrl_c_cancels() as cancel:
                o = record_run(item, out, command=command, hooks=RunHooks(cancel, bar.update))
            bar.close()
            ok = o.result.status
        print(f"   -> {out} ({_size(out)})")
        if ok != "finished":
            return EXIT_INTERRUPTED if ok == "cancelled" else EXIT_FAILED
    for p in PENDING:
        print(f"(not yet: {p})")
    return status


def cmd_serve(a: argparse.Namespace) -> int:
    _writable(a.out_dir, "trackviz serve: --out-dir")  # before the panel starts, not at the first Save
    from .panel import serve  # imports viser: only for this command

    try:
        return serve(host=a.host, port=a.port, web_port=a.web_port, grpc_port=a.grpc_port, out_dir=a.out_dir,
                     viewer=not a.no_viewer, token=False if a.no_token else None)
    except ViewerError as err:
        raise UsageError(f"trackviz serve: {err}") from None


def main(argv: Sequence[str] | None = None) -> int:
    command = _command_line(argv)
    try:
        with interrupts():
            return _dispatch(argv, command)
    except (UsageError, ValueError) as err:  # the solver's ValueErrors name the parameter and its range
        if not isinstance(err, UsageError | S.ScenarioError) and os.environ.get("TRACKVIZ_DEBUG"):
            raise
        msg = str(err)
        if not msg.startswith("trackviz"):
            msg = f"trackviz: {msg}"
        print(msg.splitlines()[0], file=sys.stderr)
        return EXIT_USAGE
    except TypeError as err:  # a wrong type in a scenario file (the message names the parameter)
        if os.environ.get("TRACKVIZ_DEBUG"):
            raise
        print(f"trackviz: {str(err).splitlines()[0]}", file=sys.stderr)
        return EXIT_USAGE
    except MemoryError:
        print("trackviz: out of memory: record fewer rows (--output-every), a shorter run (--duration) "
              "or a coarser mesh", file=sys.stderr)
        return EXIT_FAILED
    except BrokenPipeError:  # e.g. `trackviz info f.rrd | head` (before OSError, its base class)
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return EXIT_OK
    except OSError as err:  # a file that cannot be written or read (read-only place, full disk, ...)
        msg = f"{err.filename}: {err.strerror}" if err.filename else str(err)
        print(f"trackviz: {msg}", file=sys.stderr)
        return EXIT_USAGE
    except KeyboardInterrupt:
        print("trackviz: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED


def _dispatch(argv: Sequence[str] | None, command: str) -> int:
    a = build_parser().parse_args(argv)
    rerun_off = os.environ.get("RERUN", "").strip().lower() in ("off", "0", "false", "no")
    if a.command not in ("info", "view") and rerun_off:
        raise UsageError("trackviz: RERUN=off in the environment disables all Rerun logging: unset it")
    commands = {
        "run": cmd_run, "compare": cmd_compare, "study": cmd_study, "study-map": study_map.cmd_study_map,
        "receptance": cmd_receptance, "joint-sensitivity": joint_sensitivity.cmd_joint_sensitivity,
        "edge-table": cmd_edge_table, "demo": cmd_demo,
        "info": lambda a, _: cmd_info(a), "flat-study": lambda a, _: flat_study.cmd_flat_study(a),
        "view": lambda a, _: cmd_view(a), "serve": lambda a, _: cmd_serve(a),
    }
    return commands[a.command](a, command)


if __name__ == "__main__":
    sys.exit(main())
