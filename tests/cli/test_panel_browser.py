"""The operator panel end to end in headless Chromium (Debian's, driven by Playwright) on the
twin: teach once, learn, choose a hole by clicking it, assemble by pressing the virtual pedal
through every step, then STOP mid-insertion. Screenshots of each step go to
$HRCA_PANEL_SCREENSHOTS (docs/panel/ holds the ones docs/panel.md shows) or the test's
folder."""

import os
import socket
import subprocess
import sys
import time
import urllib.error
import urllib.request
from pathlib import Path

import pytest
from playwright.sync_api import expect, sync_playwright

CHROMIUM = "/usr/bin/chromium"
TOKEN = "browser-test-token-0123456789"
ARGS = [
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-background-networking",
    "--disable-component-update",
    "--no-first-run",
]
#: Records every step the page shows, in order.
WATCH_STEPS = """() => {
  window.hrcaSteps = [];
  const step = document.querySelector('[data-testid="step"]');
  const note = () => {
    const s = step.getAttribute('data-step');
    if (s && window.hrcaSteps[window.hrcaSteps.length - 1] !== s) window.hrcaSteps.push(s);
  };
  new MutationObserver(note).observe(step, {attributes: true});
  note();
}"""


def free_port():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def status(url):
    """The HTTP status of a GET of `url` (None: nothing answers yet)."""
    try:
        return urllib.request.urlopen(url, timeout=2).status
    except urllib.error.HTTPError as error:
        return error.code
    except OSError:
        return None


@pytest.fixture
def panel_url(tmp_path):
    port = free_port()
    command = [sys.executable, "-m", "hrca.cli", "panel", "--detector", "classical"]
    command += ["--folder", str(tmp_path / "cell"), "--port", str(port), "--rate", "2", "--rerun"]
    command += ["--token", TOKEN]  # served on loopback, yet every request must carry it
    log = (tmp_path / "panel.log").open("w")
    env = {k: v for k, v in os.environ.items() if not k.startswith("PYTEST")}  # NiceGUI reads it
    server = subprocess.Popen(command, stdout=log, stderr=subprocess.STDOUT, env=env)
    url = f"http://127.0.0.1:{port}/"
    try:
        end = time.monotonic() + 120
        while (code := status(url)) is None:
            if server.poll() is not None or time.monotonic() > end:
                pytest.fail((tmp_path / "panel.log").read_text())
            time.sleep(0.3)
        assert code == 401  # no token, no page
        assert status(f"{url}?token=wrong-{TOKEN}") == 401
        yield f"{url}?token={TOKEN}"
    finally:
        server.terminate()
        server.wait(30)


def test_teach_learn_assemble_and_stop_in_the_browser(panel_url, tmp_path):
    shots = Path(os.environ.get("HRCA_PANEL_SCREENSHOTS", tmp_path / "shots"))
    shots.mkdir(parents=True, exist_ok=True)
    with sync_playwright() as playwright:
        browser = playwright.chromium.launch(executable_path=CHROMIUM, args=ARGS)
        page = browser.new_page(viewport={"width": 1400, "height": 1600})
        page.goto(panel_url)
        step = page.get_by_test_id("step")
        pedal = page.get_by_test_id("pedal")

        def at(name, timeout=120_000):
            expect(step).to_have_attribute("data-step", name, timeout=timeout)

        def shot(name):
            page.screenshot(path=shots / f"{name}.jpg", full_page=True, type="jpeg", quality=70)

        expect(step).to_have_text("Ready", timeout=120_000)
        shot("1-ready")

        page.get_by_test_id("teach").click()
        at("wait_for_start")
        shot("2-teaching-wait-for-start")
        pedal.click()
        at("teaching")
        shot("3-teaching")
        at("done")
        page.get_by_test_id("learn").click()
        expect(page.get_by_test_id("skill")).to_contain_text("episode_0000.json", timeout=60_000)

        page.get_by_role("button", name="Look").click()
        expect(page.locator("[data-hole]")).to_have_count(3, timeout=60_000)
        box = page.locator('circle[data-hole="2"]').bounding_box()
        page.mouse.click(box["x"] + box["width"] / 2, box["y"] + box["height"] / 2)
        expect(page.locator("text=2 ◎")).to_be_visible(timeout=10_000)
        shot("4-holes-found-target-chosen")

        page.evaluate(WATCH_STEPS)
        page.get_by_test_id("assemble").click()
        at("wait_for_bar")
        shot("5-wait-for-bar")
        pedal.click()
        at("insert")
        shot("6-insert")
        at("hold")
        shot("7-hold")
        # Two browsers press the pedal for the same step at once: one press counts; the
        # other is refused with the reason, or, where the step had already moved on and the
        # server had disabled its button, ignored.
        other = browser.new_page()
        other.goto(panel_url)
        expect(other.get_by_test_id("pedal")).to_be_enabled(timeout=30_000)
        # (its websocket is up once the station's refreshes reach it: a click before is lost)
        expect(other.get_by_test_id("cell")).to_contain_text("job: assembly", timeout=30_000)
        taken = int(page.get_by_test_id("presses").get_attribute("data-taken"))
        press = "document.querySelector('[data-testid=pedal]').click()"
        other.evaluate(press)
        page.evaluate(press)  # at once, before the page has seen the step change
        at("done")
        time.sleep(0.5)  # a press that counted would show by now
        assert int(page.get_by_test_id("presses").get_attribute("data-taken")) == taken + 1
        other.close()
        at("done")
        shot("8-done")
        for name in ("wait_for_bar", "localize", "insert", "hold", "release", "done"):
            expect(page.locator(f'[data-name="{name}"]')).to_have_attribute("data-state", "done")
        # The big label showed the steps in order (one shorter than a refresh may be skipped).
        order = ["wait_for_bar", "localize", "insert", "hold", "release", "done"]
        shown = page.evaluate("window.hrcaSteps")[1:]
        assert shown == [name for name in order if name in shown]
        assert {"wait_for_bar", "insert", "hold", "done"} <= set(shown)
        results = page.get_by_test_id("results")
        expect(results).to_contain_text("inserted", timeout=30_000)
        expect(results).to_contain_text("runs/run_001")
        assert (tmp_path / "cell" / "runs" / "run_001" / "run.rrd").stat().st_size > 0

        page.get_by_test_id("assemble").click()
        at("wait_for_bar")
        pedal.click()
        at("insert")
        page.get_by_test_id("stop").click()
        banner = page.get_by_test_id("banner")
        expect(banner).to_contain_text("STOP latched: the operator pressed STOP")
        at("failed")
        expect(results).to_contain_text("failed: insert: STOP", timeout=30_000)
        shot("9-stopped-mid-insertion")
        expect(pedal).to_be_disabled()
        page.get_by_test_id("reset-stop").click()
        expect(banner).not_to_contain_text("STOP latched", timeout=10_000)

        # A reload mid-insertion (the last page gone) leaves the robot holding, and the page
        # that comes back says so.
        page.get_by_test_id("assemble").click()
        at("wait_for_bar")
        pedal.click()
        at("insert")
        page.reload()
        expect(banner).to_contain_text("lost its last browser", timeout=30_000)
        at("failed")
        expect(results).to_contain_text("failed: insert: STOP", timeout=30_000)
        expect(page.get_by_test_id("results").locator("tbody tr")).to_have_count(3)
        browser.close()
