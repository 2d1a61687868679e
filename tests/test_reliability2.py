"""Nothing lost, crashed or opened by mistake: the second round (issue 24). One test, or more, per item.

Signal tests use real subprocesses; they wait for a condition with a timeout, never a fixed sleep.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from conftest import old_output_set

from trackviz.atomic import OutputSet
from trackviz.cli import main
from trackviz.recorder import is_partial

BIN = Path(sys.executable).parent
TRACKVIZ = str(BIN / "trackviz")
ENV = {**os.environ, "PYTHONUNBUFFERED": "1"}


def partials(folder: Path) -> list[Path]:
    return [p for p in folder.iterdir() if is_partial(p) or ".partial." in p.name]


def wait_for(condition, timeout: float, proc: subprocess.Popen | None = None, poll: float = 0.005) -> bool:
    t_end = time.monotonic() + timeout
    while not condition():
        if proc is not None and proc.poll() is not None:
            return False
        if time.monotonic() > t_end:
            return False
        time.sleep(poll)
    return True


# --- 1. receptance writes its CSV, PNG and .rrd as one set -------------------------------------------------------
def test_an_output_set_is_replaced_whole_or_not_at_all(tmp_path):
    old = old_output_set(tmp_path, "s")
    with pytest.raises(KeyboardInterrupt), OutputSet() as files:
        for n in ("csv", "png"):
            files.add(tmp_path / f"s.{n}").tmp.write_text(f"new {n}")
        raise KeyboardInterrupt  # before the .rrd is complete
    assert all(p.read_text() == f"old {n}" for n, p in old.items()) and not partials(tmp_path)
    with OutputSet() as files:
        for n in ("csv", "png", "rrd"):
            files.add(tmp_path / f"s.{n}").tmp.write_text(f"new {n}")
    assert all(p.read_text() == f"new {n}" for n, p in old.items()) and not partials(tmp_path)
    assert all(f.existed for f in files.files)


def test_a_signal_while_receptance_writes_leaves_the_earlier_set(tmp_path):
    """SIGTERM the moment the recording exists under its temporary name (the CSV and PNG are complete
    by then): the CSV, PNG and .rrd are the earlier run's, all three, and no temporary file is left."""
    old = old_output_set(tmp_path, "r")
    proc = subprocess.Popen([TRACKVIZ, "receptance", "--points", "40", "--out-dir", str(tmp_path), "--name", "r"],
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True, env=ENV)
    try:
        assert wait_for(lambda: [p for p in partials(tmp_path) if p.suffix == ".rrd"], 240, proc), proc.communicate()[1]
        proc.send_signal(signal.SIGTERM)
        _, err = proc.communicate(timeout=60)
    finally:
        proc.kill()
    assert proc.returncode == 130, err
    assert {n: p.read_bytes()[:8] for n, p in old.items()} == {n: f"old {n}".encode() for n in old}
    assert not partials(tmp_path)


def test_a_finished_receptance_replaces_the_whole_set(tmp_path, capsys):
    old = old_output_set(tmp_path, "r")
    assert main(["receptance", "--points", "20", "--out-dir", str(tmp_path), "--name", "r"]) == 0
    out = capsys.readouterr().out
    assert all(p.read_bytes()[:4] != b"old " for p in old.values())
    assert out.count("replaced the earlier") == 3 and not partials(tmp_path)
