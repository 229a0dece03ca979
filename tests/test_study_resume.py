"""Nothing is lost: a tab closed and opened again, a browser offline while its participant answers, and the
server killed with ``kill -9`` mid-session and started again on the same database. Real Chromium, the real
server, real clicks."""

from __future__ import annotations

import pytest


@pytest.fixture(scope="module")
def study(chromium, web_client, make_study):
    return make_study("rich")


@pytest.fixture(scope="module")
def server(study, serve):
    return serve.study(study)


@pytest.fixture
def context(browser):
    context = browser.new_context(viewport={"width": 1000, "height": 700})
    yield context
    context.close()


@pytest.fixture
def open_study(new_page, hooks):
    """``open_study(context, server)``: a new page of ``context`` on the server's study, once the client runs:
    ``(page, its console, the client's state)``."""

    def open_(context, server):
        page, console = new_page(context=context)
        page.goto(server.url + "/study")
        return page, console, hooks.wait_state(page, "running")

    return open_


def trial_nodes(h):
    return [n["index"] for n in h["nodes"] if n["kind"] == "trial"]


def wait_outbox_empty(page, timeout=30.0):
    page.wait_for_function("() => window.facsim.outboxSize() === 0", timeout=timeout * 1000)


@pytest.fixture
def check_complete(hooks, check_declared):
    """``check_complete(server, page)``: the session done, every expected record stored once with its declared
    fields, nothing left in the browser; returns the client's state and the stored rows."""

    def check(server, page):
        h = hooks.wait_done(page)
        assert h["state"] == "complete" and h["outbox"] == 0 and h["rejected"] == []
        assert page.text_content("#facsim-code") == "FACSIM-TEST-1"
        rows = server.stored(h["session"])
        assert [n for n, _, _ in rows] == server.expected_nodes(h["session"])  # every record, none twice
        for n, kind, data in rows:
            check_declared(kind, data, f"node {n} ({kind})")
        assert server.session_row(h["session"])["status"] == "complete"
        return h, rows

    return check


def test_a_closed_tab_resumes_at_the_first_unrecorded_node(server, context, hooks, open_study, check_complete):
    page, console, h = open_study(context, server)
    trials = trial_nodes(h)
    first = hooks.driver(page)
    first.until(trials[1])
    wait_outbox_empty(page)
    context.set_offline(True)  # the next answer cannot leave the browser before the tab is closed
    first.until(trials[1] + 1)
    h = hooks.read(page)
    assert trials[1] in h["recorded"] and trials[1] not in h["acknowledged"] and h["outbox"] == 1
    session = h["session"]
    page.close()
    assert trials[1] not in [n for n, _, _ in server.stored(session)]
    context.set_offline(False)

    page, console2, h = open_study(context, server)
    assert h["session"] == session
    assert h["start"] == trials[1] + 1  # neither stored nor waiting: the first node still to do
    rerun = [n["index"] for n in h["nodes"] if n["rerun"]]
    assert h["ran"][:len(rerun)] == rerun and h["ran"][len(rerun)] == h["start"]  # fullscreen, preload again
    wait_outbox_empty(page)  # the answer left behind in the closed tab arrives
    assert trials[1] in [n for n, _, _ in server.stored(session)]
    second = hooks.driver(page)
    second.finish()
    h, rows = check_complete(server, page)
    answered = {**first.answers, **second.answers}
    for n, kind, data in rows:
        if kind == "trial":
            assert data["choice"] == answered[n]["choice"]
    assert console.errors == [] and console2.errors == []


def test_answers_given_offline_arrive_when_the_browser_is_back_online(server, context, hooks, open_study,
                                                                     check_complete):
    context.clock.install()  # the page's timers on a clock the test can run forward; meanwhile it keeps time
    page, console, h = open_study(context, server)
    trials = trial_nodes(h)
    driver = hooks.driver(page, choose=lambda node: 1)
    driver.until(trials[0])
    wait_outbox_empty(page)
    session = h["session"]
    before = {n for n, _, _ in server.stored(session)}
    context.set_offline(True)
    driver.finish()  # every trial, the break and the end, answered offline
    h = hooks.wait_state(page, "saving")
    assert h["outbox"] >= len(trials) + 2  # the trials, the instructions after the practice, the break
    assert page.is_visible("#facsim-status") and "offline" in page.text_content("#facsim-status")
    assert "Saving your answers" in page.text_content("#facsim-screen")
    # half a minute offline on the page's clock, its timers fired as they fall due: the outbox retries (its
    # backoff doubles from 1 s to 15 s) and gets nowhere
    with page.expect_event("requestfailed", lambda r: r.url.endswith("/records"), timeout=10_000):
        page.clock.run_for(30_000)
    assert {n for n, _, _ in server.stored(session)} == before  # nothing got through
    assert hooks.read(page)["state"] == "saving"
    context.set_offline(False)
    h, rows = check_complete(server, page)
    assert {n for n, _, _ in rows} - before == set(h["acknowledged"]) - before
    for n, kind, data in rows:
        if kind == "trial":
            assert data["choice"] == 1 and data["onset"] is not None
    assert console.errors == []


def test_a_server_killed_mid_session_loses_no_acknowledged_record(study, serve, context, hooks, open_study,
                                                                  check_complete):
    server = serve.study(study)
    try:
        page, console, h = open_study(context, server)
        trials = trial_nodes(h)
        session = h["session"]
        driver = hooks.driver(page)
        driver.until(trials[1])
        server.kill()  # kill -9 at once: records may be on their way
        acknowledged = set(hooks.read(page)["acknowledged"])
        assert acknowledged
        driver.until(trials[1] + 1)  # one more trial while the server is down
        h = hooks.read(page)
        assert h["outbox"] >= 1 and trials[1] in h["recorded"] and trials[1] not in h["acknowledged"]

        server.start()  # the same port and database
        kept = [n for n, _, _ in server.stored(session)]
        assert acknowledged <= set(kept)  # every acknowledged record survived the kill
        assert len(kept) == len(set(kept))

        page.reload()  # the participant comes back too
        h = hooks.wait_state(page, "running")
        assert h["session"] == session and h["start"] == trials[1] + 1
        wait_outbox_empty(page)
        hooks.driver(page).finish()
        check_complete(server, page)
        assert console.errors == []
    finally:
        server.stop()


def test_a_server_down_while_the_pictures_load_is_waited_for(study, serve, context, hooks, open_study,
                                                             check_complete):
    """``kill -9`` as the participant reaches the preload screen: the page says it is waiting, retries the
    pictures with backoff and goes on by itself once the server is back; nobody reloads."""
    server = serve.study(study)
    try:
        page, console, h = open_study(context, server)
        preload = next(n["index"] for n in h["nodes"] if n["kind"] == "preload")
        driver = hooks.driver(page)
        driver.until(preload - 1)
        server.kill()
        driver.step(stop_at=preload)  # the screen before the pictures, answered with the server down
        page.wait_for_function("(i) => window.facsim.node === i", arg=preload, timeout=20_000)
        page.wait_for_function("() => document.body.innerText.includes('Waiting for the study server')",
                               timeout=20_000)
        assert "reload" not in page.inner_text("body").lower()
        assert hooks.read(page)["state"] == "running"
        server.start()  # the same port and database
        page.wait_for_function("(i) => window.facsim.node > i", arg=preload, timeout=60_000)
        assert "reload" not in page.inner_text("body").lower()
        hooks.driver(page).finish()
        check_complete(server, page)
        assert console.errors == []
    finally:
        server.stop()
