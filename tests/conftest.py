"""Every shared fixture of the tests, and the markers they bring.

The parts behind them are plain modules in ``tests/fixtures/`` (only this file imports them). Markers, so the
fast part can run alone (``pytest -m "not browser and not postgres and not slow"``; see the README):

* ``browser``: the test drives Debian's Chromium (any test that uses the ``chromium`` fixture, which the
  browser, page and server fixtures of the browser tests build on);
* ``postgres``: the test needs a real PostgreSQL server (any test that uses ``pg_url``, or the PostgreSQL
  case of a test that runs on both back ends);
* ``slow``: the test takes more than about 10 s (marked where it is written).
"""

from __future__ import annotations

import doctest
import importlib
from functools import partial

import numpy as np
import pytest

from stimuli.render.context import create_context
from stimuli.render.renderer import FaceRenderer
from stimuli.rig import FaceRig

from .fixtures import analysis, assets, clipset, golden, postgres, servers, studies
from .fixtures import browser as browsers, clock as clocks, node as nodejs, obj_head as heads
from .fixtures import protocols as protocol_files, study_app as apps

#: Fixtures whose use marks a test (the marker follows every fixture that builds on them).
MARKED_BY_FIXTURE = {"chromium": "browser", "pg_url": "postgres"}


def pytest_collection_modifyitems(items):
    for item in items:
        for fixture, marker in MARKED_BY_FIXTURE.items():
            if fixture in getattr(item, "fixturenames", ()):
                item.add_marker(marker)


# ------------------------------------------------------------------------------------------- rendering
@pytest.fixture(scope="session")
def rig() -> FaceRig:
    return FaceRig.default()


@pytest.fixture(scope="session")
def gl_ctx():
    ctx = create_context()
    yield ctx
    ctx.release()


@pytest.fixture
def make_renderer(rig, gl_ctx):
    """Factory of renderers on the shared context; after the test, any pending GL error fails it."""
    made = []

    def make(**kw):
        kw.setdefault("size", 64)
        r = FaceRenderer(kw.pop("rig", rig), ctx=gl_ctx, **kw)
        made.append(r)
        return r

    yield make
    for r in made:
        r.close()
    with gl_ctx:
        err = gl_ctx.error
    assert err == "GL_NO_ERROR", f"GL error left on the context: {err}"


@pytest.fixture
def zeros(rig):
    return np.zeros(rig.n_targets, np.float32)


@pytest.fixture(scope="session")
def golden_faces() -> golden.GoldenFaces:
    """The golden faces, their size, how they are drawn and where their images are (``tests/fixtures/golden.py``)."""
    return golden.GoldenFaces()


@pytest.fixture(params=golden.GOLDEN_FACES, ids=[f"{r}-{e}" for r, e in golden.GOLDEN_FACES])
def golden_face(request) -> tuple[str, str]:
    """``(recipes, expression)``: a test that takes it runs once per golden face."""
    return request.param


# ------------------------------------------------------------------------------------------- assets and rigs
@pytest.fixture(scope="session")
def wheel_cache():
    """Where the source wheels of the packaged assets are kept (``FACSIM_WHEEL_CACHE``), with both in it."""
    return assets.fetched_wheel_cache()


@pytest.fixture(scope="session")
def assert_same_arrays():
    """``assert_same_arrays(rebuilt, stored)``: a rebuilt asset has the stored one's arrays."""
    return assets.assert_same_arrays


@pytest.fixture(scope="session")
def obj_head() -> heads.ObjHead:
    """An OBJ rig folder made here: ``obj_head.write(folder)``, its mesh and targets."""
    return heads.ObjHead()


# ------------------------------------------------------------------------------------------- protocols, studies
@pytest.fixture
def protocols(tmp_path) -> protocol_files.ProtocolFiles:
    """Protocol files in this test's folder: ``protocols.write(body)``, ``protocols.load(body)``, ``.ids``,
    ``.by_key``, ``.HEAD``."""
    return protocol_files.ProtocolFiles(tmp_path)


@pytest.fixture(scope="session")
def make_study(tmp_path_factory) -> studies.StudyBuilder:
    """``make_study("rich")`` (a protocol of ``tests/studies/``, default ``basic``) or ``make_study(text=...)``:
    the protocol file and its rendered stimulus set, made once per session."""
    return studies.StudyBuilder(tmp_path_factory.mktemp("studies"))


@pytest.fixture(scope="session")
def clip_study(tmp_path_factory) -> studies.Study:
    """A study of two rendered WebM clips (64 px, 10 frames a second, a 300 ms rise to a 300 ms apex),
    answered after each clip has played: ``tests/fixtures/clipset.py``, made once per session."""
    return clipset.make_clip_study(tmp_path_factory.mktemp("clip-study"))


@pytest.fixture
def study_app(tmp_path) -> apps.StudyApps:
    """``study_app(study, clock=...)``: a test client of the study app in-process, on a SQLite file in this
    test's folder (``.open_session``, ``.post_records``, ``.record``, ``.recording``)."""
    return apps.StudyApps(tmp_path)


@pytest.fixture(scope="session")
def answer():
    """``answer(node, choice=0)``: a valid record (``{"node", "data", "client_time"}``) answering a plan node, as
    a participant's browser sends it to any study server."""
    return apps.StudyClient.record


@pytest.fixture(scope="session")
def make_clock():
    """``make_clock(tick=0.0)``: a new clock moved by hand (:class:`~tests.fixtures.clock.ManualClock`), for the
    ``clock=`` of the store, the app and the export."""
    return clocks.ManualClock


@pytest.fixture
def clock(make_clock) -> clocks.ManualClock:
    """A clock this test moves by hand: ``clock.advance(s)``."""
    return make_clock()


@pytest.fixture(scope="session")
def analysis_kit() -> analysis.AnalysisKit:
    """The trial list of a rendered set, a standard observer, an export folder of simulated rows, a report
    page's reader."""
    return analysis.AnalysisKit()


@pytest.fixture(scope="session")
def doctests():
    """``doctests("module.name")``: the module's docstring examples run (there must be some) and pass."""

    def run(name: str, optionflags: int = doctest.ELLIPSIS) -> None:
        result = doctest.testmod(importlib.import_module(name), optionflags=optionflags)
        assert result.attempted > 0, f"{name} has no runnable example"
        assert result.failed == 0, f"{result.failed} docstring example(s) failed in {name}"

    return run


# ------------------------------------------------------------------------------------------- servers, browser
@pytest.fixture(scope="module")
def serve(tmp_path_factory):
    """``serve.study(study)`` (``facsim serve``) and ``serve.designer()`` (``facsim design``): real servers
    started for this module (each on its own port and database) and stopped at its end."""
    pool = servers.Servers(tmp_path_factory.mktemp("servers"))
    yield pool
    pool.close()


@pytest.fixture(scope="session")
def chromium() -> str:
    """Debian's Chromium; skips (with the reason) where it or Playwright is missing."""
    why = browsers.missing_browser()
    if why:
        pytest.skip(why)
    return browsers.CHROMIUM


@pytest.fixture(scope="session")
def web_client() -> None:
    """Skips (with the reason) where the study client's npm packages are missing (``facsim serve`` needs them)."""
    why = browsers.missing_client()
    if why:
        pytest.skip(why)


@pytest.fixture(scope="module")
def browser(chromium):
    """Chromium through Playwright, for this module."""
    from playwright.sync_api import sync_playwright

    with sync_playwright() as p:
        launched = browsers.launch(p)
        yield launched
        launched.close()


@pytest.fixture
def new_page(browser):
    """``new_page(width, height)``: a page in a fresh browser context (its own localStorage, so its own
    participant), and the page's :class:`~tests.fixtures.browser.Console`; ``new_page(context=c)``: a page in
    the context ``c``."""
    contexts = []

    def make(width: int = 1000, height: int = 700, *, context=None):
        if context is None:
            context = browser.new_context(viewport={"width": width, "height": height})
            contexts.append(context)
        page = context.new_page()
        return page, browsers.Console(page)

    yield make
    for context in contexts:
        context.close()


@pytest.fixture(scope="session")
def hooks() -> browsers.ClientHooks:
    """The study client's test hooks on a page: ``hooks.read(page)``, ``.wait_state``, ``.wait_done``,
    ``.driver(page)`` (answers its screens)."""
    return browsers.ClientHooks()


@pytest.fixture(scope="session")
def node() -> str:
    """The ``node`` executable; skips (with the reason) where it is missing or too old."""
    exe, why = nodejs.find_node()
    if exe is None:
        pytest.skip(why)
    return exe


@pytest.fixture(scope="session")
def declared_fields(node) -> dict:
    """kind -> the record fields the client's node builder of that kind declares."""
    return nodejs.declared_fields(node)


@pytest.fixture(scope="session")
def check_declared(declared_fields):
    """``check_declared(kind, data, where)``: a stored record's data has exactly the fields its kind declares."""
    return partial(nodejs.check_declared, declared_fields)


# ------------------------------------------------------------------------------------------- PostgreSQL
@pytest.fixture(scope="session")
def pg_url():
    """URL of a real PostgreSQL database (``tests/fixtures/postgres.py``): CI's, or a throwaway cluster; skips
    if none."""
    with postgres.postgres_url() as url:
        yield url


@pytest.fixture
def pg_db(pg_url):
    """URL of a schema of this test's own in :func:`pg_url`'s database (dropped after it)."""
    with postgres.pg_schema(pg_url) as url:
        yield url


@pytest.fixture(scope="session")
def pg_admin_url(pg_url) -> str:
    """:func:`pg_url` as psycopg takes it, for connections beside the store's."""
    return postgres.libpq_url(pg_url)
