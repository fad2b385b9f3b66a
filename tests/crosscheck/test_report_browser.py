"""The report's index.html in a real browser: Debian's ``chromium``, headless, driven through
its DevTools protocol over a loopback websocket (``websocket-client``, the ``test`` extra).

A small report (two scenes, two techniques, both reference kinds, 48 x 48 pixels: real
scanline renders and Mitsuba references, as the report tests' fixtures give) is opened from
disk with the network services of the browser off; the page must log no console error and
throw nothing, every image must decode, the keys must flip what a viewer shows (checked on
the pixels of screenshots, not only on the page's state), the hovered pixel's values must be
the rendered ones (to the 12 bits the page keeps), zoom must scale by whole pixels without
smoothing, and the results table must sort and filter. A screenshot of the comparison view is
saved in the test's temporary folder (its path printed). Skipped where chromium is missing,
except under ``CI=true``, where that fails (``scripts/setup-system.sh`` installs it).
"""

from __future__ import annotations

import base64
import json
import re
import shutil
import subprocess
import threading
import time
import urllib.request
from pathlib import Path

import numpy as np
import pytest
from crosscheck_testing import ROOT

from crosscheck import tables
from tests.conftest import unavailable

SIZE = 48
SCENES = ("scenes/thesis/spheres.toml", "scenes/technique/cube-point.toml")
TECHNIQUES = ("flat", "phong")
#: Every wait on the browser is bounded (seconds).
TIMEOUT = 60
FLAGS = (
    "--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
    "--disable-background-networking", "--disable-component-update", "--disable-sync",
    "--remote-debugging-address=127.0.0.1", "--remote-debugging-port=0", "--window-size=1280,1400",
    "--hide-scrollbars",
)  # fmt: skip


class DevTools:
    """A page of a headless chromium, spoken to through the DevTools protocol (one websocket)."""

    def __init__(self, url: str) -> None:
        import websocket

        self.socket = websocket.create_connection(url, timeout=TIMEOUT, suppress_origin=True)
        self.next_id = 0
        self.events: list[dict] = []

    def call(self, method: str, **params) -> dict:
        self.next_id += 1
        self.socket.send(json.dumps({"id": self.next_id, "method": method, "params": params}))
        deadline = time.monotonic() + TIMEOUT
        while time.monotonic() < deadline:
            message = json.loads(self.socket.recv())
            if message.get("id") == self.next_id:
                if "error" in message:
                    raise AssertionError(f"{method}: {message['error']}")
                return message.get("result", {})
            self.events.append(message)
        raise TimeoutError(method)

    def wait_event(self, method: str) -> dict:
        deadline = time.monotonic() + TIMEOUT
        while time.monotonic() < deadline:
            if found := next((e for e in self.events if e.get("method") == method), None):
                self.events.remove(found)
                return found
            self.events.append(json.loads(self.socket.recv()))
        raise TimeoutError(method)

    def js(self, expression: str):
        """The value of a JavaScript expression (promises awaited); a thrown error fails the test."""
        result = self.call("Runtime.evaluate", expression=expression, awaitPromise=True, returnByValue=True)
        if "exceptionDetails" in result:
            raise AssertionError(f"{expression}: {result['exceptionDetails']}")
        return result["result"].get("value")

    def until(self, expression: str) -> None:
        deadline = time.monotonic() + TIMEOUT
        while not self.js(expression):
            if time.monotonic() > deadline:
                raise TimeoutError(expression)
            time.sleep(0.05)

    def key(self, key: str) -> None:
        code = {" ": "Space", "+": "Equal", "-": "Minus"}.get(
            key, f"Digit{key}" if key.isdigit() else f"Key{key.upper()}"
        )
        vk = {" ": 32, "+": 187, "-": 189}.get(key, ord(key.upper()))
        for kind in ("keyDown", "keyUp"):
            self.call("Input.dispatchKeyEvent", type=kind, key=key, code=code, windowsVirtualKeyCode=vk,
                      text=key if kind == "keyDown" else "")  # fmt: skip

    def screenshot(self, selector: str | None = None) -> bytes:
        params = {"format": "png", "captureBeyondViewport": bool(selector)}
        if selector:
            box = self.js(f"(() => {{ const r = document.querySelector({json.dumps(selector)}).getBoundingClientRect();"
                          " return [r.x + scrollX, r.y + scrollY, r.width, r.height]; })()")  # fmt: skip
            params["clip"] = {"x": box[0], "y": box[1], "width": box[2], "height": box[3], "scale": 1}
        return base64.b64decode(self.call("Page.captureScreenshot", **params)["data"])

    def errors(self) -> list[str]:
        out = []
        for e in self.events:
            method, p = e.get("method"), e.get("params", {})
            if method == "Runtime.exceptionThrown":
                out.append(json.dumps(p["exceptionDetails"])[:500])
            elif method == "Runtime.consoleAPICalled" and p.get("type") in ("error", "assert"):
                out.append(" ".join(str(a.get("value", a.get("description"))) for a in p.get("args", [])))
            elif method == "Log.entryAdded" and p["entry"].get("level") == "error":
                out.append(p["entry"].get("text", ""))
        return out

    def close(self) -> None:
        self.socket.close()


@pytest.fixture
def browser(tmp_path):
    """A headless chromium on a fresh profile; its DevTools page; the process group ended after."""
    executable = shutil.which("chromium") or shutil.which("chromium-browser")
    if executable is None:
        unavailable("Debian's chromium is not installed (scripts/setup-system.sh installs it as root)")
    try:
        import websocket  # noqa: F401
    except ImportError:
        unavailable("websocket-client is not installed (pip install -e '.[test]')")
    profile = tmp_path / "profile"
    process = subprocess.Popen(
        [executable, *FLAGS, f"--user-data-dir={profile}", "about:blank"],
        stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True, start_new_session=True,
    )  # fmt: skip
    tools = None
    try:
        port = _devtools_port(process)
        with urllib.request.urlopen(f"http://127.0.0.1:{port}/json/list", timeout=TIMEOUT) as answer:
            page = next(t for t in json.load(answer) if t["type"] == "page")
        tools = DevTools(page["webSocketDebuggerUrl"])
        for domain in ("Page", "Runtime", "Log"):
            tools.call(f"{domain}.enable")
        yield tools
    finally:
        if tools is not None:
            tools.close()
        _end(process)


def _devtools_port(process: subprocess.Popen) -> int:
    """The port chromium prints on stderr (``DevTools listening on ws://127.0.0.1:PORT/...``)."""
    deadline = time.monotonic() + TIMEOUT
    seen = []
    while time.monotonic() < deadline:
        line = process.stderr.readline()
        if not line and process.poll() is not None:
            break
        seen.append(line)
        if match := re.search(r"DevTools listening on ws://127\.0\.0\.1:(\d+)/", line):
            # keep reading what chromium prints, so that a full pipe never stalls it
            process.drain = threading.Thread(target=lambda: [None for _ in process.stderr], daemon=True)
            process.drain.start()
            return int(match.group(1))
    raise AssertionError("chromium printed no DevTools address: " + "".join(seen)[-2000:])


def _end(process: subprocess.Popen) -> None:
    import os
    import signal

    for sig, wait in ((signal.SIGTERM, 10), (signal.SIGKILL, 10)):
        if process.poll() is not None:
            break
        os.killpg(process.pid, sig)  # the group this test started: the browser and its helpers
        try:
            process.wait(timeout=wait)
        except subprocess.TimeoutExpired:
            continue
    if (drain := getattr(process, "drain", None)) is not None:
        drain.join(timeout=10)  # at the end of chromium's output, now that it has ended
    process.stderr.close()


@pytest.fixture(scope="module")
def small_report(tmp_path_factory, mitsuba, ref_cache):
    """index.html of a two-scene evaluation at SIZE x SIZE, and its rows."""
    from crosscheck import evaluate, report
    from crosscheck.evaluate import Evaluation
    from scanline.scene import load_scene

    rows, scenes = [], {}
    for name in SCENES:
        scene = load_scene(ROOT / name)
        sid = evaluate.scene_id(Path(name))
        scenes[sid] = scene
        for technique in TECHNIQUES:
            frame, _ = evaluate.render_scanline(scene, technique=technique, width=SIZE, height=SIZE, repeats=1)
            for kind in ("same-mesh", "true-surface"):
                rows.append(evaluate.compare_one(scene, scene_name=sid, technique=technique, reference=kind,
                                                 width=SIZE, height=SIZE, cache=ref_cache, frame=frame))  # fmt: skip
    ev = Evaluation(rows, scenes, True, notes=["a note"])
    claims = [{"id": 1, "statement": "a claim", "measured": "measured", "verdict": "confirmed"}]
    out = tmp_path_factory.mktemp("report")
    (out / "index.html").write_text(report.index_html(ev, claims, {"cpu": "test"}, {}), encoding="utf-8")
    return out / "index.html", rows


def _open(browser, path: Path) -> None:
    browser.call("Page.navigate", url=path.resolve().as_uri())
    browser.wait_event("Page.loadEventFired")
    browser.until("document.body.dataset.viewer === 'ready' || document.body.dataset.viewer === 'failed'")
    assert browser.js("document.body.dataset.viewer") == "ready", browser.errors()


def _layers(browser, index: int = 0) -> list[str]:
    """The layers of viewer ``index`` that are displayed (computed style, not the page's flag)."""
    return browser.js(
        f"Array.from(document.querySelectorAll('.viewer')[{index}].querySelectorAll('.layer'))"
        ".filter((el) => getComputedStyle(el).display !== 'none').map((el) => el.className.split('layer-')[1])"
    )


@pytest.mark.parametrize("signed", [False, True])
def test_viewer_buffers_keep_values_to_half_a_step(signed):
    """encode_buffer / decode_buffer (the page decodes the same way): every value within
    half a step of 1/4095 of the largest, zero exactly zero, and smooth images compact."""
    from crosscheck import report

    y, x = np.mgrid[0:40, 0:56] / 40.0
    rgb = np.stack([np.sin(3 * x) * y, x * x, np.zeros_like(x)], axis=-1)
    rgb = rgb - 0.3 if signed else rgb
    buffer = report.encode_buffer(rgb)
    back = report.decode_buffer(buffer, height=40, width=56)
    top = np.abs(rgb).max()
    assert buffer["scale"] == pytest.approx(top / 4095)
    assert np.abs(back - rgb).max() <= 0.5 * buffer["scale"] * (1 + 1e-9)
    assert signed or (back[..., 2] == 0).all()
    assert len(buffer["data"]) < 0.25 * rgb.size * 2  # well under float16's bytes


def _viewer_box(browser) -> list[float]:
    """The first viewer scrolled to the middle of the window: its left, top and width (CSS px, in the window)."""
    return browser.js(
        "(() => { const v = document.querySelector('.viewer'); v.scrollIntoView({block: 'center'});"
        " const r = v.getBoundingClientRect(); return [r.x + v.clientLeft, r.y + v.clientTop, v.clientWidth]; })()"
    )


def test_report_opens_without_errors_and_every_image_decodes(browser, small_report):
    path, rows = small_report
    browser.call("Network.enable")
    _open(browser, path)
    requested = [
        e["params"]["request"]["url"] for e in browser.events if e.get("method") == "Network.requestWillBeSent"
    ]
    # self-contained: the file itself, then data: URLs only (no server, no network)
    assert requested[0] == path.resolve().as_uri() and all(u.startswith("data:") for u in requested[1:]), requested
    decoded = browser.js(
        "Promise.all(Array.from(document.images).map((i) => i.decode().then(() => [i.alt, i.naturalWidth,"
        " i.naturalHeight], () => [i.alt, 0, 0])))"
    )
    assert len(decoded) == 2 * len(rows)  # scanline and reference of each row
    assert all(w == SIZE and h == SIZE for _, w, h in decoded), decoded
    # the difference canvases are drawn: not all black, not all one colour
    spread = browser.js(
        "Array.from(document.querySelectorAll('.layer-difference')).map((c) => {"
        " const d = c.getContext('2d').getImageData(0, 0, c.width, c.height).data;"
        " let lo = 255, hi = 0; for (let i = 0; i < d.length; i += 4) { lo = Math.min(lo, d[i]); hi = Math.max(hi, d[i]); }"
        " return hi - lo; })"
    )
    assert len(spread) == len(rows) and min(spread) > 50, spread
    # the PSNR plot (inline SVG): one mark a row, laid out, each linking to its row's images
    marks = browser.js(
        "Array.from(document.querySelectorAll('#psnr-plot a.mark')).map((a) => {"
        " const b = a.getBBox(); return [a.getAttribute('href'), b.width > 0 && b.height > 0]; })"
    )
    assert sorted(href for href, _ in marks) == sorted("#" + tables.row_anchor(r) for r in rows)
    assert all(shown for _, shown in marks)
    assert browser.errors() == []


def test_keys_flip_the_images(browser, small_report, tmp_path):
    path, _ = small_report
    _open(browser, path)
    shots = {}
    for key, layer in (("1", "scanline"), ("2", "reference"), ("3", "difference")):
        browser.key(key)
        assert _layers(browser) == [layer]
        shots[layer] = browser.screenshot(".viewer")
    assert len(set(shots.values())) == 3  # three different pictures on screen
    browser.key("1")
    browser.key(" ")
    assert _layers(browser) == ["reference"] and _layers(browser, 3) == ["reference"]  # every row in step
    assert browser.screenshot(".viewer") == shots["reference"]
    browser.key(" ")
    assert _layers(browser) == ["scanline"]
    assert browser.screenshot(".viewer") == shots["scanline"]
    browser.key("s")  # swipe: both, the reference clipped
    assert sorted(_layers(browser)) == ["reference", "scanline"]
    assert browser.errors() == []


def test_hover_shows_the_rendered_values_and_zoom_is_by_whole_pixels(browser, small_report, tmp_path):
    path, rows = small_report
    _open(browser, path)
    row = rows[0]
    lit = np.argwhere(row.images["scanline"].max(axis=2) > 0.2)
    want_y, want_x = lit[len(lit) // 2]  # a lit pixel of the first row
    box = _viewer_box(browser)
    step = box[2] / SIZE  # CSS pixels per image pixel at zoom 1
    browser.call("Input.dispatchMouseEvent", type="mouseMoved", x=box[0] + (want_x + 0.5) * step,
                 y=box[1] + (want_y + 0.5) * step)  # fmt: skip
    text = browser.js("document.querySelector('.readout').textContent")
    match = re.match(r"\((\d+), (\d+)\) linear RGB  scanline (.*)  reference (.*)  difference (.*)", text)
    assert match, text
    x, y = int(match.group(1)), int(match.group(2))
    assert (x, y) == (want_x, want_y)
    shown = [np.array([float(v) for v in match.group(k).split()]) for k in (3, 4, 5)]
    truth = [
        row.images["scanline"][y, x],
        row.images["mitsuba"][y, x],
        row.images["scanline"][y, x] - row.images["mitsuba"][y, x],
    ]
    # the buffers keep each value to 1/8190 of their largest (encode_buffer); 4 digits are shown
    scan, diff = row.images["scanline"], row.images["scanline"] - row.images["mitsuba"]
    step_s, step_d = np.abs(scan).max() / 8190, np.abs(diff).max() / 8190
    for got, want, atol in zip(shown, truth, (step_s, step_s + step_d, step_d), strict=True):
        np.testing.assert_allclose(got, want, rtol=5e-4, atol=1.01 * atol)
    # the wheel zooms about the pointer: the same pixel stays under it
    x_css, y_css = box[0] + (want_x + 0.5) * step, box[1] + (want_y + 0.5) * step
    for _ in range(3):
        browser.call("Input.dispatchMouseEvent", type="mouseWheel", x=x_css, y=y_css, deltaX=0, deltaY=-100)
    browser.call("Input.dispatchMouseEvent", type="mouseMoved", x=x_css, y=y_css + 0.01)
    text = browser.js("document.querySelector('.readout').textContent")
    assert text.startswith(f"({want_x}, {want_y}) "), text
    badge = browser.js("document.querySelector('.badge').textContent")
    assert float(badge.rsplit("x", 1)[1]) == pytest.approx(step * 1.25**3, abs=0.01), badge
    # zoom: the stage scales by powers of two, drawn without smoothing
    before = browser.js("document.querySelector('.stage').style.transform")
    browser.key("+")
    after = browser.js("document.querySelector('.stage').style.transform")
    scale = lambda t: float(re.search(r"scale\(([\d.]+)\)", t).group(1))  # noqa: E731
    assert scale(after) == pytest.approx(2 * scale(before))
    assert browser.js("getComputedStyle(document.querySelector('.layer-scanline')).imageRendering") == "pixelated"
    # exposure: one stop up halves the top of the difference's scale
    top = float(browser.js("document.querySelector('.legend .top').textContent"))
    browser.key("]")
    assert float(browser.js("document.querySelector('.legend .top').textContent")) == pytest.approx(top / 2, rel=1e-2)
    assert browser.errors() == []


def test_results_table_sorts_and_filters(browser, small_report):
    path, rows = small_report
    _open(browser, path)
    column = browser.js(
        "Array.from(document.querySelectorAll('#results thead th')).findIndex((th) => th.textContent === 'PSNR dB')"
    )
    assert column >= 0
    cells = f"Array.from(document.querySelectorAll('#results tbody tr')).filter((r) => !r.hidden).map((r) => r.cells[{column}].textContent)"
    browser.js(f"document.querySelectorAll('#results thead th')[{column}].click()")
    ascending = [float(v) for v in browser.js(cells)]
    assert ascending == sorted(ascending) and len(ascending) == len(rows)
    browser.js(f"document.querySelectorAll('#results thead th')[{column}].click()")
    assert [float(v) for v in browser.js(cells)] == sorted(ascending, reverse=True)
    browser.js(
        "const f = document.getElementById('filter'); f.value = 'phong true-surface'; f.dispatchEvent(new Event('input'))"
    )
    shown = browser.js(
        "Array.from(document.querySelectorAll('#results tbody tr')).filter((r) => !r.hidden).map((r) => r.textContent)"
    )
    assert len(shown) == len(SCENES) and all("phong" in r and "true-surface" in r for r in shown)
    sections = browser.js(
        "Array.from(document.querySelectorAll('.row')).filter((s) => getComputedStyle(s).display !== 'none').length"
    )
    assert sections == len(SCENES)
    assert browser.errors() == []


def test_screenshot_of_the_comparison_view(browser, small_report, tmp_path):
    """Difference layer, zoomed in twice, hovered: the picture docs/report.md describes."""
    path, _ = small_report
    _open(browser, path)
    browser.key("3")
    browser.key("+")
    box = _viewer_box(browser)
    browser.call("Input.dispatchMouseEvent", type="mouseMoved", x=box[0] + box[2] * 0.45, y=box[1] + box[2] * 0.5)
    shot = tmp_path / "report-comparison-view.png"
    shot.write_bytes(browser.screenshot())
    print(f"screenshot: {shot}")
    assert shot.stat().st_size > 10_000 and shot.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert browser.errors() == []
