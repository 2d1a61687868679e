"""What the panel's live viewer is given: a run once it is done and still the newest, in few chunks.

Why the viewer showed an earlier run than the panel (issue 25, item 5): each panel run is a new recording
sent to the ``rerun --serve-web`` proxy, which hands the viewer every message of every run in the order it got
them. The viewer makes each new recording the shown one when that recording's first message arrives (rerun's
``OpenAndSelect`` for SDK and proxy sources, rerun-io/rerun#12950) and takes in messages for about 10 ms per
frame (re_viewer's ``receive_messages``). Under software rendering a frame takes a long time, so the viewer
falls behind by whole runs, the cancelled ones included: it names ``#6`` while the panel is on ``#11``. The
viewer-control API that could ask the web viewer what it shows (``rerun.experimental.ViewerClient``) is not
served by the ``--serve-web`` proxy (rerun 0.41 answers ``Unimplemented``).

So the panel streams a run to its file only, and sends the finished run to the viewer when no newer input is
waiting: a cancelled or superseded run never reaches the viewer, and the run arrives compacted (a continuous
run: 87 chunks instead of 140), its static scene first (the rail's colours before its positions, see
:class:`trackviz.recorder.RecordingFile`).
"""

from __future__ import annotations

from pathlib import Path

import rerun as rr
import rerun.blueprint as rrb
from rerun.chunk import Chunk, OptimizationProfile, RrdReader

FLUSH_TIMEOUT_S = 5.0  #: the longest a send waits for the local proxy to take the chunks (it takes them in ms)


def viewer_chunks(path: str | Path) -> tuple[str, list[Chunk]]:
    """The application id and the chunks of the recording in ``path``, compacted for a live viewer
    (:attr:`OptimizationProfile.LIVE`), static chunks first."""
    reader = RrdReader(str(path))
    entries = reader.recordings()
    if len(entries) != 1:
        raise ValueError(f"{path}: expected one recording, found {len(entries)}")
    store = reader.stream(store=entries[0]).collect(optimize=OptimizationProfile.LIVE)
    chunks = store.stream().to_chunks()
    return entries[0].application_id, sorted(chunks, key=lambda c: not c.is_static)  # stable: order kept


def send_run(path: str | Path, grpc_url: str, *, recording_id: str, blueprint: rrb.Blueprint | None) -> int:
    """Send the finished recording ``path`` to the viewer behind ``grpc_url`` as recording ``recording_id``
    (with ``blueprint`` as its default layout); returns the number of chunks sent."""
    app_id, chunks = viewer_chunks(path)
    rec = rr.RecordingStream(app_id, recording_id=recording_id)
    try:
        rec.connect_grpc(grpc_url, default_blueprint=blueprint)
        rec.send_chunks(chunks)
        rec.flush(timeout_sec=FLUSH_TIMEOUT_S)
    finally:
        rec.disconnect()
    return len(chunks)
