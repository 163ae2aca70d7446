"""Temporary upload files of killed writers are removed at start-up (backend/media.py)."""

from __future__ import annotations

import os
import subprocess
import sys
import time

from backend.media import _HOST, MediaStore


def _leftover(store: MediaStore, name: str, *, age_s: float = 0.0):
    d = store.tmp_dir / name
    d.mkdir(parents=True)
    (d / "capture.mkv").write_bytes(b"\x1a\x45\xdf\xa3 half an upload")
    if age_s:
        old = time.time() - age_s
        os.utime(d, (old, old))
    return d


def test_dead_writers_leftovers_go_live_writers_and_recent_foreign_ones_stay(tmp_path):
    store = MediaStore(tmp_path / "media")
    dead = subprocess.run(
        [sys.executable, "-c", "import os; print(os.getpid())"],
        capture_output=True,
        text=True,
        check=True,
    )
    dead_dir = _leftover(store, f"{_HOST}-{int(dead.stdout)}-ab12")
    live_dir = _leftover(store, f"{_HOST}-{os.getpid()}-cd34")
    foreign_new = _leftover(store, "otherhost-1-ef56")
    foreign_old = _leftover(store, "otherhost-2-0789", age_s=2 * 24 * 3600)

    assert store.remove_orphaned_temp() == 2

    assert not dead_dir.exists() and not foreign_old.exists()
    assert live_dir.exists() and foreign_new.exists()


def test_a_writer_names_its_directory_by_host_and_process(tmp_path):
    store = MediaStore(tmp_path / "media")
    with store.writer(name="capture.mkv") as w:
        assert w.tmp_path.parent.name.startswith(f"{_HOST}-{os.getpid()}-")
        assert store.remove_orphaned_temp() == 0  # our own upload in progress stays
        w.write(b"data")
        w.abort()
