"""The shared atomic write: a reader sees the old file or the whole new one; a failure leaves no trace."""

from __future__ import annotations

import errno

import pytest

from stimuli.errors import OutputError
from stimuli.output.files import write_atomically


def test_the_new_bytes_replace_the_old_and_no_temporary_is_left(tmp_path):
    path = tmp_path / "a.txt"
    path.write_text("old")
    assert write_atomically(path, lambda tmp: tmp.write_text("new"), fsync=True) == path
    assert path.read_text() == "new"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.txt"]


def test_a_failed_write_keeps_the_old_file_and_names_it(tmp_path):
    path = tmp_path / "a.txt"
    path.write_text("old")

    def full(tmp):
        tmp.write_text("half")
        raise OSError(errno.ENOSPC, "No space left on device")

    with pytest.raises(OutputError, match=r"cannot write the thing '.*a\.txt': No space left on device; note"):
        write_atomically(path, full, what="the thing ", note="; note")
    assert path.read_text() == "old"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.txt"]


def test_other_errors_pass_through_and_leave_nothing(tmp_path):
    path = tmp_path / "b.bin"

    def interrupted(tmp):
        tmp.write_bytes(b"x")
        raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        write_atomically(path, interrupted)
    assert list(tmp_path.iterdir()) == []
