"""The protocol as ``facsim serve`` loads it (:mod:`study.checked`): checked in full once per file, then parsed;
the same model and hash either way; a changed file is checked in full again."""

from __future__ import annotations

import pytest

from stimuli.protocol import ProtocolError, load_protocol
from study import checked


def test_a_protocol_is_checked_in_full_once_then_parsed(make_study, tmp_path, monkeypatch):
    path = tmp_path / "protocol.toml"
    path.write_text(make_study().protocol.read_text())
    full = []
    monkeypatch.setattr(checked, "load_protocol", lambda p: full.append(p) or load_protocol(p))
    first = checked.load_checked(path, tmp_path / "cache")
    again = checked.load_checked(path, tmp_path / "cache")
    assert full == [path] and (tmp_path / "cache" / checked.NOTES_NAME).is_file()
    assert again.hash == first.hash == load_protocol(path).hash and again.model == first.model
    assert again.name == first.name and again.path == path
    path.write_text(path.read_text().replace('title = "Study test"', 'title = "Study test, again"'))
    changed = checked.load_checked(path, tmp_path / "cache")
    assert len(full) == 2 and changed.hash != first.hash
    path.write_text(path.read_text() + "\n[nonsense]\nx = 1\n")
    with pytest.raises(ProtocolError):
        checked.load_checked(path, tmp_path / "cache")
