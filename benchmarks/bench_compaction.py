"""Compaction of the recordings (trackviz.compact): chunks and bytes as written and compacted, and its time.

    .venv/bin/python benchmarks/bench_compaction.py [--out DIR] [--only default,joint,compare,study]

Runs the four commands the open times are measured on (``trackviz run``; ``run koro-joint --speed 150 --gap 14``;
``compare``; ``study``) in this process, keeps a copy of each recording as written (before the compaction) and
prints, per recording: its chunks (the recording's, from the footer, and the blueprint's; ``rerun rrd stats``
counts both), its size before and after, the compaction's time and its ratio to the rest of the time the recording
was open (from the stream's creation to the end of its close: the run and its logging) and to the rest of the
command (a study's runs are computed before its recording is opened), measured in the same run.
"""

from __future__ import annotations

import argparse
import contextlib
import io
import shutil
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from rerun.chunk import RrdReader  # noqa: E402

import trackviz.compact as C  # noqa: E402
import trackviz.recorder as R  # noqa: E402
from trackviz.cli import main as cli  # noqa: E402

COMMANDS = {
    "default": ["run"],
    "joint": ["run", "koro-joint", "--speed", "150", "--gap", "14"],
    "compare": ["compare"],
    "study": ["study"],
}


def _blueprint_chunks(path: Path) -> int:
    r = RrdReader(str(path))
    return sum(len(r.stream(store=b).to_chunks()) for b in r.blueprints())


def _measure(name: str, argv: list[str], out: Path) -> dict[str, float]:
    seen: dict[str, float] = {}
    raw = out / f"{name}.written.rrd"
    real_compact, real_init, real_close = C.compact, R.RecordingFile.__init__, R.RecordingFile._close

    def compact(p, *args):
        shutil.copyfile(p, raw)
        t = time.perf_counter()
        try:
            return real_compact(p, *args)
        finally:
            seen["compact_s"] = time.perf_counter() - t

    def init(self, *a, **k):
        self._bench_t0 = time.perf_counter()
        real_init(self, *a, **k)

    def close(self):
        try:
            return real_close(self)
        finally:
            seen["open_s"] = time.perf_counter() - self._bench_t0

    C.compact, R.RecordingFile.__init__, R.RecordingFile._close = compact, init, close
    final = out / f"{name}.rrd"
    try:
        with contextlib.redirect_stdout(io.StringIO()):
            t = time.perf_counter()
            rc = cli([*argv, "-q", "-o", str(final)] if argv[0] == "run" else
                     [*argv, "-o", str(final)] if argv[0] == "compare" else [*argv, "--out-dir", str(out / name)])
            seen["command_s"] = time.perf_counter() - t
    finally:
        C.compact, R.RecordingFile.__init__, R.RecordingFile._close = real_compact, real_init, real_close
    if rc != 0:
        raise SystemExit(f"{name}: the command failed ({rc})")
    if not final.exists():
        final = next((out / name).glob("*.rrd"))
    for tag, p in (("before", raw), ("after", final)):
        seen[f"{tag}_chunks"] = sum(C.chunk_counts(p).values())
        seen[f"{tag}_bp"] = _blueprint_chunks(p)
        seen[f"{tag}_mb"] = p.stat().st_size / 1e6
    return seen


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=None, help="keep the recordings here (default: a temporary folder)")
    ap.add_argument("--only", default=",".join(COMMANDS), help="which of " + ", ".join(COMMANDS))
    a = ap.parse_args()
    out = a.out or Path(tempfile.mkdtemp(prefix="bench-compaction-"))
    out.mkdir(parents=True, exist_ok=True)
    print(f"{'recording':10} {'chunks written -> compacted (+ blueprint)':42} {'MB written -> compacted':24} "
          f"{'compaction':>10} {'recording open':>14} {'ratio':>6} {'command':>8} {'ratio':>6}")
    for name in a.only.split(","):
        m = _measure(name, COMMANDS[name], out)
        chunks = f"{m['before_chunks']:.0f} -> {m['after_chunks']:.0f} (+ {m['after_bp']:.0f})"
        size = f"{m['before_mb']:.2f} -> {m['after_mb']:.2f} ({100 * (m['after_mb'] / m['before_mb'] - 1):+.1f} %)"
        print(f"{name:10} {chunks:42} {size:24} {m['compact_s']:9.3f}s {m['open_s']:13.2f}s "
              f"{m['compact_s'] / (m['open_s'] - m['compact_s']):6.3f} {m['command_s']:7.2f}s "
              f"{m['compact_s'] / (m['command_s'] - m['compact_s']):6.3f}", flush=True)
    print(f"files in {out}")


if __name__ == "__main__":
    main()
