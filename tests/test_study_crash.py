"""The robot's crash run: real Chromium clicks through a tiny study while the server is killed with ``kill -9``
as the pictures load, between trials, and at the end screen, then started again on the same database (SQLite
and PostgreSQL). Nobody reloads the page: it waits, resends and finishes by itself, and the database holds
every expected record exactly once, the session complete."""

from __future__ import annotations

import pytest

CODE = "FACSIMOK"  # tests/studies/basic.toml's completion code


@pytest.fixture(scope="module")
def study(chromium, web_client, make_study):
    return make_study("basic")


@pytest.fixture(params=["sqlite", "postgresql"])
def server(request, study, serve, tmp_path):
    db = request.getfixturevalue("pg_db") if request.param == "postgresql" else f"sqlite:///{tmp_path / 'crash.db'}"
    server = serve.shared(study, db)
    yield server
    server.stop()


def kill_during_preload(server, page, driver, h):
    preload = next(n["index"] for n in h["nodes"] if n["kind"] == "preload")
    driver.until(preload - 1)
    server.kill()
    driver.step(stop_at=preload)  # the screen before the pictures, answered with the server down
    page.wait_for_function("(i) => window.facsim.node === i", arg=preload, timeout=20_000)
    server.start()
    page.wait_for_function("(i) => window.facsim.node > i", arg=preload, timeout=60_000)


def kill_during_trials(server, page, driver, h):
    trials = [n["index"] for n in h["nodes"] if n["kind"] == "trial"]
    driver.until(trials[1])
    server.kill()
    driver.until(trials[2] + 1)  # two more trials answered while it is down: they wait in the outbox
    assert page.evaluate("() => window.facsim.outboxSize()") >= 1
    server.start()


def kill_at_the_end_screen(server, page, driver, h):
    last = max(n["index"] for n in h["nodes"] if n["record"])
    driver.until(last)
    server.kill()
    driver.finish()  # the last answer, then the end screen with nobody to take it
    page.wait_for_function("() => window.facsim.state === 'saving'", timeout=20_000)
    server.start()


@pytest.mark.parametrize("crash", [kill_during_preload, kill_during_trials, kill_at_the_end_screen],
                         ids=["preload", "trials", "end"])
def test_a_killed_server_loses_and_duplicates_nothing(server, crash, new_page, hooks):
    page, console = new_page()
    page.goto(server.url + "/study?participant=crash-" + crash.__name__)
    h = hooks.wait_state(page, "running")
    driver = hooks.driver(page)
    crash(server, page, driver, h)
    assert "reload" not in page.inner_text("body").lower()
    driver.finish()
    h = hooks.wait_done(page)
    assert h["state"] == "complete" and h["outbox"] == 0 and h["rejected"] == []
    assert page.text_content("#facsim-code") == CODE
    stored = [n for (n,) in server.query("SELECT node_index FROM records WHERE session_id = :s ORDER BY node_index",
                                         s=h["session"])]
    assert stored == [n["index"] for n in h["nodes"] if n["record"]]  # every record, none twice
    assert server.query("SELECT status FROM sessions WHERE id = :s", s=h["session"]) == [("complete",)]
    assert console.errors == []
