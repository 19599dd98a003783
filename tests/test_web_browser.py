"""End to end in a real browser: Debian's chromium driven by Playwright, against a real server.

The first test plays a hand-made show (no pipeline) and checks that the scene follows the audio
element's clock through pause, seek and play, that a failing certificate highlights the
offending pair, and the library and error paths. The second makes a show from a short song
with the embedded language model, plays it, refines it once and downloads an export.
Screenshots go to $SWARMGPT_SCREENSHOTS (default: a folder in the system's temporary
directory); `SWARMGPT_SCREENSHOTS=docs/screenshots` refreshes the README's pictures.
"""

from __future__ import annotations

import json
import os
import tempfile
import zipfile
from pathlib import Path

import numpy as np
import pytest
from playwright.sync_api import sync_playwright

from live_server import LiveServer
from swarmgpt.show import load_show
from test_web_preview import COLLISION, click_song, handmade_show

CHROMIUM = Path("/usr/bin/chromium")
CHROMIUM_ARGS = ["--no-sandbox", "--disable-gpu", "--disable-background-networking",
                 "--disable-component-update", "--disable-sync", "--no-first-run",
                 "--autoplay-policy=no-user-gesture-required"]
SCREENSHOTS = Path(os.environ.get("SWARMGPT_SCREENSHOTS") or
                   Path(tempfile.gettempdir()) / "swarmgpt-screenshots")
SCREENSHOTS.mkdir(parents=True, exist_ok=True)

pytestmark = pytest.mark.browser


@pytest.fixture
def browser_page():
    assert CHROMIUM.exists(), "Debian's chromium is required: apt-get install chromium"
    with sync_playwright() as playwright:
        browser = playwright.chromium.launch(executable_path=str(CHROMIUM), headless=True,
                                             args=CHROMIUM_ARGS)
        page = browser.new_page(viewport={"width": 1400, "height": 900}, accept_downloads=True)
        errors: list[str] = []
        page.on("pageerror", lambda exc: errors.append(str(exc)))
        yield page, errors
        browser.close()


def open_show(page, name: str) -> None:
    page.locator(f'#library li[data-show="{name}"] button', has_text="open").click()
    page.wait_for_function(f"swarmgpt.state.payload && swarmgpt.state.show.name === {name!r}"
                           " && document.getElementById('audio').readyState >= 1")


def seek_paused(page, t: float) -> None:
    page.evaluate("""t => new Promise(done => { const a = document.getElementById('audio');
        a.pause(); a.addEventListener('seeked', done, { once: true }); a.currentTime = t; })""", t)
    page.wait_for_function(f"Math.abs(swarmgpt.sceneTime() - {t}) < 1e-6")


def scene_positions(page, n: int) -> np.ndarray:
    """Where the GPU draws the first ``n`` drones, read back from the drone shader, (n, 3) m."""
    return np.array(page.evaluate("swarmgpt.scenePositions()"))[:n]


def test_the_scene_follows_the_audio_clock(tmp_path, browser_page):
    page, errors = browser_page
    library = tmp_path / "library"
    show = handmade_show(library / "crossing", n_drones=4, collide=True)
    flown = show.current.trajectories
    with LiveServer(library) as server:
        page.goto(server.url)
        page.wait_for_selector("body[data-ready=yes]")
        open_show(page, "crossing")
        assert page.locator("#badge").inner_text().startswith("NOT SAFE")

        # Paused and seeked: the scene shows exactly the flown positions at the audio's time.
        seek_paused(page, 3.0)
        at_three = scene_positions(page, 4)
        np.testing.assert_allclose(at_three, flown.pos[:, 300], atol=1e-3)
        page.wait_for_timeout(300)
        assert page.evaluate("swarmgpt.sceneTime()") == 3.0  # paused: the scene stands still

        # Playing: the scene time is the audio clock, and the drones move with it.
        page.evaluate("document.getElementById('audio').play()")
        page.wait_for_function("document.getElementById('audio').currentTime > 3.8", timeout=10_000)
        audio_t, scene_t = page.evaluate(
            "[document.getElementById('audio').currentTime, swarmgpt.sceneTime()]")
        assert abs(audio_t - scene_t) < 0.1
        page.evaluate("document.getElementById('audio').pause()")
        moved = scene_positions(page, 4)
        assert np.abs(moved - at_three).max() > 0.01
        paused_at = page.evaluate("document.getElementById('audio').currentTime")
        page.wait_for_function(f"Math.abs(swarmgpt.sceneTime() - {paused_at}) < 1e-6")
        # The viewer draws the preview's 25 Hz frames, interpolated linearly between them; the
        # crossing drone turns sharply, so compare with that, not with the 100 Hz samples.
        frame_t = np.arange(int(flown.t[-1] * 25) + 1) / 25
        expected = np.array([[np.interp(paused_at, frame_t, np.interp(frame_t, flown.t, flown.pos[d, :, axis]))
                              for axis in range(3)] for d in range(4)])
        np.testing.assert_allclose(scene_positions(page, 4), expected, atol=2e-3)

        # The collision: the offending pair is drawn joined in red, and enlarged.
        seek_paused(page, (COLLISION[0] + COLLISION[1]) / 2)
        assert page.evaluate("swarmgpt.viewer.offenders.geometry.drawRange.count") == 2
        page.locator("#scene-wrap").screenshot(path=str(SCREENSHOTS / "web-unsafe.png"))
        seek_paused(page, 1.0)
        assert page.evaluate("swarmgpt.viewer.offenders.geometry.drawRange.count") == 0

        # A bad upload is a readable message in the page, and the page keeps working.
        notes = tmp_path / "notes.txt"
        notes.write_text("not a song")
        page.set_input_files("#song-upload", str(notes))
        page.wait_for_selector("#error:not([hidden])")
        assert "not an audio file" in page.locator("#error-text").inner_text()

        # Download the show folder.
        with page.expect_download() as download:
            page.click("#download-show")
        saved = tmp_path / "download.zip"
        download.value.save_as(saved)
        assert "crossing/show.json" in zipfile.ZipFile(saved).namelist()

        # Rename through the library.
        page.once("dialog", lambda dialog: dialog.accept("crossing two"))
        page.locator('#library li[data-show="crossing"] button', has_text="rename").click()
        page.wait_for_selector('#library li[data-show="crossing two"]')

        # Import the downloaded folder back: it is a show of the library again, and opens.
        page.set_input_files("#import-show", str(saved))
        page.wait_for_function("swarmgpt.state.show && swarmgpt.state.show.name === 'crossing'")
        assert page.locator('#library li[data-show="crossing two"]').count() == 1

        # The API docs render from this server alone (every request the page makes is local).
        requested = []
        page.on("request", lambda request: requested.append(request.url))
        page.goto(server.url + "docs")
        page.wait_for_function("document.querySelectorAll('.opblock').length >= 20")
        assert "/api/shows/{name}/preview" in page.locator(".swagger-ui").inner_text().replace("\u200b", "")
        assert requested and all(url.startswith(server.url) for url in requested), requested
    assert errors == []


BRIEF = {"request": "higher in the chorus", "reading": "raise the chorus by 0.5 m",
         "changed": "action 3: height 1.0 -> 1.5 m",
         "targets": [{"name": "height", "scope": "chorus", "asked": "+0.5 m", "got": "+0.48 m", "ok": True},
                     {"name": "speed", "scope": "all", "asked": "<= 1.0 m/s", "got": "1.3 m/s", "ok": False}],
         "unchanged_parts": "verse, outro"}


def test_the_whole_flight_plays_take_off_song_landing_and_the_brief_is_shown(tmp_path, browser_page):
    page, errors = browser_page
    library = tmp_path / "library"
    show = handmade_show(library / "flight", n_drones=3, duration=7.5, song_duration=6.0,
                         t_start=-2.0, versions=2)
    manifest = json.loads((show.folder / "show.json").read_text())
    manifest["versions"][0]["brief"] = BRIEF  # an "asked -> got" brief on version 1
    (show.folder / "show.json").write_text(json.dumps(manifest))
    flown = load_show(show.folder).current.trajectories
    with LiveServer(library) as server:
        page.goto(server.url)
        page.wait_for_selector("body[data-ready=yes]")
        open_show(page, "flight")
        # Opened at take-off, before the song: the drones stand where the flight begins.
        assert page.evaluate("swarmgpt.state.payload.t0") == -2.0
        page.wait_for_function("swarmgpt.sceneTime() === -2")
        np.testing.assert_allclose(scene_positions(page, 3), flown.pos[:, 0], atol=1e-3)
        assert "take-off" in page.locator("#clock").inner_text()

        # Play the whole flight: the page's clock runs the take-off while the audio waits at 0 ...
        page.click("#play-flight")
        page.wait_for_function("swarmgpt.sceneTime() > -1.5")
        assert page.evaluate("[document.getElementById('audio').paused, document.getElementById('audio').currentTime]") == [True, 0]
        # ... then the song starts at t = 0 and its clock drives the scene ...
        page.wait_for_function("!document.getElementById('audio').paused && document.getElementById('audio').currentTime > 0.3",
                               timeout=10_000)
        audio_t, scene_t = page.evaluate("[document.getElementById('audio').currentTime, swarmgpt.sceneTime()]")
        assert abs(audio_t - scene_t) < 0.1
        # ... and after its end the landing plays on the page's clock to touchdown.
        page.evaluate("swarmgpt.seek(5.6)")
        page.wait_for_function("document.getElementById('audio').ended && swarmgpt.sceneTime() > 6.3", timeout=10_000)
        assert "landing" in page.locator("#clock").inner_text()
        page.wait_for_function(f"swarmgpt.sceneTime() === swarmgpt.state.payload.t_end", timeout=10_000)
        np.testing.assert_allclose(scene_positions(page, 3), flown.pos[:, -1], atol=1e-3)

        # Both verdicts, and the brief of version 1 next to the chat: asked -> got, ok or not.
        assert page.locator("#certificate").inner_text().count("yes") >= 2
        brief = page.locator('#briefs .brief[data-version="1"]')
        assert "higher in the chorus" in brief.inner_text()
        rows = brief.locator("tr")
        assert rows.count() == 3
        assert rows.nth(1).inner_text().split("\t") == ["height", "chorus", "+0.5 m", "+0.48 m", "✔"]
        assert rows.nth(2).locator(".unsafe").inner_text() == "✘"
        page.locator("#stage-area").screenshot(path=str(SCREENSHOTS / "web-flight.png"))
    assert errors == []


@pytest.mark.slow
def test_a_thousand_drones_load_and_play(tmp_path, browser_page):
    """Measures time to ready and the frame rate (printed, not asserted: the machine is shared)."""
    page, errors = browser_page
    library = tmp_path / "library"
    show = handmade_show(library / "thousand", n_drones=1000, duration=8.0)
    flown = show.current.trajectories
    with LiveServer(library) as server:
        page.goto(server.url)
        page.wait_for_selector("body[data-ready=yes]")
        open_show(page, "thousand")
        ready_ms = page.evaluate("swarmgpt.state.readyMs")
        page.evaluate("document.getElementById('audio').play()")
        page.wait_for_timeout(500)
        start = page.evaluate("[swarmgpt.viewer.frames, performance.now()]")
        page.wait_for_timeout(3000)
        end = page.evaluate("[swarmgpt.viewer.frames, performance.now()]")
        fps = (end[0] - start[0]) / ((end[1] - start[1]) / 1000)
        print(json.dumps({"drones": 1000, "ready_to_play_s": round(ready_ms / 1000, 3),
                          "fps_headless_chromium": round(fps, 1), "load_average": os.getloadavg()[0]}))
        assert end[0] > start[0]  # it plays
        seek_paused(page, 2.0)
        drawn = scene_positions(page, 1000)
        np.testing.assert_allclose(drawn, flown.pos[:, 200], atol=2e-3)
        page.locator("#scene-wrap").screenshot(path=str(SCREENSHOTS / "web-thousand.png"))
    assert errors == []


@pytest.mark.slow
@pytest.mark.llm
def test_create_play_refine_and_export_in_the_browser(tmp_path, browser_page):
    page, errors = browser_page
    library = tmp_path / "library"
    song = click_song(tmp_path / "clicks.wav", duration=6.0)
    with LiveServer(library) as server:
        page.goto(server.url)
        page.wait_for_selector("body[data-ready=yes]")
        page.set_input_files("#song-upload", str(song))
        page.wait_for_function("document.getElementById('song').selectedOptions[0]?.textContent === 'clicks.wav'")
        page.fill("#drones", "3")
        page.fill("#prompt", "a calm slow turn, then rise")
        page.fill("#show-name", "clicks")
        page.click("#create")
        page.wait_for_selector("#progress:not([hidden])")
        page.wait_for_function("swarmgpt.state.payload && swarmgpt.state.show.name === 'clicks'",
                               timeout=300_000)
        log = page.locator("#log").inner_text()
        for stage in ("analyse", "design", "filter", "certify"):
            assert f"{stage}:" in log, log
        page.screenshot(path=str(SCREENSHOTS / "web-progress.png"))

        # Play from 2 s: the scene follows the audio clock and shows the show's positions there.
        seek_paused(page, 2.0)
        page.evaluate("document.getElementById('audio').play()")
        page.wait_for_function("document.getElementById('audio').currentTime > 3.5", timeout=10_000)
        audio_t, scene_t = page.evaluate(
            "[document.getElementById('audio').currentTime, swarmgpt.sceneTime()]")
        assert abs(audio_t - scene_t) < 0.1
        page.screenshot(path=str(SCREENSHOTS / "web.png"))
        page.evaluate("document.getElementById('audio').pause()")
        paused_at = page.evaluate("document.getElementById('audio').currentTime")
        page.wait_for_function(f"Math.abs(swarmgpt.sceneTime() - {paused_at}) < 1e-6")
        flown = load_show(library / "clicks").current.trajectories
        expected = np.array([[np.interp(paused_at, flown.t, flown.pos[d, :, axis])
                              for axis in range(3)] for d in range(3)])
        np.testing.assert_allclose(scene_positions(page, 3), expected, atol=2e-3)

        said_before = page.locator("#conversation li").count()
        page.fill("#refine-text", "higher")
        page.click("#refine")
        page.wait_for_function("document.querySelectorAll('#versions li').length === 2",
                               timeout=300_000)
        assert page.locator("#conversation li").count() > said_before
        assert "refine: higher" in page.locator("#versions li.current").inner_text()
        # the preview of the new version loads after the version list is drawn
        page.wait_for_function("swarmgpt.state.payload && swarmgpt.state.payload.version === 2",
                               timeout=60_000)

        for box in page.locator("#export-formats input").all():
            box.set_checked(box.get_attribute("value") in ("setpoints", "skyc"))
        page.click("#export")
        page.wait_for_selector("#download-exports", timeout=120_000)
        with page.expect_download() as download:
            page.click("#download-exports")
        saved = tmp_path / "exports.zip"
        download.value.save_as(saved)
        names = zipfile.ZipFile(saved).namelist()
        assert any(n.endswith("setpoints.csv") for n in names) and any(n.endswith("show.skyc") for n in names)
        page.screenshot(path=str(SCREENSHOTS / "web-refined.png"))
    assert errors == []
