"""The browser study in a real headless Chromium (Debian's /usr/bin/chromium, driven by Playwright):
the page draws the three views with WebGL, a whole 84-judgment session is clicked through,
a reload resumes, and the frame rate with three 50,000-face meshes is measured.

Set ``SHAPE_GRADING_SCREENSHOT=path.png`` to keep a copy of the screenshot.
"""
from __future__ import annotations

import json
import math
import os
import shutil
import time
from pathlib import Path

import numpy as np
import pytest
import trimesh

from helpers.study_data import Oracle, make_dataset
from helpers.study_server import StudyServer, ThreadedServer as Server, free_port
from shape_grading.study.server.app import create_app
from shape_grading.study.store import JudgmentStore

CHROMIUM = Path("/usr/bin/chromium")
ARGS = ["--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
        "--disable-background-networking", "--disable-component-update", "--disable-sync",
        "--use-gl=angle", "--use-angle=swiftshader", "--enable-unsafe-swiftshader"]

pytestmark = [
    pytest.mark.slow, pytest.mark.browser,
    pytest.mark.skipif(not CHROMIUM.exists(),
                       reason="no browser: /usr/bin/chromium is absent (Debian package 'chromium')"),
]

# Non-background pixels of each canvas (the viewer clears to white).
COUNT_DRAWN = """(ids) => ids.map((id) => {
  const src = document.getElementById(id);
  const c = document.createElement('canvas');
  c.width = src.width; c.height = src.height;
  const ctx = c.getContext('2d');
  ctx.drawImage(src, 0, 0);
  const d = ctx.getImageData(0, 0, c.width, c.height).data;
  let n = 0;
  for (let i = 0; i < d.length; i += 4)
    if (Math.abs(d[i] - 255) + Math.abs(d[i + 1] - 255) + Math.abs(d[i + 2] - 255) > 24) n++;
  return { drawn: n, total: c.width * c.height };
})"""
VIEWS = ["view-left", "view-right", "view-reference"]
VIEWPORT = {"width": 1280, "height": 860}


def page_options(keep_screenshots) -> dict:
    """A page of VIEWPORT whose canvases have half the resolution (a quarter of the pixels:
    SwiftShader draws every frame of the turntable on the CPU, and this halves the CPU time of a
    clicked-through session); the layout, and so every click, is the same. Full resolution when
    screenshots are kept."""
    return {"viewport": VIEWPORT, "device_scale_factor": 1 if keep_screenshots else 0.5}


@pytest.fixture(scope="module")
def browser():
    sync_api = pytest.importorskip("playwright.sync_api")
    with sync_api.sync_playwright() as p:
        b = p.chromium.launch(executable_path=str(CHROMIUM), args=ARGS)
        yield b
        b.close()


def wait_ready(page, judged):
    page.wait_for_selector(f'#progress[data-ready="1"][data-judged="{judged}"]', timeout=15000)


def test_whole_session_by_clicking(browser, tmp_path):
    dataset = make_dataset(tmp_path / "dataset")
    db = tmp_path / "judgments.sqlite"
    with Server(create_app(dataset, db, render="mid", admin_token="t")) as url:
        know = Oracle(db, dataset)
        page = browser.new_page(**page_options(os.environ.get("SHAPE_GRADING_SCREENSHOT")))
        errors = []
        page.on("pageerror", lambda e: errors.append(str(e)))
        page.goto(url)
        page.wait_for_selector('body[data-phase="form"]')
        page.select_option("#gender", "others")
        page.select_option("#age-band", "35-44")
        page.click("#start")
        wait_ready(page, 0)
        page.wait_for_timeout(300)  # a few frames

        # the study's render style (mid: Lambert + weak Blinn-Phong) on all three views
        assert page.evaluate("() => window.studyTurntable.viewers.map((v) => v.style.specular)") \
            == [0.25] * 3
        # each canvas holds devicePixelRatio pixels per CSS pixel, as the viewer sizes it
        dpr = page.evaluate("() => window.devicePixelRatio")
        sizes = page.evaluate("(ids) => ids.map((id) => { const c = document.getElementById(id);"
                              " return [c.width, c.clientWidth, c.height, c.clientHeight]; })", VIEWS)
        assert all(w == max(1, math.floor(cw * dpr + 0.5)) and h == max(1, math.floor(ch * dpr + 0.5))
                   for w, cw, h, ch in sizes), (dpr, sizes)
        # all three views drew the mesh, and it turns
        first = page.evaluate(COUNT_DRAWN, VIEWS)
        for view, c in zip(VIEWS, first):
            assert c["drawn"] > 0.03 * c["total"], (view, c)
        before = page.evaluate("() => document.getElementById('view-reference').toDataURL()")
        page.wait_for_timeout(250)
        assert page.evaluate("() => document.getElementById('view-reference').toDataURL()") != before
        shot = tmp_path / "study_screenshot.png"
        page.screenshot(path=str(shot))
        if os.environ.get("SHAPE_GRADING_SCREENSHOT"):
            target = Path(os.environ["SHAPE_GRADING_SCREENSHOT"])
            target.parent.mkdir(parents=True, exist_ok=True)
            shutil.copy(shot, target)

        # a drag turns the views and is not a choice
        yaw = page.evaluate("() => window.studyTurntable.yaw")
        box = page.locator("#view-left").bounding_box()
        page.mouse.move(box["x"] + 50, box["y"] + 50)
        page.mouse.down()
        page.mouse.move(box["x"] + 150, box["y"] + 60, steps=5)
        page.mouse.up()
        page.wait_for_timeout(100)
        assert page.evaluate("() => window.studyTurntable.yaw") > yaw + 0.5
        assert page.get_attribute("#progress", "data-judged") == "0"

        # click through the whole session: always the candidate with the lower level.
        # Mouse clicks go to the canvases' centres (the layout does not move).
        centre = {}
        for side in ("left", "right"):
            b = page.locator(f"#view-{side}").bounding_box()
            centre[side] = (b["x"] + b["width"] / 2, b["y"] + b["height"] / 2)
        started = time.monotonic()
        reload_seconds = 0.0
        for k in range(84):
            if k == 40:  # a reload resumes where the subject was
                t0 = time.monotonic()
                page.reload()
                wait_ready(page, 40)
                reload_seconds = time.monotonic() - t0
            wait_ready(page, k)
            s, text = page.evaluate("() => [window.studyState.session, "
                                    "document.getElementById('progress-text').innerText]")
            assert s["judged"] == k and s["round"] == k // 14 + 1
            assert f"round {s['round']}/6" in text and f"judgment {k + 1}/84" in text
            side = "left" if know.better(s["left"], s["right"]) == s["left"] else "right"
            if k % 7 == 3:  # some by keyboard
                page.keyboard.press("ArrowLeft" if side == "left" else "ArrowRight")
            else:
                page.mouse.click(*centre[side])
        page.wait_for_selector('body[data-phase="done"]', timeout=15000)
        seconds = time.monotonic() - started
        assert "Thank you" in page.inner_text("#done")
        assert not errors, errors

        store = JudgmentStore(db)
        (session,) = store.sessions()
        assert session["complete"] and session["n_judgments"] == 84
        assert (session["gender"], session["age_band"], session["render"]) == ("others", "35-44", "mid")
        points = store.points(session["id"])
        assert sum(points.values()) == 84
        assert np.mean([p for m, p in points.items() if m.endswith("_1")]) > \
            np.mean([p for m, p in points.items() if m.endswith("_4")])

        # the next object starts a new session
        page.click("#next")
        wait_ready(page, 0)
        assert page.evaluate("() => window.studyState.session.object") == "cup"
        page.keyboard.press("2")
        wait_ready(page, 1)
        assert len(store.sessions()) == 2
        page.close()

    timing = {"click_through_seconds": round(seconds, 2), "reload_seconds": round(reload_seconds, 2),
              "screenshot": str(shot)}
    print("study click-through:", json.dumps(timing))
    assert seconds < 120


def torus(n_major=250, n_minor=100, R=1.0, r=0.35):
    """A closed torus with 2 * n_major * n_minor triangles (50,000 by default)."""
    u, v = np.meshgrid(np.arange(n_major) * 2 * np.pi / n_major,
                       np.arange(n_minor) * 2 * np.pi / n_minor, indexing="ij")
    vertices = np.stack([(R + r * np.cos(v)) * np.cos(u), r * np.sin(v),
                         (R + r * np.cos(v)) * np.sin(u)], axis=-1).reshape(-1, 3)
    i, j = np.meshgrid(np.arange(n_major), np.arange(n_minor), indexing="ij")
    a, b = i * n_minor + j, ((i + 1) % n_major) * n_minor + j
    c, d = ((i + 1) % n_major) * n_minor + (j + 1) % n_minor, i * n_minor + (j + 1) % n_minor
    faces = np.concatenate([np.stack([a, b, c], -1).reshape(-1, 3),
                            np.stack([a, c, d], -1).reshape(-1, 3)])
    return trimesh.Trimesh(vertices, faces, process=False)


def test_frame_rate_with_three_50k_face_meshes(browser, tmp_path):
    dataset = make_dataset(tmp_path / "dataset", objects=("torus",), reference=lambda _: torus(),
                           names=[("whiteNoise", 1), ("whiteNoise", 2)])
    assert json.loads((dataset / "dataset.json").read_text())["objects"]["torus"]["faces"] == 50000
    with Server(create_app(dataset, tmp_path / "j.sqlite", render="specular")) as url:
        page = browser.new_page(viewport=VIEWPORT)
        page.goto(url)
        page.wait_for_selector('body[data-phase="form"]')
        page.click("#start")
        wait_ready(page, 0)
        page.wait_for_timeout(500)
        drawn = page.evaluate(COUNT_DRAWN, VIEWS)
        assert all(c["drawn"] > 0.03 * c["total"] for c in drawn), drawn
        f0, t0 = page.evaluate("() => [window.studyTurntable.frames, performance.now()]")
        page.wait_for_timeout(1000)  # SwiftShader draws on both cores: a second is enough
        f1, t1 = page.evaluate("() => [window.studyTurntable.frames, performance.now()]")
        page.close()
    fps = (f1 - f0) / ((t1 - t0) / 1000)
    print(f"study frame rate, three 50,000-face meshes (headless SwiftShader): {fps:.1f} fps")
    assert f1 > f0  # information, not a threshold: software rendering is far slower than a GPU


def test_prolific_participant_consents_meets_a_catch_trial_gets_a_code_and_is_resumed(
        browser, tmp_path):
    """Arrive with Prolific's URL fields, accept the consent, answer a short session (4 meshes,
    12 judgments) with catch trials, see the completion code, come back in a fresh browser with
    the same PID and be resumed; then the operator's admin page.

    Set ``SHAPE_GRADING_SCREENSHOT_DIR=folder`` to keep the participant and admin screenshots."""
    dataset = make_dataset(tmp_path / "dataset", objects=("bunny",),
                           names=[("smoothness", 4), ("whiteNoise", 1), ("whiteNoise", 2),
                                  ("impulse", 1)])
    db = tmp_path / "judgments.sqlite"
    consent = "Taking part is voluntary.\n<b>You may stop at any time.</b>"
    app = create_app(dataset, db, admin_token="admin-token-for-the-test", recruitment="prolific",
                     consent=consent, catch_rate=0.5, target_sessions=2, seed=7,
                     completion_url="https://app.prolific.com/submissions/complete?cc={code}")
    query = "?PROLIFIC_PID=5f3a9c1e2b7d4a6f8e0c1d2b&STUDY_ID=6a1b2c3d4e5f&SESSION_ID=abc123"
    shots = os.environ.get("SHAPE_GRADING_SCREENSHOT_DIR")
    with Server(app) as url:
        page = browser.new_page(**page_options(shots))
        errors = []
        page.on("pageerror", lambda e: errors.append(str(e)))
        page.goto(url + "?PROLIFIC_PID=%7B%7B%25PROLIFIC_PID%25%7D%7D&STUDY_ID=a&SESSION_ID=b")
        assert "PROLIFIC_PID is malformed" in page.inner_text("#notice")
        page.goto(url + query)
        page.wait_for_selector('body[data-phase="form"]')
        assert page.inner_text("#consent-text") == consent  # as text, not markup
        assert not page.is_visible("#trial") and page.is_visible("#consent-box")
        page.click("#start")  # not accepted yet: the browser keeps the form
        page.wait_for_timeout(200)
        assert page.get_attribute("body", "data-phase") == "form"
        assert not JudgmentStore(db).subjects()
        page.check("#consent-box")
        page.click("#start")
        wait_ready(page, 0)

        know = Oracle(db, dataset)
        ref = app.state.study.stimuli.reference_candidate("bunny")

        def answer(page, shown, careful=True):
            s = page.evaluate("() => window.studyState.session")
            catch = ref in (s["left"], s["right"])
            side = "left" if know.better(s["left"], s["right"]) == s["left"] else "right"
            page.keyboard.press("ArrowLeft" if side == "left" else "ArrowRight")
            page.wait_for_function(f"() => window.studyShown > {shown} || "
                                   "document.body.dataset.phase === 'finished'", timeout=15000)
            return catch

        catches, shown = 0, page.evaluate("() => window.studyShown")
        while page.evaluate("() => window.studyState.session.judged") < 5:
            catches += answer(page, shown)
            shown += 1
            if catches and shots and not Path(shots, "participant.png").exists():
                page.wait_for_timeout(300)
                Path(shots).mkdir(parents=True, exist_ok=True)
                page.screenshot(path=str(Path(shots, "participant.png")))
        # the same PID in a fresh browser (no localStorage): resumed where they were, no form
        judged = page.evaluate("() => window.studyState.session.judged")
        page.close()
        context = browser.new_context(**page_options(shots))
        page = context.new_page()
        page.on("pageerror", lambda e: errors.append(str(e)))
        page.goto(url + query)
        wait_ready(page, judged)
        shown = page.evaluate("() => window.studyShown")
        while page.get_attribute("body", "data-phase") == "trial":
            catches += answer(page, shown)
            shown += 1
        page.wait_for_selector('body[data-phase="finished"]')
        code = page.inner_text("#completion-code")
        assert len(code) == 8
        assert page.get_attribute("#completion-link", "href") == \
            f"https://app.prolific.com/submissions/complete?cc={code}"
        page.goto(url + query)  # back once more: finished, same code
        page.wait_for_selector('body[data-phase="finished"]')
        assert page.inner_text("#completion-code") == code
        context.close()

        store = JudgmentStore(db)
        (subject,) = store.subjects()
        (session,) = store.sessions()
        assert subject["completion_code"] == code and subject["consent_at"]
        assert session["complete"] and session["n_judgments"] == 12
        trials = store.catch_trials(session["id"])
        assert catches == len(trials) >= 1 and all(c["correct"] for c in trials)

        # the operator's page with the admin token
        admin = browser.new_page(viewport={"width": 1100, "height": 700})
        admin.on("pageerror", lambda e: errors.append(str(e)))
        admin.goto(url + "admin")
        admin.fill("#token", "admin-token-for-the-test")
        admin.click("#login button")
        admin.wait_for_selector('body[data-phase="progress"]')
        assert admin.inner_text("#started") == "1" and admin.inner_text("#finished") == "1"
        assert admin.inner_text("#catch") == f"0 of {len(trials)}"
        assert "bunny\t1\t0\t2\t50 %" in admin.inner_text("#objects")
        if shots:
            admin.screenshot(path=str(Path(shots, "admin.png")), full_page=True)
        admin.close()
    assert not errors, errors


SMALL = [("smoothness", 4), ("whiteNoise", 1), ("whiteNoise", 2), ("impulse", 1)]  # 12 judgments


def press(page, judged):
    """Answer the pair shown (the left one) by keyboard once the page is ready for it."""
    wait_ready(page, judged)
    page.keyboard.press("ArrowLeft")


def test_the_same_tab_rides_out_a_server_killed_and_restarted(browser, tmp_path):
    """SIGKILL of the real server mid-session, an answer given while it is away: the tab says
    "Reconnecting…", and after a minute without the server (the page's clock moved on) asks to
    keep the tab open; once the server is back it sends the answer again and goes on, without a
    reload. The answer is stored once."""
    dataset = make_dataset(tmp_path / "dataset", objects=("bunny",), names=SMALL)
    db = tmp_path / "judgments.sqlite"
    timeline = {}
    with StudyServer(dataset, db, free_port(), tmp_path) as server:
        page = browser.new_page(**page_options(False))
        errors = []
        page.on("pageerror", lambda e: errors.append(str(e)))
        page.clock.install()
        page.goto(server.url + "/")
        page.wait_for_selector('body[data-phase="form"]')
        page.evaluate("() => { window.sameTab = true; }")
        page.click("#start")
        for k in range(3):
            press(page, k)
        wait_ready(page, 3)
        began = time.monotonic()
        server.kill()
        timeline["killed"] = 0.0
        page.keyboard.press("ArrowLeft")  # answered while the server is away
        page.wait_for_selector("#connection:not([hidden])", timeout=15000)
        timeline["reconnecting shown"] = time.monotonic() - began
        assert page.inner_text("#connection").startswith("Reconnecting…")
        page.clock.fast_forward(61_000)  # a minute without the server, on the page's clock
        page.wait_for_function("() => document.getElementById('connection').textContent"
                               ".includes('Keep this tab open')", timeout=15000)
        timeline["keep-the-tab-open shown"] = time.monotonic() - began
        assert "reload the page later" in page.inner_text("#connection")
        server.start()
        timeline["server back"] = time.monotonic() - began
        wait_ready(page, 4)
        timeline["next pair ready"] = time.monotonic() - began
        assert page.is_hidden("#connection")
        for k in range(4, 12):
            press(page, k)
        page.wait_for_selector('body[data-phase="finished"]', timeout=15000)
        assert page.evaluate("() => window.sameTab")  # never reloaded: the page's own variable
        assert not errors, errors
        page.close()
    (session,) = JudgmentStore(db).sessions()
    assert session["complete"] and session["n_judgments"] == 12
    assert [j["position"] for j in JudgmentStore(db).judgments(session["id"])] == list(range(12))
    print("restart timeline (s after the SIGKILL):", json.dumps(
        {k: round(v, 2) for k, v in timeline.items()}))


def test_consent_attention_checks_small_screens_completion_and_a_refused_return(browser,
                                                                                 tmp_path):
    dataset = make_dataset(tmp_path / "dataset", objects=("bunny",), names=SMALL)
    consent = "# Consent\n\nTaking part is **voluntary**.\n<b>Not bold</b>"
    app = create_app(dataset, tmp_path / "j.sqlite", recruitment="prolific", consent=consent,
                     catch_rate=0.3, completion_code="C1A2B3C4", seed=2)
    query = "?PROLIFIC_PID=5f3a9c1e2b7d4a6f8e0c1d2b&STUDY_ID=6a1b2c3d4e5f&SESSION_ID=abc123"
    with Server(app) as url:
        page = browser.new_page(viewport={"width": 390, "height": 844})  # a phone
        errors = []
        page.on("pageerror", lambda e: errors.append(str(e)))
        page.goto(url + query)
        page.wait_for_selector("#small-screen:not([hidden])")
        assert "a computer with a screen at least 1000 px wide" in page.inner_text("#small-screen")
        assert not page.is_visible("#subject-form") and not page.is_visible("#view-left")
        page.set_viewport_size(VIEWPORT)  # on a computer
        page.wait_for_selector("#small-screen", state="hidden")
        page.wait_for_selector('body[data-phase="form"]')
        assert page.inner_text("#consent-text h1") == "Consent"
        assert page.inner_text("#consent-text strong") == "voluntary"
        assert "<b>Not bold</b>" in page.inner_text("#consent-text")
        assert page.locator("#consent-text b, #consent-text script").count() == 0
        assert page.is_visible("#attention-checks")
        assert "for most pairs there is no right or wrong answer" in page.inner_text("#judge-hint")
        page.check("#consent-box")
        page.click("#start")
        wait_ready(page, 0)
        while page.get_attribute("body", "data-phase") == "trial":  # 12 pairs and the catch pairs
            shown = page.evaluate("() => window.studyShown")
            page.wait_for_selector('#progress[data-ready="1"]', timeout=15000)
            page.keyboard.press("ArrowLeft")
            page.wait_for_function(f"() => window.studyShown > {shown} || "
                                   "document.body.dataset.phase === 'finished'", timeout=15000)
        assert page.inner_text("#done-text") == "You graded the object of this study."
        assert page.inner_text("#completion-code") == "C1A2B3C4"
        assert not page.is_visible(".instructions")  # no trial instructions on the last page
        page.close()
        # the same PID from another Prolific session: told what to do, no code
        other = browser.new_context(viewport=VIEWPORT)
        page = other.new_page()
        page.goto(url + query.replace("abc123", "xyz789"))
        page.wait_for_selector('body[data-phase="refused"]')
        text = page.inner_text("#refused")
        assert "already taken part" in text and "Prolific" in text and "C1A2B3C4" not in text
        other.close()
    assert not errors, errors
