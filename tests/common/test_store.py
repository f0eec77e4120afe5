"""The hospital supervisor's progress file (common.store)."""

import json

from common.store import ProgressStore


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


def test_a_file_left_by_a_supervisor_before_is_what_the_next_one_has(tmp_path):
    path = tmp_path / "progress.json"
    path.write_text(json.dumps({"queue": [2], "visited": [[0, 6.5]], "goal_id": 4}))
    store = ProgressStore(path)
    assert store.saved is None  # nothing read yet
    assert store.load() == {"queue": [2], "visited": [[0, 6.5]], "goal_id": 4}
    assert store.saved == {"queue": [2], "visited": [[0, 6.5]], "goal_id": 4}
    assert store.save({"queue": [], "visited": [[0, 6.5], [2, 9.0]], "goal_id": 5})
    assert json.loads(path.read_text())["queue"] == []
    assert store.saved == {"queue": [], "visited": [[0, 6.5], [2, 9.0]], "goal_id": 5}
    assert [p.name for p in tmp_path.iterdir()] == ["progress.json"]  # no partial file left


def test_a_missing_file_in_a_given_place_is_a_fresh_start_and_the_first_save_makes_it(tmp_path):
    path = tmp_path / "progress.json"
    store = ProgressStore(path)
    assert store.load() is None and store.saved is None
    assert not path.exists()
    assert store.save({})  # an empty progress differs from none at all
    assert json.loads(path.read_text()) == {}
