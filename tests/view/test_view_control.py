"""`host run --view-control`: STOP, ARM and teleop from the live view (issue 15 item 4).

Over HTTP: what is refused (no token, a wrong one, another Origin, another Host, GET) and
that a refused request changes nothing; in headless Chromium over the DevTools pipe, with
real key and mouse events: the arrow key drives the simulated robot (true pose from the
plant), letting go stops it, losing focus stops it, the STOP button and Space halt it from the
next step on (steps.csv), ARM hands back to the controller, the page without the token is
refused. The screenshot of the controls is kept at tests/output/live_view_controls.png.
"""

from __future__ import annotations

import json
import os
import time
import urllib.error
import urllib.request

import numpy as np
import pytest

from host.runlog import read_steps
from view_cdp import CHROMIUM, Chromium
from view_helpers import OUTPUT, start_with_view


@pytest.fixture(scope="module")
def control_run(tmp_path_factory):
    folder = tmp_path_factory.mktemp("control") / "run"
    run = start_with_view(["run", "--sim", "--feedback", "state", "--duration", "600", "--log", str(folder),
                           "--view-control"])
    base, _, fragment = run.url.partition("#")
    assert fragment.startswith("token="), run.url
    run.base, run.token, run.folder = base, fragment[len("token="):], folder
    yield run
    run.stop()


def _post(base: str, action: str, token: str | None, body: dict | None = None,
          headers: dict | None = None) -> tuple[int, bytes]:
    h = {"Content-Type": "application/json", **(headers or {})}
    if token is not None:
        h["X-Control-Token"] = token
    req = urllib.request.Request(base + "control/" + action, data=json.dumps(body or {}).encode(), headers=h,
                                 method="POST")
    try:
        with urllib.request.urlopen(req, timeout=30) as r:
            return r.status, r.read()
    except urllib.error.HTTPError as exc:
        return exc.code, exc.read()


def _state(base: str) -> dict:
    with urllib.request.urlopen(base + "state.json?since=999999999", timeout=30) as r:
        return json.loads(r.read())


def _wait(predicate, timeout_s: float = 60.0):
    """Poll until true; the cap only keeps a broken build from hanging (no timing is asserted)."""
    deadline = time.monotonic() + timeout_s
    while True:
        value = predicate()
        if value or time.monotonic() > deadline:
            return value
        time.sleep(0.05)


def test_control_requests_without_the_token_or_from_elsewhere_are_refused(control_run):
    base, token = control_run.base, control_run.token
    before = _state(base)["control"]
    assert before["mode"] == "auto"
    assert _post(base, "stop", None)[0] == 403
    assert _post(base, "stop", token[:-1] + ("x" if token[-1] != "x" else "y"))[0] == 403
    status, answer = _post(base, "stop", token, headers={"Origin": "http://evil.example"})
    assert status == 403 and b"Origin" in answer
    assert _post(base, "stop", token, headers={"Host": "evil.example"})[0] == 403  # DNS rebinding
    with pytest.raises(urllib.error.HTTPError) as exc:
        urllib.request.urlopen(base + "control/stop", timeout=30)  # GET
    assert exc.value.code == 405
    assert _post(base, "teleop", token, {"forward": "fast"})[0] == 400
    assert _post(base, "teleop", token, {"forward": 1e999})[0] == 400  # JSON's infinity
    assert _post(base, "nope", token)[0] == 404
    after = _state(base)["control"]
    assert after["mode"] == "auto" and after["counts"] == before["counts"], "a refused request changed the mode"
    # the same page and token from the page's own origin work
    status, answer = _post(base, "arm", token, headers={"Origin": base.rstrip("/")})
    assert status == 200 and json.loads(answer)["mode"] == "auto"


def test_a_missing_heartbeat_stops_the_robot(control_run):
    base, token = control_run.base, control_run.token
    assert _post(base, "teleop", token, {"forward": 0.0, "turn": 0.5})[0] == 200  # once, never renewed
    assert _wait(lambda: _state(base)["control"]["mode"] == "stopped"), "teleop went on without a heartbeat"
    assert _state(base)["control"]["counts"]["deadman"] >= 1
    assert _post(base, "arm", token)[0] == 200


def test_views_without_control_have_no_control_endpoints():
    from host.view import ViewConfig, ViewPublisher, ViewServer
    from test_view_unit import _top_down

    server = ViewServer(ViewPublisher(), _top_down(), ViewConfig(port=0))
    server.start()
    try:
        assert server.token == "" and server.control_url == server.url
        assert _post(server.url, "stop", "")[0] == 404
        assert _state(server.url)["control"] is None
    finally:
        server.close()


# ---------------------------------------------------------------------------- in Chromium
if CHROMIUM is None and os.environ.get("REQUIRE_CHROMIUM") == "1":
    raise RuntimeError("chromium is required (REQUIRE_CHROMIUM=1) but not installed: tools/install-system-deps.sh")

READY = """(() => document.body && document.body.dataset.control === 'on' && document.body.dataset.mode
            && +(document.body.dataset.samples || 0) > 5 ? document.body.dataset.mode : null)()"""
RECT = """(id => { const r = document.getElementById(id).getBoundingClientRect();
                   return [r.left + r.width / 2, r.top + r.height / 2, r.left, r.top, r.width, r.height]; })"""
LAST = "document.body.dataset.lastControl ? JSON.parse(document.body.dataset.lastControl) : null"
KEYS = {"ArrowUp": 38, "Space": 32}


def _key(browser: Chromium, kind: str, code: str) -> None:
    key = " " if code == "Space" else code
    browser.call("Input.dispatchKeyEvent", type=kind, code=code, key=key, windowsVirtualKeyCode=KEYS[code],
                 nativeVirtualKeyCode=KEYS[code])


def _click(browser: Chromium, element_id: str) -> None:
    x, y = browser.evaluate(f"({RECT})('{element_id}')")[:2]
    for kind in ("mousePressed", "mouseReleased"):
        browser.call("Input.dispatchMouseEvent", type=kind, x=x, y=y, button="left", clickCount=1)


def _last_after(browser: Chromium, action: str, previous: dict | None) -> dict:
    last = browser.wait_for(f"(() => {{ const l = {LAST}; return l && l.action === '{action}' "
                            f"&& JSON.stringify(l) !== '{json.dumps(previous, separators=(',', ':'))}' ? l : null; }})()",
                            timeout_s=30)
    assert last and last["status"] == 200, last
    return last


def _mode(base: str) -> str:
    return _state(base)["control"]["mode"]


def _pose(base: str) -> np.ndarray:
    return np.array(_state(base)["now"]["pose_measured"][:2])  # state feedback: the plant's true pose


@pytest.mark.skipif(CHROMIUM is None, reason="chromium is not installed (tools/install-system-deps.sh)")
def test_stop_teleop_and_arm_from_the_page(control_run):
    base = control_run.base
    browser = Chromium(width=1280, height=900)
    try:
        browser.navigate(control_run.url)
        assert browser.wait_for(READY, timeout_s=90) == "auto", "the controls never appeared"
        # without the token (the page itself, its own origin): refused
        assert browser.call("Runtime.evaluate", awaitPromise=True, returnByValue=True, expression=(
            "fetch('control/stop', {method: 'POST', body: '{}'}).then(r => r.status)"))["result"]["value"] == 403

        # teleop: hold the up arrow; the robot drives (and the controller waits)
        start = _pose(base)
        _key(browser, "keyDown", "ArrowUp")
        assert _wait(lambda: _mode(base) == "teleop"), "the arrow key did not start teleop"
        assert _wait(lambda: np.linalg.norm(_pose(base) - start) > 0.05, 30), "teleop did not move the robot"
        assert _mode(base) == "teleop"  # the page's heartbeat kept it alive
        _key(browser, "keyUp", "ArrowUp")
        assert _wait(lambda: _mode(base) == "stopped"), "letting go did not stop it"
        # losing focus while a key is held stops it too
        _key(browser, "keyDown", "ArrowUp")
        assert _wait(lambda: _mode(base) == "teleop")
        browser.evaluate("window.dispatchEvent(new Event('blur'))")
        assert _wait(lambda: _mode(base) == "stopped"), "losing focus did not stop it"
        _key(browser, "keyUp", "ArrowUp")

        stops = []
        last = None
        for how in ("button", "space"):
            _click(browser, "arm")
            last = _last_after(browser, "arm", last)
            assert _wait(lambda: _mode(base) == "auto" and _state(base)["now"]["moving"]), "ARM did not hand back"
            time.sleep(0.5)  # (let it drive a few steps: what STOP must then halt)
            if how == "button":
                _click(browser, "stop")
            else:
                _key(browser, "keyDown", "Space")
                _key(browser, "keyUp", "Space")
            last = _last_after(browser, "stop", last)
            stops.append(last["steps"])
            assert _wait(lambda: _mode(base) == "stopped")
        x, y, w, h = [round(v) for v in browser.evaluate(f"({RECT})('controls')")[2:]]
        png = browser.call("Page.captureScreenshot", format="png", clip={"x": x - 8, "y": y - 8, "width": w + 16,
                                                                         "height": h + 16, "scale": 1})["data"]
    finally:
        browser.close()
    import base64

    OUTPUT.mkdir(parents=True, exist_ok=True)
    (OUTPUT / "live_view_controls.png").write_bytes(base64.b64decode(png))

    # the run log: who drove, and STOP from the next step on
    _wait(lambda: len(read_steps(control_run.folder)["t_s"]) > stops[-1] + 3)
    cols = read_steps(control_run.folder)
    events = (control_run.folder / "events.log").read_text()
    drove = np.flatnonzero(cols["driver"] == 1)
    # (teleop held until the robot moved 5 cm: 8 steps at the teleop speed, more when the page is slow)
    assert len(drove) > 3 and np.all(cols["moving"][drove] == 0)
    assert "teleop (browser) released: stopped" in events and "teleop (browser) page lost focus: stopped" in events
    stop_times = [float(line.split()[0]) for line in events.splitlines() if line.endswith("operator STOP (browser)")]
    for n in stops:
        # n rows were logged when STOP arrived; the step in progress may have read the mailbox just
        # before, so the next one (row n + 1) is the latest that may still drive: within one period
        assert cols["moving"][n - 3:n].all(), "it was not driving before STOP"
        duty = np.abs(cols["duty_r"][n + 1:n + 4]) + np.abs(cols["duty_l"][n + 1:n + 4])
        assert np.all(duty == 0) and not cols["moving"][n + 1:n + 4].any(), (
            f"still driving after the STOP answered at {n} rows: t {cols['t_s'][n - 2:n + 4].tolist()}, "
            f"moving {cols['moving'][n - 2:n + 4].tolist()}, events {events.splitlines()[-8:]}, "
            f"the view's step count now {_state(base)['steps']} against {len(read_steps(control_run.folder)['t_s'])} rows")
        assert any(abs(ts - cols["t_s"][k]) < 2e-3 for ts in stop_times for k in (n, n + 1)), (n, stop_times)
