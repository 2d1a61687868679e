"""A recording trackviz writes is compacted: one chunk per entity's history, the same data read back."""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import pytest
import rerun as rr
from rerun.chunk import RrdReader

from solver import RunControl, koro_table2
from trackviz import compact as compact_mod
from trackviz import viewer
from trackviz.compact import chunk_counts, needs_compaction
from trackviz.readback import blueprint_view_names, has_footer, properties, read_scalars
from trackviz.recorder import LogOptions
from trackviz.runner import record_run

DURATION = 0.02  #: [s] koro-table2 at Δt = 62.5 µs: 321 recorded rows
CHUNK_ROWS = 64  #: so that the run streams ceil(321 / 64) = 6 blocks, one chunk per entity each


@pytest.fixture(autouse=True)
def strict():
    rr.set_strict_mode(True)
    yield
    rr.set_strict_mode(False)


def _record(path: Path, monkeypatch, keep_uncompacted: Path | None = None):
    """A short run in blocks of CHUNK_ROWS rows; with ``keep_uncompacted``, a copy of the file as written."""
    if keep_uncompacted is not None:
        real = compact_mod.compact

        def copy_then_compact(p, *args):
            shutil.copyfile(p, keep_uncompacted)
            return real(p, *args)

        monkeypatch.setattr(compact_mod, "compact", copy_then_compact)
    sc = koro_table2().replace(run=RunControl(duration=DURATION, end_position=None))
    out = record_run(sc, path, options=LogOptions(chunk_rows=CHUNK_ROWS))
    assert out.result.status == "finished"
    return out


def test_a_recording_has_one_chunk_per_entity_history_and_the_same_forces(tmp_path, monkeypatch):
    path, raw = tmp_path / "run.rrd", tmp_path / "raw.rrd"
    out = _record(path, monkeypatch, keep_uncompacted=raw)
    before, after = chunk_counts(raw), chunk_counts(path)
    blocks = -(-out.result.n_rows // CHUNK_ROWS)
    assert blocks >= 3
    # as written: each block is one send_columns call, so one chunk, per entity with a history
    assert before["/series/contact_force", False] == blocks and needs_compaction(raw)
    # compacted: a short run's history fits one chunk (≤ 65 536 rows and 2 MiB: rerun's object-store profile)
    assert path.stat().st_size < 2 * 2**20
    histories = {e for e, static in before if not static}
    assert {e for e, static in after if not static} == histories
    assert all(after[e, False] == 1 for e in histories)
    # N: one chunk per (entity, static or history), and the recording properties' entities (/__properties/…)
    # may keep a second static chunk (rerun keeps the recording's start time and name, and a short field beside
    # a long JSON text, apart)
    pairs = set(before) | set(after)
    n_max = len(pairs) + sum(1 for e, static in pairs if static and e.startswith("/__properties"))
    assert sum(after.values()) <= n_max < sum(before.values())
    for entity in ("/series/contact_force", "/series/contact_by_rail", "/series/wheel_u"):
        if entity in histories:
            s0, v0 = read_scalars(raw, entity)
            s1, v1 = read_scalars(path, entity)
            np.testing.assert_array_equal(s1, s0)
            np.testing.assert_array_equal(v1, v0)
    steps, force = read_scalars(path, "/series/contact_force")
    np.testing.assert_array_equal(steps, out.result.step)
    np.testing.assert_allclose(force[:, 0] * 1e3, out.result.contact_force[:, 0], rtol=1e-12)  # logged in kN
    assert properties(path) == properties(raw)
    assert len(RrdReader(str(path)).blueprints()) == 1 and blueprint_view_names(path) == blueprint_view_names(raw)


def test_a_failed_compaction_keeps_the_file_as_written_and_says_so(tmp_path, monkeypatch, capsys):
    def fail(*_):
        raise OSError("No space left on device")

    monkeypatch.setattr(compact_mod, "_rewrite", fail)
    path = tmp_path / "run.rrd"
    _record(path, monkeypatch)
    assert has_footer(path) and needs_compaction(path)  # whole, in place, uncompacted
    err = capsys.readouterr().err
    assert "kept uncompacted" in err and "No space left" in err and str(path) in err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run.rrd"]  # no temporary file left
    _, force = read_scalars(path, "/series/contact_force")
    assert len(force) == DURATION * 16000 + 1


@pytest.fixture(scope="module")
def written(tmp_path_factory) -> Path:
    """A recording as written (not compacted), with its blueprint."""
    path = tmp_path_factory.mktemp("written") / "run.rrd"
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(compact_mod, "compact", lambda p, *args: None)
        sc = koro_table2().replace(run=RunControl(duration=DURATION, end_position=None))
        record_run(sc, path, options=LogOptions(chunk_rows=CHUNK_ROWS))
    assert needs_compaction(path)
    return path


def test_without_the_blueprint_objects_the_rerun_binary_compacts_and_keeps_the_blueprint(written, tmp_path):
    path = tmp_path / "copy.rrd"
    shutil.copyfile(written, path)
    assert compact_mod.compact(path) is None  # (no blueprints given: ``rerun rrd optimize``)
    assert not needs_compaction(path)
    assert len(RrdReader(str(path)).blueprints()) == len(RrdReader(str(written)).blueprints()) == 1
    assert blueprint_view_names(path) == blueprint_view_names(written)
    np.testing.assert_array_equal(read_scalars(path, "/series/contact_force")[1],
                                  read_scalars(written, "/series/contact_force")[1])


def _missing() -> str:
    raise viewer.ViewerError("cannot find the rerun viewer executable")


@pytest.mark.parametrize("executable, why", [(_missing, "rerun binary"), (lambda: "/bin/false", "exit 1")])
def test_a_failed_rerun_binary_leaves_the_file_unchanged(written, tmp_path, monkeypatch, executable, why):
    monkeypatch.setattr(viewer, "rerun_executable", executable)
    path = tmp_path / "copy.rrd"
    shutil.copyfile(written, path)
    reason = compact_mod.compact(path)
    assert reason is not None and why in reason
    assert path.read_bytes() == written.read_bytes()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["copy.rrd"]
