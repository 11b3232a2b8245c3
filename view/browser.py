"""Drive a headless Chromium (Debian's ``chromium``) over the DevTools protocol:
open a page, evaluate JavaScript in it, save a screenshot. Used by the view's
browser tests (tests/test_view_browser.py) and to make docs/view.png:

    python -m view.browser http://127.0.0.1:PORT/ --screenshot out.png [--wait-s 3]

Every wait has a timeout; the browser is a child of this process, in its own
throw-away profile, killed on `close`.
"""

from __future__ import annotations

import argparse
import base64
import itertools
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
import urllib.request

#: Chromium binaries looked for, in order.
CHROMIUM_NAMES = ("chromium", "chromium-browser")
#: Window size of the headless browser, px.
WINDOW = (1100, 800)


def find_chromium() -> str | None:
    """The Chromium binary, or None when none is installed."""
    for name in CHROMIUM_NAMES:
        path = shutil.which(name)
        if path:
            return path
    return None


class BrowserError(RuntimeError):
    """The browser could not be started or did not answer in time."""


class Browser:
    """One headless Chromium with one page, driven over its DevTools WebSocket."""

    def __init__(self, timeout_s: float = 30.0, binary: str | None = None):
        from websockets.sync.client import connect
        binary = binary or find_chromium()
        if binary is None:
            raise BrowserError("chromium is not installed (tools/setup.sh --browser installs it)")
        self.timeout_s = timeout_s
        self.profile = tempfile.mkdtemp(prefix="phoenix-chromium-")
        self.proc = subprocess.Popen(
            [binary, "--headless=new", "--no-sandbox", "--disable-gpu", "--no-first-run",
             "--no-default-browser-check", "--disable-extensions", "--disable-background-networking",
             "--remote-debugging-address=127.0.0.1", "--remote-debugging-port=0",
             f"--user-data-dir={self.profile}", f"--window-size={WINDOW[0]},{WINDOW[1]}", "about:blank"],
            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        port_file = os.path.join(self.profile, "DevToolsActivePort")
        deadline = time.monotonic() + timeout_s
        port = None
        while time.monotonic() < deadline:
            if self.proc.poll() is not None:
                self.close()
                raise BrowserError(f"chromium exited with status {self.proc.returncode}")
            try:
                with open(port_file, encoding="ascii") as fh:
                    port = int(fh.readline().strip())
                break
            except (OSError, ValueError):
                time.sleep(0.05)
        if port is None:
            self.close()
            raise BrowserError(f"chromium did not open its DevTools port in {timeout_s} s")
        ws_url = None
        while time.monotonic() < deadline and ws_url is None:
            try:
                with urllib.request.urlopen(f"http://127.0.0.1:{port}/json/list", timeout=5) as r:
                    pages = [p for p in json.load(r) if p.get("type") == "page"]
                ws_url = pages[0]["webSocketDebuggerUrl"] if pages else None
            except OSError:
                pass
            if ws_url is None:
                time.sleep(0.05)
        if ws_url is None:
            self.close()
            raise BrowserError("chromium shows no page")
        self._ws_cm = connect(ws_url, max_size=2 ** 26, open_timeout=timeout_s)
        self.ws = self._ws_cm.__enter__()
        self._ids = itertools.count(1)

    def call(self, method: str, **params) -> dict:
        """One DevTools command; its result (events in between are skipped)."""
        i = next(self._ids)
        self.ws.send(json.dumps({"id": i, "method": method, "params": params}))
        deadline = time.monotonic() + self.timeout_s
        while True:
            left = deadline - time.monotonic()
            if left <= 0:
                raise BrowserError(f"no answer to {method} in {self.timeout_s} s")
            msg = json.loads(self.ws.recv(timeout=left))
            if msg.get("id") == i:
                if "error" in msg:
                    raise BrowserError(f"{method}: {msg['error']}")
                return msg.get("result", {})

    def open(self, url: str) -> None:
        self.call("Page.enable")
        self.call("Page.navigate", url=url)

    def eval(self, expression: str):
        """The value of a JavaScript expression in the page (JSON-able)."""
        r = self.call("Runtime.evaluate", expression=expression, returnByValue=True)
        if "exceptionDetails" in r:
            raise BrowserError(f"{expression}: {r['exceptionDetails'].get('text')}")
        return r.get("result", {}).get("value")

    def wait_for(self, expression: str, timeout_s: float, poll_s: float = 0.05):
        """Poll until the expression is truthy; its value. Raises `BrowserError` on timeout."""
        deadline = time.monotonic() + timeout_s
        while True:
            try:
                v = self.eval(expression)
            except BrowserError:
                v = None
            if v:
                return v
            if time.monotonic() > deadline:
                raise BrowserError(f"waited {timeout_s} s for {expression}")
            time.sleep(poll_s)

    def screenshot(self, path: str) -> None:
        data = self.call("Page.captureScreenshot", format="png")["data"]
        with open(path, "wb") as fh:
            fh.write(base64.b64decode(data))

    def close(self) -> None:
        try:
            if getattr(self, "ws", None) is not None:
                self._ws_cm.__exit__(None, None, None)
        except Exception:  # noqa: BLE001 - the browser may be gone
            pass
        if self.proc.poll() is None:
            self.proc.kill()
        try:
            self.proc.wait(timeout=10)
        except subprocess.TimeoutExpired:
            pass
        shutil.rmtree(self.profile, ignore_errors=True)

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("url")
    ap.add_argument("--screenshot", required=True)
    ap.add_argument("--wait-s", type=float, default=2.0, help="wall s to let the page draw first")
    ap.add_argument("--eval", default=None, help="JavaScript to run before the screenshot")
    args = ap.parse_args(argv)
    with Browser() as b:
        b.open(args.url)
        b.wait_for("window.phoenixView && window.phoenixView.frames > 2", 30)
        if args.eval:
            b.eval(args.eval)
        time.sleep(args.wait_s)
        b.screenshot(args.screenshot)
    return 0


if __name__ == "__main__":
    sys.exit(main())
