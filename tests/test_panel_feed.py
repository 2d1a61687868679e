"""The live viewer gets the run the panel shows: a run once it is done and still the newest, never a cancelled
or superseded one (trackviz.panel.feed; issue 25: the viewer named #6 while the panel was on #11)."""

from __future__ import annotations

import os
import signal
import subprocess
import time
import types
import warnings

import numpy as np

from trackviz.panel import Panel, Waits
from trackviz.panel import feed as feed_mod
from trackviz.readback import properties, read_scalars
from trackviz.viewer import Viewer, rerun_executable
from trackviz.webshot import free_port


def _until(cond, timeout: float, what: str):
    t_end = time.monotonic() + timeout
    while time.monotonic() < t_end:
        got = cond()
        if got:
            return got
        time.sleep(0.05)
    raise AssertionError(f"timed out after {timeout:g} s waiting for {what}")


def test_a_cancelled_run_never_reaches_the_viewer_and_the_newest_does(tmp_path, monkeypatch):
    sent: list[tuple[str, str]] = []
    monkeypatch.setattr(feed_mod, "send_run",
                        lambda path, url, *, recording_id, blueprint: sent.append((recording_id, url)) or 7)
    viewer = types.SimpleNamespace(web_url="http://127.0.0.1:9/?url=x", grpc_url="rerun+http://127.0.0.1:9/proxy")
    with Panel(port=0, viewer=viewer, out_dir=tmp_path, waits=Waits(debounce_s=0.05), run_at_start=False) as p:
        p.gui_scenario.value = "jointed"  # a slow run (about 4x the continuous one), cancelled while it computes
        _until(lambda: p.runs and p.runs[-1].status == "running" and p.runs[-1].steps_done > 0, 120,
               "the first run to step")
        first = p.runs[-1]
        assert "computes" in p.gui_viewer_state.content
        p.gui_scenario.value = "continuous"
        assert p.wait_idle(180)
        last = p.runs[-1]
        assert first.status == "cancelled" and last.status == "finished", [(r.label, r.status) for r in p.runs]
        assert sent == [(last.recording_id, viewer.grpc_url)]
        assert f"#{last.number}** sent (7 chunks" in p.gui_viewer_state.content
        assert p.gui_viewer_link.content.startswith(f"[Open the Rerun viewer]({viewer.web_url})")


def _listener(path, proxy_url: str) -> subprocess.Popen:
    """A stand-in viewer on 127.0.0.1: the rerun CLI saving what the proxy hands its viewers to ``path``."""
    return subprocess.Popen([rerun_executable(), "--save", str(path), "--bind", "127.0.0.1", "--port", str(free_port()),
                             proxy_url], stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL, start_new_session=True)


def _contact_rows(path, recording_id: str) -> int:
    """Rows of the contact force that ``path`` holds for ``recording_id`` so far (0 while it is being written)."""
    from rerun.chunk import RrdReader

    if not path.exists():
        return 0
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # no footer while the listener writes
            ids = [e.recording_id for e in RrdReader(str(path)).recordings()]
            if recording_id not in ids:
                return 0
            return len(read_scalars(path, "/series/contact_force")[0])
    except Exception:  # a message half written
        return 0


def test_the_proxy_hands_the_viewer_the_whole_finished_run_in_fewer_chunks(tmp_path, monkeypatch):
    from trackviz import compact as compact_mod

    written: list[int] = []  # the chunks of each recording as the run streamed it (before trackviz.compact)
    real_compact = compact_mod.compact

    def counting_compact(path, *args):
        written.append(sum(compact_mod.chunk_counts(path).values()))
        return real_compact(path, *args)

    monkeypatch.setattr(compact_mod, "compact", counting_compact)
    viewer = Viewer.serve(web_port=free_port(), grpc_port=free_port())
    seen = tmp_path / "seen.rrd"
    lis = _listener(seen, viewer.grpc_url)
    try:
        with Panel(port=0, viewer=viewer, out_dir=tmp_path, waits=Waits(debounce_s=0.05), run_at_start=True) as p:
            assert p.wait_idle(180)
            r = p.runs[-1]
            assert r.status == "finished", (r.status, r.message)
            want = len(read_scalars(r.path, "/series/contact_force")[0])
            assert want == r.n_steps + 1
            _until(lambda: _contact_rows(seen, r.recording_id) == want, 60, "the listener to hold the whole run")
            assert written and r.extra["viewer_chunks"] < written[-1]
            _, f_file = read_scalars(r.path, "/series/contact_force")
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")  # the listener's file has no footer yet
                _, f_seen = read_scalars(seen, "/series/contact_force")
                name = properties(seen)["recording"]["name"]
            np.testing.assert_array_equal(f_seen, f_file)
            assert name == f"#{r.number} {r.name}"  # what the viewer shows at its top left
    finally:
        os.killpg(lis.pid, signal.SIGINT)
        try:
            lis.wait(timeout=10)
        except subprocess.TimeoutExpired:
            os.killpg(lis.pid, signal.SIGKILL)
        viewer.stop()
