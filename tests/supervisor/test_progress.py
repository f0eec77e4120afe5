"""The hospital supervisor's progress file (services.supervisor.progress)."""

import json

from services.supervisor.progress import ProgressStore


def test_the_progress_is_written_when_it_changes_and_read_back(tmp_path):
    path = tmp_path / "progress.json"
    store = ProgressStore(path)
    assert store.load() is None  # no file yet: start afresh
    assert store.save({"queue": [3, 1], "visits": 0})
    mtime = path.stat().st_mtime_ns
    assert not store.save({"queue": [3, 1], "visits": 0})  # the same: not written again
    assert path.stat().st_mtime_ns == mtime
    assert store.save({"queue": [1], "visits": 1})
    assert json.loads(path.read_text()) == {"queue": [1], "visits": 1}
    resumed = ProgressStore(path)
    assert resumed.load() == {"queue": [1], "visits": 1}
    assert not resumed.save({"queue": [1], "visits": 1})  # what it found is what it has


def test_without_a_file_nothing_is_kept(tmp_path):
    store = ProgressStore(None)
    assert store.load() is None
    assert not store.save({"queue": [0]})
    assert list(tmp_path.iterdir()) == []
