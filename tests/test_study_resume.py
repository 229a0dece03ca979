"""Nothing is lost: a tab closed and opened again, a browser offline while its participant answers, and the
server killed with ``kill -9`` mid-session and started again on the same database. Real Chromium, the real
server, real clicks."""

from __future__ import annotations

import time

import pytest

from .client_js import check_declared
from .study_browser import browser  # noqa: F401 - a fixture
from .study_browser import (RICH, Console, Driver, StudyServer, expected_nodes, hooks, make_study, require_browser,
                            session_row, stored, wait_done, wait_state)


@pytest.fixture(scope="module")
def study(tmp_path_factory):
    require_browser()
    return make_study(tmp_path_factory.mktemp("rich"), RICH)


@pytest.fixture(scope="module")
def server(study, tmp_path_factory):
    with StudyServer(study, tmp_path_factory.mktemp("resume-db") / "study.db") as running:
        yield running


@pytest.fixture
def context(browser):
    context = browser.new_context(viewport={"width": 1000, "height": 700})
    yield context
    context.close()


def open_study(context, server):
    page = context.new_page()
    console = Console(page)
    page.goto(server.url + "/study")
    return page, console, wait_state(page, "running")


def trial_nodes(h):
    return [n["index"] for n in h["nodes"] if n["kind"] == "trial"]


def wait_outbox_empty(page, timeout=30.0):
    page.wait_for_function("() => window.facsim.outboxSize() === 0", timeout=timeout * 1000)


def check_complete(server, page):
    h = wait_done(page)
    assert h["state"] == "complete" and h["outbox"] == 0 and h["rejected"] == []
    assert page.text_content("#facsim-code") == "FACSIM-TEST-1"
    rows = stored(server.db, h["session"])
    assert [n for n, _, _ in rows] == expected_nodes(server.db, h["session"])  # every record, none twice
    for n, kind, data in rows:
        check_declared(kind, data, f"node {n} ({kind})")
    assert session_row(server.db, h["session"])["status"] == "complete"
    return h, rows


def test_a_closed_tab_resumes_at_the_first_unrecorded_node(server, context):
    page, console, h = open_study(context, server)
    trials = trial_nodes(h)
    first = Driver(page)
    first.until(trials[1])
    wait_outbox_empty(page)
    context.set_offline(True)  # the next answer cannot leave the browser before the tab is closed
    first.until(trials[1] + 1)
    h = hooks(page)
    assert trials[1] in h["recorded"] and trials[1] not in h["acknowledged"] and h["outbox"] == 1
    session = h["session"]
    page.close()
    assert trials[1] not in [n for n, _, _ in stored(server.db, session)]
    context.set_offline(False)

    page, console2, h = open_study(context, server)
    assert h["session"] == session
    assert h["start"] == trials[1] + 1  # neither stored nor waiting: the first node still to do
    rerun = [n["index"] for n in h["nodes"] if n["rerun"]]
    assert h["ran"][:len(rerun)] == rerun and h["ran"][len(rerun)] == h["start"]  # fullscreen, preload again
    wait_outbox_empty(page)  # the answer left behind in the closed tab arrives
    assert trials[1] in [n for n, _, _ in stored(server.db, session)]
    second = Driver(page)
    second.finish()
    h, rows = check_complete(server, page)
    answered = {**first.answers, **second.answers}
    for n, kind, data in rows:
        if kind == "trial":
            assert data["choice"] == answered[n]["choice"]
    assert console.errors == [] and console2.errors == []


def test_answers_given_offline_arrive_when_the_browser_is_back_online(server, context):
    page, console, h = open_study(context, server)
    trials = trial_nodes(h)
    driver = Driver(page, choose=lambda node: 1)
    driver.until(trials[0])
    wait_outbox_empty(page)
    session = h["session"]
    before = {n for n, _, _ in stored(server.db, session)}
    context.set_offline(True)
    offline_at = time.monotonic()
    driver.finish()  # every trial, the break and the end, answered offline
    h = wait_state(page, "saving")
    assert h["outbox"] >= len(trials) + 2  # the trials, the instructions after the practice, the break
    assert page.is_visible("#facsim-status") and "offline" in page.text_content("#facsim-status")
    assert "Saving your answers" in page.text_content("#facsim-screen")
    time.sleep(max(0.0, 10.0 - (time.monotonic() - offline_at)))
    assert {n for n, _, _ in stored(server.db, session)} == before  # nothing got through
    assert hooks(page)["state"] == "saving"
    context.set_offline(False)
    h, rows = check_complete(server, page)
    assert {n for n, _, _ in rows} - before == set(h["acknowledged"]) - before
    for n, kind, data in rows:
        if kind == "trial":
            assert data["choice"] == 1 and data["onset"] is not None
    assert console.errors == []


def test_a_server_killed_mid_session_loses_no_acknowledged_record(study, tmp_path, context):
    server = StudyServer(study, tmp_path / "study.db").start()
    try:
        page, console, h = open_study(context, server)
        trials = trial_nodes(h)
        session = h["session"]
        driver = Driver(page)
        driver.until(trials[1])
        server.kill()  # kill -9 at once: records may be on their way
        acknowledged = set(hooks(page)["acknowledged"])
        assert acknowledged
        driver.until(trials[1] + 1)  # one more trial while the server is down
        h = hooks(page)
        assert h["outbox"] >= 1 and trials[1] in h["recorded"] and trials[1] not in h["acknowledged"]

        server.start()  # the same port and database
        kept = [n for n, _, _ in stored(server.db, session)]
        assert acknowledged <= set(kept)  # every acknowledged record survived the kill
        assert len(kept) == len(set(kept))

        page.reload()  # the participant comes back too
        h = wait_state(page, "running")
        assert h["session"] == session and h["start"] == trials[1] + 1
        wait_outbox_empty(page)
        Driver(page).finish()
        check_complete(server, page)
        assert console.errors == []
    finally:
        server.stop()
