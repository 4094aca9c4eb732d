"""A file written through domain.atomic_file is the old one or the new one, never a torn mix."""

import json

import pytest

from domain.atomic_file import replace_atomically, write_json_atomically


def test_a_write_that_fails_halfway_leaves_the_previous_file_and_no_temporary(tmp_path):
    path = tmp_path / "checkpoint.pt"
    write_json_atomically(path, {"episode": 1})

    def crash_midway(tmp):
        tmp.write_text('{"episode": 2, "half')
        raise KeyboardInterrupt  # a Ctrl-C mid-write

    with pytest.raises(KeyboardInterrupt):
        replace_atomically(path, crash_midway)
    assert json.loads(path.read_text()) == {"episode": 1}
    assert [p.name for p in tmp_path.iterdir()] == ["checkpoint.pt"]


def test_a_completed_write_replaces_the_file(tmp_path):
    path = tmp_path / "done.json"
    write_json_atomically(path, {"a": 1})
    write_json_atomically(path, {"a": 2})
    assert json.loads(path.read_text()) == {"a": 2}
    assert [p.name for p in tmp_path.iterdir()] == ["done.json"]
