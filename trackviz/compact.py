"""Compacting a finished recording into fewer, larger chunks, which the web viewer opens faster.

Where the chunks come from: the static scene is one chunk per entity (rerun's batcher), and every block of
``LogOptions.chunk_rows`` recorded rows is one ``send_columns`` call, so one chunk, per entity. The blocks are
what a live viewer gets while the run goes on and what bounds the memory a run holds, so they stay; a default
run has about ten of them, and so ten chunks per entity with a history. The web viewer's open time follows the
chunk count (docs/usage.md, "How long a recording takes to open"), so :class:`trackviz.recorder.RecordingFile`
compacts the finished temporary file before it renames it into place, with rerun's ``object-store`` profile
(chunks up to 2 MiB and 65 536 rows), which merges each entity's chunks:

* in this process when the stream's blueprints are known (:class:`~trackviz.recorder.RecordingFile` was given them): the
  recording's chunks are read back and compacted (``RrdReader(...).stream().collect(optimize=...)``) and written
  to a new file with the same application and recording id and the same blueprints, made active and default
  (rerun-sdk 0.41 has no API that writes a blueprint store from its chunks, so the blueprint is sent again);
* else by ``rerun rrd optimize`` (the rerun-sdk's own binary), which keeps every store of the file as it is.
  It takes about twice as long (0.1–0.4 s; its start included).

A file in which no entity has more than one temporal chunk (a run of one block) is left as it is, without
starting the binary. A failed compaction (the binary missing, an error, a copy that does not read back) leaves
the uncompacted file in place, whole; :func:`compact` then says why.
"""

from __future__ import annotations

import os
import subprocess
from collections import Counter
from collections.abc import Sequence
from pathlib import Path

import rerun as rr
import rerun.blueprint as rrb
from rerun.chunk import OptimizationProfile, RrdReader

#: the longest the compaction may take [s] (it takes 0.1–0.3 s for the largest files trackviz writes)
OPTIMIZE_TIMEOUT_S = 300.0


def chunk_counts(path: str | Path) -> Counter[tuple[str, bool]]:
    """The number of chunks of the recording in ``path`` per (entity, static), from its footer's manifest (no
    chunk data is read; the blueprint's chunks are not counted)."""
    counts: Counter[tuple[str, bool]] = Counter()
    for line in RrdReader(str(path)).store().summary().splitlines():
        entity, sep, rest = line.rpartition(" rows=")
        if sep:
            counts[entity, " static=True" in rest] += 1
    return counts


def needs_compaction(path: str | Path) -> bool:
    """Whether some entity of the recording in ``path`` has its history in more than one chunk."""
    return any(n > 1 for (_, static), n in chunk_counts(path).items() if not static)


def _compacted_name(path: Path) -> Path:
    """A temporary name next to ``path`` that :func:`trackviz.atomic.remove_stale_partials` recognises too."""
    name = path.name
    if ".partial" in name:
        return path.with_name(name.replace(".partial", ".compacting.partial", 1))
    return path.with_name(f".{path.stem}.{os.getpid()}-pid.compacting.partial{path.suffix}")


def _optimize(src: Path, dst: Path) -> str | None:
    """``rerun rrd optimize src -o dst``; None, or why it failed (one line)."""
    from .viewer import ViewerError, rerun_executable

    try:
        exe = rerun_executable()
    except ViewerError:
        return "the rerun binary of rerun-sdk was not found (is rerun-sdk installed in this environment?)"
    try:
        done = subprocess.run([exe, "rrd", "optimize", str(src), "-o", str(dst)], capture_output=True, text=True,
                              timeout=OPTIMIZE_TIMEOUT_S, check=False)
    except subprocess.TimeoutExpired:
        return f"rerun rrd optimize took longer than {OPTIMIZE_TIMEOUT_S:g} s"
    except OSError as err:
        return f"rerun rrd optimize could not start ({err.strerror or err})"
    if done.returncode != 0:
        lines = [ln for ln in done.stderr.splitlines() if ln.strip()]
        return f"rerun rrd optimize failed (exit {done.returncode}{': ' + lines[-1] if lines else ''})"
    return None


def _rewrite(src: Path, dst: Path, blueprints: Sequence[rrb.Blueprint]) -> str | None:
    """The recording in ``src`` compacted into ``dst``, with ``blueprints`` (those of ``src``); None, or why not."""
    reader = RrdReader(str(src))
    entries = reader.recordings()
    if len(entries) != 1:
        return f"it holds {len(entries)} recordings, not one"
    entry = entries[0]
    store = reader.stream(store=entry).collect(optimize=OptimizationProfile.OBJECT_STORE)
    out = rr.RecordingStream(entry.application_id, recording_id=entry.recording_id, send_properties=False)
    try:
        out.set_sinks(rr.FileSink(str(dst)))
        for bp in blueprints:
            out.send_blueprint(bp, make_active=True, make_default=True)
        out.send_chunks(store)
    finally:
        out.disconnect()
    return None


def compact(path: str | Path, blueprints: Sequence[rrb.Blueprint] | None = None) -> str | None:
    """Replace the complete recording ``path`` by its compacted copy if it needs it (:func:`needs_compaction`);
    ``blueprints``: every blueprint sent to its stream, if known (then in this process, else by the rerun binary).
    Returns None on success (or when there was nothing to merge), else why not: ``path`` is then unchanged."""
    from .readback import has_footer

    path = Path(path)
    try:
        if not needs_compaction(path):
            return None
    except (RuntimeError, OSError) as err:  # (the caller has read the footer back: not expected)
        return f"its chunks could not be listed ({err})"
    out = _compacted_name(path)
    try:
        if blueprints is not None and len(RrdReader(str(path)).blueprints()) == len(blueprints):
            try:
                why = _rewrite(path, out, blueprints)
            except (RuntimeError, OSError, ValueError) as err:
                why = f"the compacted copy could not be written ({err})"
        else:
            why = _optimize(path, out)
        if why is None and not has_footer(out):
            why = "the compacted copy did not read back complete"
        if why is None:
            os.replace(out, path)
        return why
    finally:
        out.unlink(missing_ok=True)
