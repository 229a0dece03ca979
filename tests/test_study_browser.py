"""Whole study sessions in real Chromium against the real server and a real rendered stimulus set: simulated
participants (``?simulate=data-only`` and ``?simulate=visual``, with faces shown until the answer, briefly then
masked, briefly then blanked), a participant who clicks through everything, one who declines consent, one whose
window is too small, and the lab prompt. Every expected record must be in the database, once."""

from __future__ import annotations

import pytest

TRIAL_KEYS = {"choice", "rt", "rt_apex", "onset", "apex_onset", "offset", "duration", "frame_interval",
              "frames_presented", "frames_dropped", "frames_repeated", "timing_source", "ratings", "free_text",
              "fullscreen_exits", "simulated"}


@pytest.fixture(scope="module")
def rich(chromium, web_client, make_study, serve):
    return serve.study(make_study("rich"))


@pytest.fixture(scope="module")
def timed(chromium, web_client, make_study, serve):
    return serve.study(make_study("timed"))


@pytest.fixture(scope="module")
def brief(chromium, web_client, make_study, serve):
    return serve.study(make_study("brief"))


@pytest.fixture(scope="module")
def lab(chromium, web_client, make_study, serve):
    return serve.study(make_study("lab"))


def plan_of(server, session):
    return {n["index"]: n for n in server.session_row(session)["plan"]}


def check_complete(server, h, check_declared):
    """Every expected record stored exactly once, each with the fields its node builder declares, the session
    complete, nothing left in the browser."""
    assert h["state"] == "complete", h
    assert h["outbox"] == 0 and h["rejected"] == []
    rows = server.stored(h["session"])
    nodes = [n for n, _, _ in rows]
    assert nodes == server.expected_nodes(h["session"])  # all of them, none twice
    for n, kind, data in rows:
        check_declared(kind, data, f"node {n} ({kind})")
    assert server.session_row(h["session"])["status"] == "complete"
    return {n: (kind, data) for n, kind, data in rows}


def test_a_data_only_simulation_stores_every_record(rich, new_page, hooks, check_declared):
    page, console = new_page()
    page.goto(rich.url + "/study?simulate=data-only")
    h = hooks.wait_done(page)
    records = check_complete(rich, h, check_declared)
    plan = plan_of(rich, h["session"])
    assert h["code"] == "FACSIM-TEST-1" and page.text_content("#facsim-code") == "FACSIM-TEST-1"
    kinds = [kind for kind, _ in records.values()]
    assert kinds == ["consent", "browser-check", "fullscreen", "instructions", "demographics", "trial",
                     "instructions", "trial", "trial", "break", "trial"]
    by_kind = {kind: data for kind, data in records.values()}
    assert by_kind["consent"] == {"consent": True}
    assert by_kind["fullscreen"] == {"fullscreen": False}  # simulated participants cannot make the gesture
    assert by_kind["browser-check"]["passed"] is True and by_kind["browser-check"]["width"] >= 800
    assert set(by_kind["demographics"]["responses"]) == {"age", "gender"}
    trials = {n: data for n, (kind, data) in records.items() if kind == "trial"}
    for n, data in trials.items():
        assert set(data) == TRIAL_KEYS and data["simulated"] is True
        assert 0 <= data["choice"] < len(plan[n]["choices"]) and data["rt"] > 0
        rating = data["ratings"]["intensity"]
        assert rating["start"] == plan[n]["ratings"][0]["start"] and 0 <= rating["value"] <= 100
        assert data["onset"] is None  # nothing is drawn in data-only mode
    assert console.errors == []


def test_a_visual_simulation_measures_each_brief_face(timed, new_page, hooks, check_declared):
    page, console = new_page()
    page.goto(timed.url + "/study?simulate=visual")
    h = hooks.wait_done(page, timeout=90)
    records = check_complete(timed, h, check_declared)
    plan = plan_of(timed, h["session"])
    assert [kind for kind, _ in records.values()] == ["consent", "instructions", "trial", "trial"]
    assert h["code"] == "" and page.locator("#facsim-code").count() == 0
    for n, (kind, data) in records.items():
        if kind != "trial":
            continue
        assert set(data) == TRIAL_KEYS and data["simulated"] is True
        frame = data["frame_interval"]
        assert 4 < frame < 50
        # the face for 150 ms, measured from the frame it appeared in to the frame the mask replaced it
        assert data["offset"] > data["onset"] > 0
        assert data["duration"] == pytest.approx(data["offset"] - data["onset"], abs=0.01)
        assert 150 - frame / 2 - 1 <= data["duration"] <= 150 + 250, data
        assert data["rt"] >= data["duration"] - 1  # the buttons come with the mask
        assert 0 <= data["choice"] < len(plan[n]["choices"])
        confidence = data["ratings"]["confidence"]
        points = plan[n]["ratings"][0]["points"]  # a Likert value is the point chosen, 1..points
        assert 1 <= confidence["value"] <= points and confidence["start"] is None and confidence["moved"] is None
        assert isinstance(data["free_text"], str)
    assert console.errors == []


def test_a_face_shown_briefly_then_blanked_is_timed(brief, new_page, hooks, check_declared):
    page, console = new_page()
    page.goto(brief.url + "/study?simulate=visual")
    records = check_complete(brief, hooks.wait_done(page), check_declared)
    trials = [data for kind, data in records.values() if kind == "trial"]
    assert len(trials) == 4
    for data in trials:
        frame = data["frame_interval"]
        # taken off after 100 ms (by frame count) while the buttons stay: never shorter than asked, less
        # than half a frame; longer only when frames come late (a loaded machine), and then as measured
        assert 100 - frame / 2 - 1 <= data["duration"] <= 100 + 250, data
        assert data["rt"] > data["duration"] and data["choice"] in (0, 1)
    assert console.errors == []


def test_a_participant_clicks_through_the_whole_study(rich, new_page, hooks, check_declared):
    page, console = new_page(800, 600)
    page.goto(rich.url + "/study")
    hooks.wait_state(page, "running")
    last = lambda node: len(node["choices"]) - 1  # noqa: E731 - the rightmost button
    driver = hooks.driver(page, choose=last)
    nodes = {n["index"]: n for n in page.evaluate("() => window.facsim.nodes")}
    first_trial = min(i for i, n in nodes.items() if n["kind"] == "trial")
    driver.until(first_trial)
    assert page.evaluate("() => !!document.fullscreenElement")  # the button's click was a real gesture
    page.evaluate("() => document.exitFullscreen()")  # the participant leaves fullscreen during a trial
    driver.step()  # the face, after the fixation cross
    page.wait_for_selector("#jspsych-image-slider-response-response")
    assert page.is_disabled("#jspsych-image-slider-response-next")  # the slider must be moved first
    driver.finish()
    h = hooks.wait_done(page)
    assert page.text_content("#facsim-code") == "FACSIM-TEST-1"
    assert "Thank you for taking part" in page.text_content("#facsim-screen")
    records = check_complete(rich, h, check_declared)
    plan = plan_of(rich, h["session"])
    assert records[0] == ("consent", {"consent": True})
    kind, check = records[1]
    assert kind == "browser-check" and check["passed"] is True and (check["width"], check["height"]) == (800, 600)
    assert records[2] == ("fullscreen", {"fullscreen": True})
    demographics = [data for kind, data in records.values() if kind == "demographics"]
    assert demographics == [{"responses": {"age": 41, "gender": "woman"}}]
    trials = {n: data for n, (kind, data) in records.items() if kind == "trial"}
    assert len(trials) == 4
    for n, data in trials.items():
        assert set(data) == TRIAL_KEYS and data["simulated"] is False
        assert data["choice"] == driver.answers[n]["choice"] == len(plan[n]["choices"]) - 1
        assert data["rt"] > 0 and data["offset"] > data["onset"] > 0
        # rAF times are those of the start of the frame that draws the change: the face leaves in the frame
        # after the click, whose start may come a little before the click itself
        assert data["duration"] >= data["rt"] - data["frame_interval"] - 1
        rating = data["ratings"]["intensity"]
        assert rating["moved"] is True and rating["value"] == driver.answers[n]["sliders"][0]
        assert rating["start"] == plan[n]["ratings"][0]["start"] and rating["rt"] > 0
        assert data["fullscreen_exits"] == (1 if n == first_trial else 0)
    assert console.errors == []


def test_declining_consent_stores_the_consent_record_only(rich, new_page, hooks):
    page, console = new_page()
    page.goto(rich.url + "/study")
    hooks.wait_state(page, "running")
    hooks.driver(page, decline=True).finish()
    h = hooks.wait_done(page)
    assert h["state"] == "declined" and h["outbox"] == 0
    assert "You chose not to take part" in page.text_content("#facsim-screen")
    assert rich.stored(h["session"]) == [(0, "consent", {"consent": False})]
    assert rich.session_row(h["session"])["status"] == "declined"
    page.reload()  # coming back changes nothing
    h = hooks.wait_done(page)
    assert h["state"] == "declined" and "You chose not to take part" in page.text_content("#facsim-screen")
    assert len(rich.stored(h["session"])) == 1
    assert console.errors == []


def test_a_window_too_small_is_recorded_and_ends_the_study(rich, new_page, hooks, check_declared):
    page, console = new_page(640, 480)
    page.goto(rich.url + "/study")
    hooks.wait_state(page, "running")
    hooks.driver(page).finish()  # consent, then "I cannot make the window any larger"
    h = hooks.wait_done(page)
    assert h["state"] == "excluded"
    assert "needs a larger browser window" in page.text_content("#facsim-root")
    rows = rich.stored(h["session"])
    assert [(n, kind) for n, kind, _ in rows] == [(0, "consent"), (1, "browser-check")]
    check = rows[1][2]
    assert check["passed"] is False and (check["width"], check["height"]) == (640, 480)
    check_declared("browser-check", check)
    assert console.errors == []


def test_the_lab_prompt_starts_the_session_of_the_typed_id(lab, new_page, hooks):
    page, console = new_page()
    page.goto(lab.url + "/study")  # a lab study without an id goes to the prompt
    page.wait_for_url("**/lab")
    page.wait_for_function("() => document.title === 'Faces in the lab (lab)'")
    page.fill("#facsim-lab-id", "P-007")
    page.fill("#facsim-lab-id2", "P-070")
    page.click("#facsim-lab-start")
    assert "differ" in page.text_content("#facsim-lab-error")
    page.fill("#facsim-lab-id2", "P-007")
    page.click("#facsim-lab-start")
    page.wait_for_url("**/study?participant=P-007")
    h = hooks.wait_state(page, "running")
    assert h["participant"] == "P-007" and h["nodes"][0]["kind"] == "consent"
    assert page.get_by_role("button", name="I agree").is_visible()
    assert console.errors == []
