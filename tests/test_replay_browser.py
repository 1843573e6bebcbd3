"""An HTML replay opens offline in a real browser (headless Chromium) and shows the arm.

Needs /usr/bin/chromium (``scripts/ensure_chromium.sh`` installs Debian's
package; ``make test`` and CI run it first). Skipped only when it is absent.
"""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
from pathlib import Path

import numpy as np
import pytest

from oac_drake.replay import write_replay

CHROMIUM = Path("/usr/bin/chromium")

pytestmark = pytest.mark.skipif(
    not CHROMIUM.exists(),
    reason=f"{CHROMIUM} is missing: run scripts/ensure_chromium.sh (make test does)",
)

#: Schemes that go over the network.
NETWORK_SCHEMES = ("http://", "https://", "ws://", "wss://")


#: Attempts at one Chromium run, and the time each may take.
ATTEMPTS = 3
ATTEMPT_TIMEOUT_S = 60


def _chromium(page: Path, out: Path, budget_ms: int = 5000) -> tuple[Path, list[dict]]:
    """Opens ``page`` headless, with every host name unresolvable.

    Returns the screenshot and the URL requests the page itself made (from
    Chromium's net log; the browser's own background requests, whose
    initiator is "not an origin", are left out).
    """
    out.mkdir(parents=True, exist_ok=True)
    screenshot, netlog = out / "screenshot.png", out / "netlog.json"
    command = [
        str(CHROMIUM),
        "--headless",
        "--no-sandbox",
        "--disable-gpu",
        "--enable-unsafe-swiftshader",
        "--use-angle=swiftshader",
        "--disable-quic",
        "--no-first-run",
        "--disable-background-networking",
        "--disable-component-update",
        "--disable-sync",
        "--disable-extensions",
        f"--user-data-dir={out / 'profile'}",
        "--window-size=1024,768",
        # Real time, not --virtual-time-budget: with the replay's animation
        # running, virtual time left Chromium hanging in about half the runs.
        f"--timeout={budget_ms}",
        "--host-resolver-rules=MAP * ~NOTFOUND",
        f"--log-net-log={netlog}",
        f"--screenshot={screenshot}",
        page.resolve().as_uri(),
    ]
    # Should Chromium still hang, each attempt is bounded: kill its whole
    # process group and try again.
    stderr = ""
    for _attempt in range(ATTEMPTS):
        shutil.rmtree(out / "profile", ignore_errors=True)
        screenshot.unlink(missing_ok=True)
        process = subprocess.Popen(
            command,
            stdin=subprocess.DEVNULL,
            stdout=subprocess.DEVNULL,
            stderr=subprocess.PIPE,
            text=True,
            start_new_session=True,
        )
        try:
            _, stderr = process.communicate(timeout=ATTEMPT_TIMEOUT_S)
        except subprocess.TimeoutExpired:
            os.killpg(process.pid, signal.SIGKILL)
            _, stderr = process.communicate()
            stderr = f"(attempt timed out after {ATTEMPT_TIMEOUT_S} s)\n{stderr}"
            continue
        if screenshot.exists():
            break
    assert screenshot.exists(), (
        f"chromium wrote no screenshot in {ATTEMPTS} attempts:\n{stderr[-3000:]}"
    )
    shutil.rmtree(out / "profile", ignore_errors=True)
    return screenshot, _page_requests(netlog)


def _page_requests(netlog: Path) -> list[dict]:
    text = netlog.read_text()
    try:
        log = json.loads(text)
    except json.JSONDecodeError:  # cut short; Chromium documents this may happen
        log = json.loads(text.rstrip().rstrip(",") + "]}")
    names = {v: k for k, v in log["constants"]["logEventTypes"].items()}
    requests = []
    for event in log["events"]:
        params = event.get("params") or {}
        if names.get(event["type"]) != "URL_REQUEST_START_JOB" or "url" not in params:
            continue
        browser_own = params.get("initiator") == "not an origin" and "file:" not in str(
            params.get("network_isolation_key", "")
        )
        if not browser_own:
            requests.append(params)
    return requests


def _orange(rgb: np.ndarray) -> np.ndarray:
    """Pixels of the arm's colour (rgba 1.0 0.5 0.1) under shading."""
    r, g, b = (rgb[..., i].astype(int) for i in range(3))
    return (r > 140) & (g > 40) & (g < 190) & (b < 90) & (r - g > 45) & (g - b > 20)


@pytest.fixture(scope="module")
def opened_replay(tmp_path_factory):
    """A short replay (elbow_sphere, adaptive, 1 s) opened in Chromium."""
    folder = tmp_path_factory.mktemp("browser")
    page = write_replay("elbow_sphere", "adaptive", folder / "replay.html", duration=1.0)
    return _chromium(page, folder / "chromium")


def test_replay_renders_the_arm_offline(opened_replay):
    from PIL import Image

    screenshot, _ = opened_replay
    rgb = np.asarray(Image.open(screenshot).convert("RGB"))
    assert rgb.shape == (768, 1024, 3)
    assert rgb.reshape(-1, 3).std(axis=0).max() > 10, "blank screenshot"
    orange = _orange(rgb)
    # The arm fills ~5 % of the default view; a blank or failed WebGL page has none.
    assert orange.mean() > 0.01, f"arm not drawn: {orange.sum()} orange pixels"


def test_replay_loads_nothing_from_the_network(opened_replay):
    _, requests = opened_replay
    fetched = [r["url"] for r in requests if r["url"].startswith(NETWORK_SCHEMES)]
    assert fetched == []


def test_network_check_sees_page_requests(tmp_path):
    """The net-log check above would see a page that loads from the network."""
    page = tmp_path / "online.html"
    page.write_text(
        '<img src="http://img.example.org/a.png">'
        '<script>fetch("https://api.example.org/data")</script>'
    )
    _, requests = _chromium(page, tmp_path / "chromium", budget_ms=1000)
    fetched = {r["url"] for r in requests if r["url"].startswith(NETWORK_SCHEMES)}
    assert fetched == {"http://img.example.org/a.png", "https://api.example.org/data"}
