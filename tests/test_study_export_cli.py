"""``facsim export`` run as a researcher runs it (a subprocess): a database that does not exist is refused and
not created, an output folder that cannot be made is one line and exit status 2, and the folders it makes
follow the umask."""

from __future__ import annotations

import os
import sqlite3
import stat
import subprocess
import sys
from pathlib import Path

import pytest

from study.store import Store

REPO = Path(__file__).resolve().parents[1]


def export(*args, cwd=None, umask=-1) -> subprocess.CompletedProcess:
    env = dict(os.environ, PYTHONPATH=str(REPO))  # this checkout's code, whatever the working folder
    return subprocess.run([sys.executable, "-m", "facsim", "export", *map(str, args)], capture_output=True,
                          text=True, timeout=120, cwd=cwd, env=env, umask=umask)


def one_line_error(result) -> str:
    assert result.returncode == 2, (result.returncode, result.stdout, result.stderr)
    text = result.stderr.strip()
    assert "\n" not in text and text.startswith("facsim: error: "), text
    return text


@pytest.fixture
def db(tmp_path) -> str:
    """A study store with no sessions yet."""
    url = f"sqlite:///{tmp_path / 'study.db'}"
    Store(url).close()
    return url


def test_a_database_that_does_not_exist_is_refused_and_not_created(tmp_path):
    text = one_line_error(export("--db", "sqlite:///no-such.db", "-o", "out", cwd=tmp_path))
    assert "sqlite:///no-such.db" in text and "'no-such.db' does not exist" in text
    assert list(tmp_path.iterdir()) == []


def test_a_database_without_facsim_tables_is_refused_and_left_as_it_was(tmp_path):
    other = tmp_path / "other.db"
    with sqlite3.connect(other) as conn:
        conn.execute("CREATE TABLE notes (text TEXT)")
    before = other.read_bytes()
    text = one_line_error(export("--db", f"sqlite:///{other}", "-o", tmp_path / "out"))
    assert str(other) in text and "holds no facsim tables" in text
    assert other.read_bytes() == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["other.db"]


def test_an_output_folder_under_a_file_is_one_line(db, tmp_path):
    blocker = tmp_path / "file.txt"
    blocker.write_text("x")
    text = one_line_error(export("--db", db, "-o", blocker / "out"))
    assert f"cannot export to '{blocker / 'out'}'" in text and f"'{blocker}' is not a folder" in text
    assert "Traceback" not in text and blocker.read_text() == "x"


@pytest.mark.skipif(os.geteuid() == 0, reason="root writes into a read-only folder")
def test_an_unwritable_output_folder_is_one_line(db, tmp_path):
    locked = tmp_path / "locked"
    locked.mkdir()
    locked.chmod(0o555)
    try:
        text = one_line_error(export("--db", db, "-o", locked / "out"))
    finally:
        locked.chmod(0o755)
    assert f"cannot export to '{locked / 'out'}'" in text and "Permission denied" in text
    assert list(locked.iterdir()) == []


@pytest.mark.parametrize("umask, mode", [(0o022, 0o755), (0o027, 0o750)])
def test_the_export_folders_follow_the_umask(db, tmp_path, umask, mode):
    out = tmp_path / "export"
    result = export("--db", db, "-o", out, umask=umask)
    assert result.returncode == 0, result.stderr
    for folder in (out, out / "data", out / "raw_data"):
        assert stat.S_IMODE(folder.stat().st_mode) == mode, folder


def test_a_postgresql_database_without_facsim_tables_is_refused_and_left_empty(pg_db, tmp_path):
    from sqlalchemy import create_engine, inspect

    text = one_line_error(export("--db", pg_db, "-o", tmp_path / "out"))
    assert "holds no facsim tables" in text and "Traceback" not in text
    engine = create_engine(pg_db.replace("postgresql://", "postgresql+psycopg://", 1))
    try:
        with engine.connect() as conn:
            assert inspect(conn).get_table_names() == []
    finally:
        engine.dispose()
    assert list(tmp_path.iterdir()) == []
