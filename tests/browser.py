"""Headless Chromium driven over the DevTools protocol on a pipe (no websocket, no extra package).

``Browser().open(url)`` loads a page in a fresh profile with every host name unresolvable and
records what the page does: console messages, uncaught exceptions, log entries and every
request (``Network.requestWillBeSent``). ``evaluate`` runs JavaScript (awaiting promises),
``screenshot`` returns a PNG of the viewport.
"""

from __future__ import annotations

import base64
import json
import os
import select
import shutil
import subprocess
import tempfile
import time

__all__ = ["Browser", "find_chromium", "MISSING"]

#: What a test says when there is no browser to run.
MISSING = ("chromium is not installed: the viewer test needs a real browser (Debian package "
           "`chromium`; `.ci/run` installs it with apt-get when `command -v chromium` fails)")

FLAGS = (
    "--headless", "--no-sandbox", "--use-angle=swiftshader", "--enable-unsafe-swiftshader",
    "--disable-gpu", "--disable-background-networking", "--disable-component-update",
    "--disable-sync", "--no-first-run", "--no-default-browser-check", "--disable-extensions",
    "--mute-audio", "--host-resolver-rules=MAP * ~NOTFOUND",
)


def find_chromium() -> str | None:
    """Path of a Chromium (or Chrome) executable, or None."""
    for name in ("chromium", "chromium-browser", "google-chrome"):
        path = shutil.which(name)
        if path:
            return path
    return None


class Browser:
    """One headless Chromium with one page, driven over ``--remote-debugging-pipe``."""

    def __init__(self, *, width: int = 1200, height: int = 800, timeout: float = 60.0):
        exe = find_chromium()
        if exe is None:
            raise RuntimeError(MISSING)
        self.width, self.height, self.timeout = width, height, timeout
        self.profile = tempfile.mkdtemp(prefix="hexfem-chromium-")
        self.log_path = os.path.join(self.profile, "stderr.log")
        args = [exe, *FLAGS, f"--user-data-dir={self.profile}", f"--window-size={width},{height}",
                "--remote-debugging-pipe", "about:blank"]
        # the protocol runs on the browser's fds 3 (commands in) and 4 (replies out)
        self._log = open(self.log_path, "wb")
        self.proc = subprocess.Popen(
            ["/bin/sh", "-c", 'exec "$@" 3<&0 4>&1 </dev/null >/dev/null', "sh", *args],
            stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=self._log,
        )
        self._buf = b""
        self._id = 0
        self.events: list[dict] = []
        self._waited: dict[tuple, int] = {}
        self.session: str | None = None

    # ------------------------------------------------------------------ protocol
    def _send(self, method: str, params: dict | None = None, session: str | None = None) -> int:
        self._id += 1
        msg = {"id": self._id, "method": method, "params": params or {}}
        if session:
            msg["sessionId"] = session
        self.proc.stdin.write(json.dumps(msg).encode() + b"\0")
        self.proc.stdin.flush()
        return self._id

    def _next(self, deadline: float) -> dict:
        while b"\0" not in self._buf:
            left = deadline - time.monotonic()
            if left <= 0:
                raise TimeoutError(f"no reply from chromium in time; its log: {self.stderr()[-2000:]}")
            ready, _, _ = select.select([self.proc.stdout], [], [], min(left, 0.5))
            if ready:
                chunk = os.read(self.proc.stdout.fileno(), 1 << 20)
                if not chunk:
                    raise RuntimeError(f"chromium closed the pipe; its log: {self.stderr()[-2000:]}")
                self._buf += chunk
        raw, self._buf = self._buf.split(b"\0", 1)
        return json.loads(raw)

    def call(self, method: str, params: dict | None = None, *, session: str | None = "page",
             timeout: float | None = None) -> dict:
        """Send a command (to the page's session by default) and return its result."""
        sid = self.session if session == "page" else session
        mid = self._send(method, params, sid)
        deadline = time.monotonic() + (timeout or self.timeout)
        while True:
            msg = self._next(deadline)
            if msg.get("id") == mid:
                if "error" in msg:
                    raise RuntimeError(f"{method}: {msg['error']}")
                return msg.get("result", {})
            if "method" in msg:
                self.events.append(msg)

    def wait_event(self, method: str, *, timeout: float | None = None) -> dict:
        """The page's next event ``method`` not waited for before (reading on until it comes)."""
        deadline = time.monotonic() + (timeout or self.timeout)
        key = (self.session, method)
        n = self._waited.get(key, 0)
        while True:
            seen = [e for e in self.events if e["method"] == method and e.get("sessionId") == self.session]
            if len(seen) > n:
                self._waited[key] = n + 1
                return seen[n]
            msg = self._next(deadline)
            if "method" in msg:
                self.events.append(msg)

    # ------------------------------------------------------------------ page
    def open(self, url: str) -> None:
        """Open ``url`` in a new page with the console, log and network recorded; wait for load."""
        target = self.call("Target.createTarget", {"url": "about:blank"}, session=None)["targetId"]
        self.session = self.call("Target.attachToTarget", {"targetId": target, "flatten": True},
                                 session=None)["sessionId"]
        for domain in ("Page", "Runtime", "Log", "Network"):
            self.call(f"{domain}.enable")
        self.call("Emulation.setDeviceMetricsOverride",
                  {"width": self.width, "height": self.height, "deviceScaleFactor": 1, "mobile": False})
        self.call("Page.navigate", {"url": url})
        self.wait_event("Page.loadEventFired")

    def evaluate(self, expression: str, *, timeout: float | None = None):
        """Value of a JavaScript expression in the page (promises awaited)."""
        r = self.call("Runtime.evaluate", {"expression": expression, "awaitPromise": True,
                                           "returnByValue": True}, timeout=timeout)
        if "exceptionDetails" in r:
            d = r["exceptionDetails"]
            raise RuntimeError(f"{expression[:80]}: {d.get('exception', {}).get('description', d.get('text'))}")
        return r["result"].get("value")

    def wait_for(self, expression: str, *, timeout: float | None = None, poll: float = 0.2):
        """Poll until ``expression`` is truthy; return its value."""
        deadline = time.monotonic() + (timeout or self.timeout)
        while True:
            value = self.evaluate(expression)
            if value:
                return value
            if time.monotonic() > deadline:
                raise TimeoutError(f"{expression!r} stayed false for {timeout or self.timeout} s; "
                                   f"console: {self.console_errors()}")
            time.sleep(poll)

    def screenshot(self) -> bytes:
        """PNG of the viewport."""
        return base64.b64decode(self.call("Page.captureScreenshot", {"format": "png"})["data"])

    # ------------------------------------------------------------------ what the page did
    def _page_events(self, method: str) -> list[dict]:
        self.evaluate("0")  # flush: events sent before this reply are recorded
        return [e["params"] for e in self.events if e["method"] == method and e.get("sessionId") == self.session]

    def console_errors(self) -> list[str]:
        """Console errors and assertions, uncaught exceptions and error log entries."""
        out = []
        for p in self._page_events("Runtime.consoleAPICalled"):
            if p["type"] in ("error", "assert"):
                out.append("console." + p["type"] + ": " + " ".join(str(a.get("value", a.get("description")))
                                                                    for a in p["args"]))
        for p in self._page_events("Runtime.exceptionThrown"):
            d = p["exceptionDetails"]
            out.append("exception: " + str(d.get("exception", {}).get("description", d.get("text"))))
        for p in self._page_events("Log.entryAdded"):
            if p["entry"]["level"] == "error":
                out.append(f"log ({p['entry']['source']}): {p['entry']['text']} {p['entry'].get('url', '')}")
        return out

    def console_messages(self) -> list[str]:
        """Every console message (any level) and log entry, for diagnostics."""
        out = [f"console.{p['type']}: " + " ".join(str(a.get("value", a.get("description"))) for a in p["args"])
               for p in self._page_events("Runtime.consoleAPICalled")]
        out += [f"log {p['entry']['level']}: {p['entry']['text']}" for p in self._page_events("Log.entryAdded")]
        return out

    def requests(self) -> list[str]:
        """URL of every request the page made (the document itself included)."""
        return [p["request"]["url"] for p in self._page_events("Network.requestWillBeSent")]

    def stderr(self) -> str:
        self._log.flush()
        with open(self.log_path, "rb") as fh:
            return fh.read().decode(errors="replace")

    # ------------------------------------------------------------------ lifetime
    def close(self) -> None:
        try:
            if self.proc.poll() is None:
                try:
                    self._send("Browser.close")
                except OSError:
                    pass
                try:
                    self.proc.wait(timeout=10)
                except subprocess.TimeoutExpired:
                    self.proc.kill()
                    self.proc.wait(timeout=10)
        finally:
            self._log.close()
            shutil.rmtree(self.profile, ignore_errors=True)

    def __enter__(self) -> "Browser":
        return self

    def __exit__(self, *exc) -> None:
        self.close()
