"""The rerun web viewer, in a real browser: what a person sees when opening a replay recording.

The test makes the project's own recording (``fullcar_mj.replay --duration 5 --rrd run.rrd``, in
process), serves rerun's web viewer on loopback ports only (``rerun --serve-web --bind 127.0.0.1
--web-viewer-port P1 --port P2``) and the recording from a loopback HTTP server, loads the viewer
with the recording (``?url=http://127.0.0.1:P3/run.rrd``) in Debian's headless chromium (driven by
playwright; software WebGL through SwiftShader), waits until the data is drawn and checks the
screenshot against one of the same viewer showing a recording with the same default blueprint and
no data:

1. the page loaded without viewer errors in the browser console;
2. the 3-D view shows the car: the body's colour in a meaningful number of pixels; the framing of
   the default blueprint's three-quarter eye (``rerun_log.car_view``): the whole scene (body,
   wheels, road patches) well inside the view, the body box not filling it and seen from above
   (its top face and two sides); the fr and rl road patches' colours drawn;
3. the four time-series panels and the seven Poincare panels are not empty (their line colours /
   their dark points, against the empty viewer); z_s and the road show all the run's forcing
   cycles (the whole run, not a window at the time cursor); each Poincare panel draws its points
   where the recorded (x, dx/dt) put them with y upward inside its drawn axes.

The screenshot of a passing run is kept in the test's temporary folder; with
FULLCAR_UPDATE_FIGURES=1 it is also written to docs/figures/viewer.png (shown in the README), so a
plain test run leaves the tracked files alone (``make figures`` does that). It needs /usr/bin/chromium (``apt-get install chromium``; ``make test`` installs it when run as
root) and the playwright package (the ``test`` extra); without them it fails saying so.
"""

from __future__ import annotations

import contextlib
import http.server
import io
import os
import shutil
import signal
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path
from urllib.parse import quote

import numpy as np
import pytest
import rerun as rr
from PIL import Image

from analysis.recording import load_points, read_meta
from fullcar_mj import replay
from fullcar_mj.shell import cli, rerun_log
from fullcar_mj.model import COORDINATES

ROOT = Path(__file__).resolve().parents[1]
FIGURE = ROOT / "docs" / "figures" / "viewer.png"
#: Debian's chromium package (else a `chromium` on PATH)
CHROMIUM = "/usr/bin/chromium"
if not os.path.exists(CHROMIUM):
    CHROMIUM = shutil.which("chromium") or CHROMIUM
RERUN = Path(sys.executable).parent / "rerun"
VIEWPORT = {"width": 1600, "height": 900}
#: software WebGL (SwiftShader): headless Chromium on a machine without a GPU
CHROMIUM_ARGS = ["--use-angle=swiftshader", "--enable-unsafe-swiftshader"]
DURATION = 5.0  # simulated seconds of the recording: ~2000 samples, 15 Poincare points

#: bounded waits [s]: server start, page load, data drawn
SERVER_START_S, PAGE_LOAD_S, DRAWN_S = 20.0, 45.0, 60.0

# thresholds, in pixels of the 1600 x 900 screenshot (measured on this machine, rerun 0.41,
# chromium 156; docs/recording.md lists them)
BODY_MIN_PIXELS = 20_000  # the body box (measured 68 000 - 82 000 as it moves, of the 685 x 811 px view)
BODY_MAX_FRACTION = 0.5  # ... of the 3-D view's area: framed, not filling it
SCENE_MARGIN_PX = 40  # the whole scene stays this far inside the 3-D view's edges (measured >= 70)
BODY_MAX_WIDTH = 0.8  # the body box's width in the view, a fraction of the view's (measured 0.73)
BODY_MIN_ASPECT = 0.45  # its height / width: seen from above, top face and two sides (measured 0.67)
# (the former default eye, low and from the side, gave a scene 14 px from the edge, width 0.84,
# aspect 0.30)
PATCH_MIN_PIXELS = 100  # each of the fr (blue) and rl (orange) road patches (measured 300 - 410)
SERIES_MIN_PIXELS = 400  # coloured line pixels per time-series panel (measured 3 400 - 15 800; empty 0)
POINCARE_MIN_PIXELS = 30  # dark point pixels per Poincare panel (measured 148 - 163; empty 0)
EMPTY_MAX_FRACTION = 0.1  # the empty viewer has at most this fraction of those pixels
POINCARE_HIT_FRACTION = 0.8  # recorded points drawn where y upward puts them (measured 1.0; y down 0 - 0.53)
WHOLE_RUN_CYCLES = 0.75  # fraction of the run's 16 forcing cycles seen in z_s and road (measured 14, 14.5)


# ------------------------------------------------------------------------------------------------
# requirements: a failure that says what to install, never a skip


def _require_browser():
    missing = []
    if not os.access(CHROMIUM, os.X_OK):
        missing.append(f"Debian's chromium at {CHROMIUM} (as root: `apt-get install -y --no-install-recommends "
                       "chromium`, which `make test` runs when chromium is missing)")
    try:
        import playwright.sync_api  # noqa: F401
    except ImportError:
        missing.append("the playwright Python package (`.venv/bin/pip install -e '.[test]'`; it downloads no browser)")
    if not RERUN.exists():
        missing.append(f"the rerun executable next to the interpreter ({RERUN}; `pip install rerun-sdk`)")
    if missing:
        pytest.fail("the browser test of the viewer needs " + " and ".join(missing), pytrace=False)


# ------------------------------------------------------------------------------------------------
# the viewer server, on loopback only


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _listening(port: int) -> set[str]:
    """Local addresses (hex, as in /proc/net/tcp{,6}) of the sockets listening on `port`."""
    out = set()
    for name in ("/proc/net/tcp", "/proc/net/tcp6"):
        with contextlib.suppress(OSError):
            for line in Path(name).read_text().splitlines()[1:]:
                f = line.split()
                addr, p = f[1].rsplit(":", 1)
                if f[3] == "0A" and int(p, 16) == port:  # 0A = LISTEN
                    out.add(addr)
    return out


LOOPBACK = {"0100007F", "00000000000000000000000001000000"}  # 127.0.0.1, ::1


def _wait_listening(port: int, proc=None, log: Path | None = None):
    """Until something accepts connections on 127.0.0.1:`port` (SERVER_START_S at most); then
    check that every socket listening on that port is bound to loopback."""
    deadline = time.monotonic() + SERVER_START_S
    while True:
        if proc is not None and proc.poll() is not None:
            pytest.fail(f"rerun --serve-web exited ({proc.returncode}): {log.read_text()[-2000:]}")
        with contextlib.suppress(OSError), socket.create_connection(("127.0.0.1", port), timeout=0.5):
            break
        if time.monotonic() > deadline:
            pytest.fail(f"nothing listens on 127.0.0.1:{port} after {SERVER_START_S:g} s")
        time.sleep(0.1)
    bound = _listening(port)
    assert bound and bound <= LOOPBACK, f"port {port} is listened on at {bound}, not on loopback only"


@contextlib.contextmanager
def viewer_server(log: Path):
    """rerun's web viewer, ``rerun --serve-web --bind 127.0.0.1`` on two free loopback ports (the
    page, its gRPC proxy); yields (web port, gRPC port). It runs in its own process group, which is
    killed on the way out, also after a failure.

    It is given no recording: rerun 0.41's server keeps one core at 100 % for as long as it serves a
    file given on its command line (or on stdin; measured here, idle without one), which on two
    cores doubled the test's time. The page opens the recording from file_server instead."""
    web, grpc = _free_port(), _free_port()
    cmd = [str(RERUN), "--serve-web", "--bind", "127.0.0.1", "--web-viewer-port", str(web), "--port", str(grpc)]
    with open(log, "wb") as out:
        proc = subprocess.Popen(cmd, stdin=subprocess.DEVNULL, stdout=out, stderr=subprocess.STDOUT,
                                start_new_session=True)
    try:
        for port in (web, grpc):
            _wait_listening(port, proc, log)
        yield web, grpc
    finally:
        # SIGINT first: the `rerun` wrapper (Python) then reaps the server binary it started
        for sig in (signal.SIGINT, signal.SIGKILL):
            with contextlib.suppress(ProcessLookupError):
                os.killpg(proc.pid, sig)
            try:
                proc.wait(timeout=5)
                break
            except subprocess.TimeoutExpired:
                continue


@contextlib.contextmanager
def file_server(files: dict[str, Path]):
    """The recordings `files` ({name: path}) over HTTP on a free loopback port, for the viewer to
    open (``?url=http://127.0.0.1:PORT/NAME``; cross-origin, hence the CORS header); yields the port."""

    class Handler(http.server.BaseHTTPRequestHandler):
        def do_GET(self):
            path = files.get(self.path.lstrip("/"))
            if path is None:
                self.send_error(404)
                return
            data = path.read_bytes()
            self.send_response(200)
            self.send_header("Content-Type", "application/octet-stream")
            self.send_header("Content-Length", str(len(data)))
            self.send_header("Access-Control-Allow-Origin", "*")
            self.end_headers()
            self.wfile.write(data)

        def log_message(self, *args):
            pass

    httpd = http.server.ThreadingHTTPServer(("127.0.0.1", 0), Handler)
    thread = threading.Thread(target=httpd.serve_forever, kwargs={"poll_interval": 0.2}, daemon=True)
    thread.start()
    try:
        _wait_listening(httpd.server_address[1])
        yield httpd.server_address[1]
    finally:
        httpd.shutdown()
        httpd.server_close()
        thread.join(timeout=5)


# ------------------------------------------------------------------------------------------------
# the page in chromium


def viewer_url(web: int, files: int, name: str) -> str:
    """The web viewer served on port `web`, opening the recording `name` of the file server on
    port `files`; light theme (the colours below), nothing persisted in the browser between pages."""
    rrd = quote(f"http://127.0.0.1:{files}/{name}", safe="")
    return f"http://127.0.0.1:{web}/?url={rrd}&theme=light&persist=0"


class Page:
    """One viewer page: console errors, blocked requests, screenshots as arrays."""

    def __init__(self, context, url: str, ports):
        self.errors, self.page_errors, self.blocked, self.failed_local = [], [], [], []
        self.page = context.new_page()
        self.page.set_default_timeout(30_000)
        local = tuple(f"http://127.0.0.1:{p}/" for p in ports)

        # the page may talk to the loopback servers only: the viewer also asks the internet for
        # its fonts, the latest release, the examples and telemetry; those requests are blocked here
        # (this machine has no route there anyway) and show up as the known-harmless console errors
        # that viewer_errors allows
        def route(r):
            if r.request.url.startswith(local):
                r.continue_()
            else:
                self.blocked.append(r.request)
                r.abort("blockedbyclient")

        self.page.route("**/*", route)
        # the viewer logs at debug level to the console (tens of thousands of shader-compiler lines
        # at start-up); handing them to playwright costs seconds of CPU, and only errors count here
        self.page.add_init_script("console.debug = () => {};")
        self.page.on("console", lambda m: self.errors.append(m) if m.type == "error" else None)
        self.page.on("pageerror", lambda e: self.page_errors.append(str(e)))
        self.page.on("requestfailed", lambda r: self.failed_local.append(r.url) if r.url.startswith(local) else None)
        self.page.goto(url, wait_until="load", timeout=PAGE_LOAD_S * 1000)

    def shot(self) -> tuple[np.ndarray, bytes]:
        png = self.page.screenshot(type="png")
        return np.asarray(Image.open(io.BytesIO(png)).convert("RGB")).astype(np.int16), png

    def viewer_errors(self) -> list[str]:
        """Console errors other than the known-harmless ones: a blocked external request logs
        "Failed to load resource: net::ERR_BLOCKED_BY_CLIENT" at its URL, and the viewer's own fetch
        of it (release check, examples manifest, telemetry) "TypeError: Failed to fetch" (one per
        blocked fetch at most). Everything else - a wasm panic, a wgpu/renderer error, a failed
        request to the local servers, an uncaught exception - is a viewer error."""
        blocked_urls = {r.url for r in self.blocked}
        fetches = sum(r.resource_type == "fetch" for r in self.blocked)
        bad = [f"uncaught: {e}" for e in self.page_errors] + [f"request failed: {u}" for u in self.failed_local]
        for m in self.errors:
            text = m.text.strip()
            if text.startswith("Failed to load resource: net::ERR_BLOCKED_BY_CLIENT") and \
                    (m.location or {}).get("url") in blocked_urls:
                continue
            if text.startswith("TypeError: Failed to fetch") and fetches > 0:
                fetches -= 1
                continue
            bad.append(text[:500])
        return bad


# ------------------------------------------------------------------------------------------------
# the layout and the pixels


def _is_separator(a):
    return np.all(np.abs(a - 223) <= 4, axis=-1)  # rerun's light-theme panel separators (223, 223, 223)


def _runs(idx) -> list[int]:
    """First index of every run of consecutive indices."""
    idx = list(idx)
    return [i for k, i in enumerate(idx) if k == 0 or idx[k - 1] != i - 1]


def layout(img) -> dict:
    """Panel rectangles (x0, y0, x1, y1), found from the separator lines of the screenshot: the
    default blueprint is car | 4 time series | 2 columns of Poincare panels, between the top bar and
    the time panel."""
    h, w, _ = img.shape
    rows = _runs(np.flatnonzero(_is_separator(img).mean(axis=1) > 0.9))
    assert len(rows) >= 2, "no viewer layout on the page (no top bar / time panel separators)"
    top, bottom = rows[0], rows[-1]
    sep = _is_separator(img[top + 1:bottom])
    cols = _runs(np.flatnonzero(sep.mean(axis=0) > 0.9))
    assert len(cols) == 3, f"expected 3 vertical separators (car | series | 2 Poincare columns), found {cols}"
    xs = [0, *cols, w]

    def split(x0, x1):
        r = _runs(np.flatnonzero(_is_separator(img[top + 1:bottom, x0 + 5:x1 - 5]).mean(axis=1) > 0.9) + top + 1)
        ys = [top, *r, bottom]
        return [(x0 + 1, ys[k] + 1, x1, ys[k + 1]) for k in range(len(ys) - 1)]

    series = split(xs[1], xs[2])
    poincare = [p for pair in zip(split(xs[2], xs[3]), split(xs[3], xs[4])) for p in pair][:len(COORDINATES)]
    assert len(series) == 4 and len(poincare) == len(COORDINATES), (series, poincare)
    return {"car": (xs[0], top + 1, xs[1], bottom), "series": series, "poincare": poincare}


TITLE_PX = 24  # a view's title bar


def _crop(img, box, title=True):
    x0, y0, x1, y1 = box
    return img[y0 + (TITLE_PX if title else 0):y1, x0:x1]


def body_mask(a):
    """The body box, rgba (190, 40, 30, 200), as the viewer shades it: (130-185, 50-75, 40-65)."""
    r, g, b = a[..., 0], a[..., 1], a[..., 2]
    return (r >= 110) & (r <= 215) & (r - g >= 60) & (r - b >= 60)


def coloured(a):
    return a.max(axis=-1) - a.min(axis=-1) >= 60


def dark(a):
    """The Poincare points, (20, 20, 20) (the viewer's own texts are >= (38, 38, 38))."""
    return a.max(axis=-1) <= 32


def car_check(img, box) -> dict:
    a = _crop(img, box)
    body = body_mask(a)
    h, w = body.shape
    ys, xs = np.nonzero(body)
    scene = coloured(a) | (a.max(axis=-1) <= 80)  # everything drawn but the light grey ground grid
    sy, sx = np.nonzero(scene)
    blue = (a[..., 2] - a[..., 0] >= 80) & (a[..., 2] >= 150)  # fr patch (60, 120, 230)
    orange = (a[..., 0] >= 200) & (a[..., 1] >= 120) & (a[..., 1] <= 200) & (a[..., 2] <= 110)  # rl (240, 170, 40)
    return {"body": int(body.sum()), "body_fraction": float(body.mean()),
            "body_bbox": (xs.min(), ys.min(), xs.max(), ys.max()) if len(xs) else None,
            "scene_bbox": (sx.min(), sy.min(), sx.max(), sy.max()) if len(sx) else None,
            "size": (w, h), "blue": int(blue.sum()), "orange": int(orange.sum())}


def poincare_fit(a, xy) -> dict:
    """Where the panel `a` (title cut off) draws the recorded points `xy` ((N, 2), data): the
    frame of the unit square is the grey L of /poincare/<coord>/axes (its left and bottom edges);
    predicted pixels for y upward and, for contrast, y downward; the fraction of each with a dark
    pixel within 3 px."""
    grey = np.all((a >= 85) & (a <= 150), axis=-1) & (a.max(axis=-1) - a.min(axis=-1) <= 10)
    left, bottom = int(np.argmax(grey.mean(axis=0))), int(np.argmax(grey.mean(axis=1)))

    on = grey | (a.max(axis=-1) <= 80)  # a point drawn on an axis hides it there

    def run(line, start, step):  # end of the run of axis pixels from `start` (gaps of 2 px allowed)
        i, gap = start, 0
        while 0 <= i + step < len(line) and gap <= 2:
            i += step
            gap = 0 if line[i] else gap + 1
        return i - step * gap

    right = run(on[bottom], left, +1)
    top = bottom - (right - left)  # the 2-D view has equal axis scales: the unit square is square
    assert right - left >= 40 and bottom - run(on[:, left], bottom, -1) >= 0.7 * (right - left), \
        f"no axes frame in the panel (left {left}, bottom {bottom}, right {right})"
    d = dark(a)
    lo, hi = xy.min(axis=0), xy.max(axis=0)
    span = np.where(hi - lo > 0, hi - lo, 1.0)
    u = (xy[:, 0] - lo[0]) / span[0]
    w = (xy[:, 1] - lo[1]) / span[1]  # 0 at the lowest value

    def hits(wy):
        px = np.rint(left + u * (right - left)).astype(int)
        py = np.rint(bottom - wy * (bottom - top)).astype(int)
        n = 0
        for x, y in zip(px, py):
            n += bool(d[max(y - 3, 0):y + 4, max(x - 3, 0):x + 4].any())
        return n / len(xy)

    return {"frame": (left, top, right, bottom), "up": hits(w), "down": hits(1 - w)}


def measure(img, lay) -> dict:
    return {"car": car_check(img, lay["car"]),
            "series": [int(coloured(_crop(img, b)).sum()) for b in lay["series"]],
            "poincare": [int(dark(_crop(img, b)).sum()) for b in lay["poincare"]]}


def drawn(m) -> bool:
    return (m["car"]["body"] >= BODY_MIN_PIXELS and min(m["series"]) >= SERIES_MIN_PIXELS
            and min(m["poincare"]) >= POINCARE_MIN_PIXELS)


def settled(m1, m2) -> bool:
    def close(a, b, rel):
        return abs(a - b) <= rel * max(a, b, 1)
    # the car may move (the viewer plays the recording), the series and point clouds may not
    return (close(m1["car"]["body"], m2["car"]["body"], 0.1) and m1["poincare"] == m2["poincare"]
            and all(close(a, b, 0.01) for a, b in zip(m1["series"], m2["series"])))


def cycles(a) -> float:
    """Oscillations of the curves of a time-series panel `a` (title cut off) across its width: the
    mean row of the coloured pixels of each column, crossing its median (with hysteresis)."""
    c = coloured(a)
    y = np.array([np.flatnonzero(col).mean() for col in c.T if col.any()])
    mid, amp = np.median(y), np.percentile(y, 90) - np.percentile(y, 10)
    state, crossings = 0, 0
    for v in y:
        s = 1 if v > mid + 0.2 * amp else -1 if v < mid - 0.2 * amp else 0
        if s and s != state:
            crossings += state != 0
            state = s
    return crossings / 2


# ------------------------------------------------------------------------------------------------


def _recordings(tmp_path) -> tuple[Path, Path]:
    run = tmp_path / "run.rrd"
    rc = cli.run(replay.main, ["--duration", str(DURATION), "--rrd", str(run)])
    assert rc == 0 and run.is_file()
    # the reference: the same default blueprint without the project's data; one scalar that no
    # view shows spans the same time, so that the viewer lays out the same time panel
    empty = tmp_path / "empty.rrd"
    with rerun_log.open_recording(empty, meta={"job": "replay"}) as rec:
        t = np.linspace(0.0, DURATION, 11)
        rec.send_columns("/reference", indexes=[rr.TimeColumn("time", duration=t)],
                         columns=rr.Scalars.columns(scalars=np.zeros_like(t)))
    return run, empty


def _wait_drawn(page: Page):
    """Screenshots until the data is drawn and the drawing has settled (two screenshots in a row
    measure the same: the recording has been streamed in full), DRAWN_S at most:
    (image, png, layout, measurements)."""
    deadline = time.monotonic() + DRAWN_S
    last = None
    while True:
        img, png = page.shot()
        with contextlib.suppress(AssertionError):
            lay = layout(img)
            m = measure(img, lay)
            if last is not None and last[3] is not None and drawn(m) and settled(last[3], m):
                return img, png, lay, m
            last = (img, png, lay, m)
        if time.monotonic() > deadline:
            return last or (img, png, None, None)
        time.sleep(0.5)


def _wait_layout(page: Page):
    """Screenshots until the viewer shows the blueprint's layout (PAGE_LOAD_S at most), then one
    more (the empty viewer has nothing else to draw)."""
    deadline = time.monotonic() + PAGE_LOAD_S
    while True:
        img, png = page.shot()
        try:
            layout(img)
            break
        except AssertionError:
            if time.monotonic() > deadline:
                raise
            time.sleep(0.5)
    time.sleep(0.5)
    img, png = page.shot()
    return img, png, layout(img)


def test_the_viewer_shows_the_car_the_series_and_the_poincare_maps(tmp_path, monkeypatch):
    _require_browser()
    from playwright.sync_api import sync_playwright

    monkeypatch.setenv("FULLCAR_NO_PROGRESS", "1")
    t0 = time.monotonic()
    run, empty = _recordings(tmp_path)
    points = load_points(run)
    stages = {"recordings": time.monotonic() - t0}
    with contextlib.ExitStack() as stack:
        web, grpc = stack.enter_context(viewer_server(tmp_path / "rerun-serve-web.log"))
        files = stack.enter_context(file_server({"run.rrd": run, "empty.rrd": empty}))
        pw = stack.enter_context(sync_playwright())
        browser = pw.chromium.launch(executable_path=CHROMIUM, headless=True, args=CHROMIUM_ARGS, timeout=30_000)
        stack.callback(browser.close)
        context = browser.new_context(viewport=VIEWPORT)
        page = Page(context, viewer_url(web, files, "run.rrd"), (web, grpc, files))
        stages["page"] = time.monotonic() - t0
        img, png, lay, m = _wait_drawn(page)
        stages["drawn"] = time.monotonic() - t0
        errors = page.viewer_errors()
        page.page.close()
        (tmp_path / "viewer.png").write_bytes(png)
        page = Page(context, viewer_url(web, files, "empty.rrd"), (web, grpc, files))
        img0, png0, lay0 = _wait_layout(page)
        stages["empty"] = time.monotonic() - t0
        errors0 = page.viewer_errors()
        page.page.close()
        (tmp_path / "viewer-empty.png").write_bytes(png0)
    where = f"(screenshots in {tmp_path}; times {stages})"

    # (1) no viewer errors in the console
    assert not errors, f"viewer errors in the browser console {where}:\n" + "\n".join(errors)
    assert not errors0, "viewer errors in the browser console (empty recording):\n" + "\n".join(errors0)
    assert lay is not None and m is not None, f"no viewer layout on the page after {DRAWN_S:g} s {where}"
    assert drawn(m), f"the data was not drawn within {DRAWN_S:g} s: {m} {where}"
    m0 = measure(img0, lay0)

    # (2) the 3-D view shows the car, framed whole from the default eye
    car, (w, h) = m["car"], m["car"]["size"]
    assert car["body"] >= BODY_MIN_PIXELS and car["body"] >= 20 * max(m0["car"]["body"], 1), (car, m0["car"], where)
    assert car["body_fraction"] <= BODY_MAX_FRACTION, f"the body fills the 3-D view: {car} {where}"
    x0, y0, x1, y1 = car["scene_bbox"]
    assert x0 >= SCENE_MARGIN_PX and y0 >= SCENE_MARGIN_PX and x1 < w - SCENE_MARGIN_PX and \
        y1 < h - SCENE_MARGIN_PX, f"the car/wheels/road patches reach the 3-D view's edge: {car} {where}"
    bx0, by0, bx1, by1 = car["body_bbox"]
    assert bx1 - bx0 <= BODY_MAX_WIDTH * w, f"the body box fills the 3-D view's width: {car} {where}"
    assert by1 - by0 >= BODY_MIN_ASPECT * (bx1 - bx0), \
        f"the body box is not seen from above (three-quarter view): {car} {where}"
    assert car["blue"] >= PATCH_MIN_PIXELS and car["orange"] >= PATCH_MIN_PIXELS, \
        f"road patches fr (blue) / rl (orange) not visible: {car} {where}"

    # (3) time series and Poincare panels are not empty, against the empty viewer
    fits = {}
    for k, (n, n0) in enumerate(zip(m["series"], m0["series"])):
        assert n >= SERIES_MIN_PIXELS and n0 <= EMPTY_MAX_FRACTION * n, \
            f"time series panel {k}: {n} coloured pixels vs {n0} in the empty viewer {where}"
    # ... and show the whole run: z_s and the road oscillate with the forcing, f * DURATION times
    # (16 at 3.2 Hz over 5 s; the heave's first cycle is small, so ~14 are counted); a window of the
    # last seconds before the time cursor would show a fraction of them
    want = WHOLE_RUN_CYCLES * read_meta(run)["road"]["f"] * DURATION
    seen = {}
    for k in (0, 3):
        n = seen[k] = cycles(_crop(img, lay["series"][k]))
        assert n >= want, \
            f"time series panel {k} shows {n:g} cycles of the forcing, not the whole run (>= {want:g}) {where}"
    for c, box, n, n0 in zip(COORDINATES, lay["poincare"], m["poincare"], m0["poincare"]):
        assert n >= POINCARE_MIN_PIXELS and n0 <= EMPTY_MAX_FRACTION * n, \
            f"Poincare {c}: {n} point pixels vs {n0} in the empty viewer {where}"
        fit = fits[c] = poincare_fit(_crop(img, box), points[c].astype(float))
        assert fit["up"] >= POINCARE_HIT_FRACTION and fit["up"] > fit["down"], \
            f"Poincare {c}: the points are not drawn with y upward in the axes: {fit} {where}"

    print(f"viewer browser test: car {car}, series {m['series']} (empty {m0['series']}), forcing cycles {seen}, "
          f"poincare {m['poincare']} (empty {m0['poincare']}), fits {fits}, times {stages}")
    if os.environ.get("FULLCAR_UPDATE_FIGURES") == "1":
        FIGURE.parent.mkdir(parents=True, exist_ok=True)
        FIGURE.write_bytes(png)
