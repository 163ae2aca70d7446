"""The API process's cache of stored bytes (backend/media.py BlobCache) and the media
route's ETag."""

from __future__ import annotations

import pytest

from backend.media import BlobCache, MediaStore


def _put(store: MediaStore, data: bytes) -> str:
    return store.put_bytes(data).sha256


def test_cache_serves_stored_bytes_and_evicts_least_recently_used(tmp_path):
    store = MediaStore(tmp_path / "media")
    a, b, c = (_put(store, bytes([k]) * 400) for k in (1, 2, 3))
    cache = BlobCache(max_bytes=1000)
    assert cache.get(store, a) == b"\x01" * 400
    assert cache.get(store, b) == b"\x02" * 400
    assert cache.get(store, a) == b"\x01" * 400  # a is now the most recent
    store.path_for(a).unlink()  # a hit must not touch the disk
    assert cache.get(store, a) == b"\x01" * 400
    assert cache.get(store, c) == b"\x03" * 400  # 1,200 bytes > 1,000: b goes
    assert list(cache._items) == [a, c]
    assert cache._size == 800


def test_cache_leaves_large_files_to_streaming_and_reports_missing_ones(tmp_path):
    store = MediaStore(tmp_path / "media")
    big = _put(store, b"x" * 5000)
    cache = BlobCache(max_bytes=10_000, max_item_bytes=4096)
    assert cache.get(store, big) is None
    assert cache._size == 0
    with pytest.raises(FileNotFoundError):
        cache.get(store, "0" * 64)
