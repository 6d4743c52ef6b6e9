"""Open a local HTML file in headless Chromium over DevTools: errors, requests, images, plots, a screenshot.

A minimal CDP client (stdlib + websockets' sync client); Chromium is Debian's `chromium` package.
"""

from __future__ import annotations

import base64
import json
import re
import shutil
import subprocess
import tempfile
import time
import urllib.request
from dataclasses import dataclass, field
from pathlib import Path

from websockets.sync.client import connect

FLAGS = (
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-quic",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--remote-debugging-port=0",
    "--remote-allow-origins=*",
)
START_TIMEOUT_S = 60.0
LOAD_TIMEOUT_S = 60.0
IMAGES_JS = """JSON.stringify(Array.from(document.images).map(i => ({
  figure: i.closest('figure') ? i.closest('figure').id : null,
  complete: i.complete, width: i.naturalWidth, height: i.naturalHeight, src: i.src.slice(0, 30)})))"""
PLOTS_JS = """JSON.stringify(Array.from(document.querySelectorAll('.js-plotly-plot')).map(gd => ({
  figure: gd.closest('figure') ? gd.closest('figure').id : null,
  traces: (gd.data || []).map(t => t.type || 'scatter'),
  svg: gd.querySelectorAll('svg.main-svg').length,
  points: gd.querySelectorAll('.scatterlayer .point, .textpoint').length,
  bars: gd.querySelectorAll('.barlayer .point').length,
  heatmap: gd.querySelectorAll('.heatmaplayer image').length,
  parcoords: gd.querySelectorAll('.parcoords .y-axis').length,
  gl_pixels: Array.from(gd.querySelectorAll('canvas')).reduce((n, c) => {
    if (!c.width || !c.height) return n;
    const t = document.createElement('canvas'); t.width = c.width; t.height = c.height;
    const x = t.getContext('2d'); x.drawImage(c, 0, 0);
    const d = x.getImageData(0, 0, c.width, c.height).data;
    let k = 0; for (let i = 3; i < d.length; i += 4) if (d[i]) k++;
    return n + k; }, 0)})))"""
"""Per plotly figure: its traces' types and what it drew (SVG points, bars, heatmap images, parallel
axes, and the non-transparent pixels of its WebGL canvases)."""


def find_chromium() -> str | None:
    """The chromium executable on PATH, if any."""
    return shutil.which("chromium") or shutil.which("chromium-browser")


@dataclass
class PageReport:
    """What loading the page showed."""

    console_errors: list[str] = field(default_factory=list)
    requests: list[str] = field(default_factory=list)  # every URL the page asked for
    failed_requests: list[str] = field(default_factory=list)
    images: list[dict] = field(default_factory=list)
    plots: list[dict] = field(default_factory=list)
    evaluated: dict[str, object] = field(default_factory=dict)  # what each `evaluate` expression gave
    title: str = ""


class _Session:
    def __init__(self, ws):
        self.ws = ws
        self.next_id = 0
        self.events: list[dict] = []

    def call(self, method: str, **params) -> dict:
        self.next_id += 1
        self.ws.send(json.dumps({"id": self.next_id, "method": method, "params": params}))
        while True:
            msg = json.loads(self.ws.recv(timeout=LOAD_TIMEOUT_S))
            if msg.get("id") == self.next_id:
                if "error" in msg:
                    raise RuntimeError(f"{method}: {msg['error']}")
                return msg.get("result", {})
            self.events.append(msg)

    def wait_for(self, method: str) -> dict:
        for i, e in enumerate(self.events):
            if e.get("method") == method:
                return self.events.pop(i)
        deadline = time.monotonic() + LOAD_TIMEOUT_S
        while time.monotonic() < deadline:
            msg = json.loads(self.ws.recv(timeout=LOAD_TIMEOUT_S))
            if msg.get("method") == method:
                return msg
            self.events.append(msg)
        raise TimeoutError(f"no {method} within {LOAD_TIMEOUT_S} s")


def _collect(events: list[dict]) -> PageReport:
    """Console errors, exceptions, error log entries and requests from the page's events."""
    report = PageReport()
    for e in events:
        method, p = e.get("method"), e.get("params", {})
        if method == "Runtime.consoleAPICalled" and p.get("type") in ("error", "assert"):
            report.console_errors.append(
                " ".join(str(a.get("value", a.get("description"))) for a in p.get("args", []))
            )
        elif method == "Runtime.exceptionThrown":
            d = p["exceptionDetails"]
            report.console_errors.append(
                " ".join(x for x in (d.get("text"), d.get("exception", {}).get("description")) if x)
            )
        elif method == "Log.entryAdded" and p["entry"].get("level") == "error":
            report.console_errors.append(p["entry"].get("text", "error"))
        elif method == "Network.requestWillBeSent":
            report.requests.append(p["request"]["url"][:80])
        elif method == "Network.loadingFailed":
            report.failed_requests.append(p.get("errorText", "failed"))
    return report


def _start(executable: str, user_dir: str) -> tuple[subprocess.Popen, str]:
    proc = subprocess.Popen(
        [executable, *FLAGS, f"--user-data-dir={user_dir}", "about:blank"],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        text=True,
    )
    deadline = time.monotonic() + START_TIMEOUT_S
    while time.monotonic() < deadline:
        line = proc.stderr.readline()
        m = re.search(r"DevTools listening on (ws://[^\s]+)", line)
        if m:
            return proc, m.group(1)
        if not line and proc.poll() is not None:
            break
    proc.kill()
    raise RuntimeError("chromium did not start its DevTools endpoint")


def inspect(
    html: Path, screenshot: Path, width_px: int = 1200, evaluate: dict[str, str] | None = None
) -> PageReport:
    """Load `html` (file://), collect console errors, requests, image and plot states, save a full-page PNG.

    Args:
      html: the page.
      screenshot: where to write the screenshot.
      width_px: viewport width.
      evaluate: name -> JavaScript expression (a promise is awaited) run after the load, in order; its
        value (JSON-able) lands in `evaluated[name]`.

    Returns:
      PageReport.
    """
    executable = find_chromium()
    if executable is None:
        raise FileNotFoundError("chromium is not installed (apt-get install -y chromium)")
    with tempfile.TemporaryDirectory(prefix="hopsweep-chromium-", ignore_cleanup_errors=True) as user_dir:
        proc, browser_url = _start(executable, user_dir)
        try:
            port = re.search(r":(\d+)/", browser_url).group(1)
            with urllib.request.urlopen(f"http://127.0.0.1:{port}/json/list", timeout=30) as r:
                pages = [t for t in json.load(r) if t.get("type") == "page"]
            with connect(pages[0]["webSocketDebuggerUrl"], max_size=None, open_timeout=30) as ws:
                s = _Session(ws)
                for domain in ("Page", "Runtime", "Log", "Network"):
                    s.call(f"{domain}.enable")
                s.call(
                    "Emulation.setDeviceMetricsOverride",
                    width=width_px,
                    height=900,
                    deviceScaleFactor=1,
                    mobile=False,
                )
                s.call("Page.navigate", url=html.resolve().as_uri())
                s.wait_for("Page.loadEventFired")
                images = s.call("Runtime.evaluate", expression=IMAGES_JS, returnByValue=True)
                plots = s.call("Runtime.evaluate", expression=PLOTS_JS, returnByValue=True)
                title = s.call("Runtime.evaluate", expression="document.title", returnByValue=True)
                evaluated = {}
                for name, expression in (evaluate or {}).items():
                    got = s.call(
                        "Runtime.evaluate", expression=expression, returnByValue=True, awaitPromise=True
                    )
                    evaluated[name] = got["result"].get("value", got.get("exceptionDetails"))
                report = _collect(s.events)  # every event so far
                report.images = json.loads(images["result"]["value"])
                report.plots = json.loads(plots["result"]["value"])
                report.evaluated = evaluated
                report.title = title["result"]["value"]
                size = s.call("Page.getLayoutMetrics")["cssContentSize"]
                shot = s.call(
                    "Page.captureScreenshot",
                    format="png",
                    captureBeyondViewport=True,
                    clip={"x": 0, "y": 0, "width": width_px, "height": size["height"], "scale": 1},
                )
                screenshot.parent.mkdir(parents=True, exist_ok=True)
                screenshot.write_bytes(base64.b64decode(shot["data"]))
                return report
        finally:
            proc.terminate()
            try:
                proc.wait(timeout=10)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()
            proc.stderr.close()  # the pipe read for the DevTools address
