"""A tiny headless-Chromium driver for the report tests and bench/bench_report.py.

It speaks the DevTools protocol over ``--remote-debugging-pipe`` (JSON messages separated by NUL on fds
3 and 4), so it needs nothing but the standard library and Debian's ``chromium``. It opens one page,
records every network request the page asks for (Network.requestWillBeSent), console messages and
exceptions, waits until the page sets ``document.body.dataset.rendered``, and can take a screenshot.
"""

from __future__ import annotations

import base64
import json
import os
import shutil
import subprocess
import tempfile
import time
from pathlib import Path
from typing import Any

#: the machine notes' flags: no sandbox (root), no GPU, nothing that phones home
FLAGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
         "--disable-background-networking", "--disable-component-update", "--disable-sync",
         "--host-resolver-rules=MAP * ~NOTFOUND", "--disable-extensions", "--mute-audio"]


def chromium() -> str | None:
    for name in ("chromium", "chromium-browser"):
        p = shutil.which(name)
        if p:
            return p
    return None


class BrowserError(RuntimeError):
    pass


class Browser:
    """``with Browser() as b: page = b.open(path, width, height)``; always ends its own process."""

    def __init__(self, timeout: float = 60.0) -> None:
        exe = chromium()
        if exe is None:
            raise BrowserError("chromium not found (apt-get install chromium)")
        self.timeout = timeout
        self.profile = tempfile.mkdtemp(prefix="voxcegar-chromium-")
        r_ours, w_theirs = os.pipe()   # chromium writes on its fd 4
        r_theirs, w_ours = os.pipe()   # chromium reads on its fd 3
        # chromium reads fd 3 and writes fd 4: move the pipe ends there in the child, out of each other's way
        def setup() -> None:
            import fcntl
            hi_r = fcntl.fcntl(r_theirs, fcntl.F_DUPFD, 10)
            hi_w = fcntl.fcntl(w_theirs, fcntl.F_DUPFD, 10)
            os.dup2(hi_r, 3)
            os.dup2(hi_w, 4)
            os.set_inheritable(3, True)
            os.set_inheritable(4, True)
        self.proc = subprocess.Popen([exe, *FLAGS, f"--user-data-dir={self.profile}", "--remote-debugging-pipe",
                                      "about:blank"], stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL,
                                     stderr=subprocess.DEVNULL, close_fds=False, preexec_fn=setup)
        os.close(r_theirs)
        os.close(w_theirs)
        self._r, self._w = r_ours, w_ours
        self._buf = b""
        self._id = 0
        self.events: list[dict[str, Any]] = []

    # -- protocol
    def _send(self, method: str, params: dict | None = None, session: str | None = None) -> int:
        self._id += 1
        msg: dict[str, Any] = {"id": self._id, "method": method, "params": params or {}}
        if session:
            msg["sessionId"] = session
        os.write(self._w, json.dumps(msg).encode() + b"\0")
        return self._id

    def _read(self, deadline: float) -> dict[str, Any]:
        import select
        while b"\0" not in self._buf:
            left = deadline - time.monotonic()
            if left <= 0:
                raise BrowserError("chromium did not answer in time")
            ready, _, _ = select.select([self._r], [], [], left)
            if ready:
                chunk = os.read(self._r, 1 << 20)
                if not chunk:
                    raise BrowserError("chromium closed the pipe")
                self._buf += chunk
        msg, _, self._buf = self._buf.partition(b"\0")
        return json.loads(msg)

    def call(self, method: str, params: dict | None = None, session: str | None = None,
             timeout: float | None = None) -> dict[str, Any]:
        i = self._send(method, params, session)
        deadline = time.monotonic() + (timeout or self.timeout)
        while True:
            msg = self._read(deadline)
            if msg.get("id") == i:
                if "error" in msg:
                    raise BrowserError(f"{method}: {msg['error']}")
                return msg.get("result", {})
            self.events.append(msg)

    def pump(self, seconds: float) -> None:
        """Read events for up to ``seconds``."""
        end = time.monotonic() + seconds
        try:
            while True:
                self.events.append(self._read(end))
        except BrowserError as exc:
            if "in time" not in str(exc):
                raise

    # -- one page
    def open(self, path: str | Path, width: int = 1280, height: int = 900, wait: float = 30.0) -> Page:
        url = Path(path).resolve().as_uri()
        target = self.call("Target.createTarget", {"url": "about:blank"})["targetId"]
        session = self.call("Target.attachToTarget", {"targetId": target, "flatten": True})["sessionId"]
        for m in ("Network.enable", "Runtime.enable", "Page.enable", "Log.enable"):
            self.call(m, session=session)
        self.call("Emulation.setDeviceMetricsOverride", {"width": width, "height": height, "deviceScaleFactor": 1,
                                                          "mobile": False}, session=session)
        self.events.clear()
        t0 = time.monotonic()
        self.call("Page.navigate", {"url": url}, session=session)
        page = Page(self, session, url)
        end = t0 + wait
        state = None
        while time.monotonic() < end:
            state = page.eval("document.body && document.body.dataset.rendered || ''")
            if state:
                break
            self.pump(0.05)
        page.seconds = time.monotonic() - t0
        page.state = state or "timeout"
        return page

    def close(self) -> None:
        try:
            if self.proc.poll() is None:
                try:
                    self._send("Browser.close")
                    self.proc.wait(timeout=10)
                except Exception:
                    pass
            if self.proc.poll() is None:
                self.proc.kill()
                self.proc.wait(timeout=10)
        finally:
            for fd in (self._r, self._w):
                try:
                    os.close(fd)
                except OSError:
                    pass
            shutil.rmtree(self.profile, ignore_errors=True)

    def __enter__(self) -> Browser:
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()


class Page:
    def __init__(self, browser: Browser, session: str, url: str) -> None:
        self.b, self.session, self.url = browser, session, url
        self.seconds = 0.0
        self.state = ""

    def eval(self, expr: str) -> Any:
        r = self.b.call("Runtime.evaluate", {"expression": expr, "returnByValue": True}, session=self.session)
        if "exceptionDetails" in r:
            raise BrowserError(f"{expr}: {r['exceptionDetails'].get('text')}")
        return r["result"].get("value")

    def screenshot(self, path: str | Path) -> Path:
        data = self.b.call("Page.captureScreenshot", {"format": "png"}, session=self.session)["data"]
        path = Path(path)
        path.write_bytes(base64.b64decode(data))
        return path

    def requests(self) -> list[str]:
        """Every URL the page asked for, its own file included."""
        return [e["params"]["request"]["url"] for e in self.b.events
                if e.get("method") == "Network.requestWillBeSent" and e.get("sessionId") == self.session]

    def console_errors(self) -> list[str]:
        out = []
        for e in self.b.events:
            if e.get("sessionId") != self.session:
                continue
            m, p = e.get("method"), e.get("params", {})
            if m == "Runtime.exceptionThrown":
                out.append(str(p.get("exceptionDetails", {}).get("exception", {}).get("description")
                               or p.get("exceptionDetails", {}).get("text")))
            elif m == "Runtime.consoleAPICalled" and p.get("type") in ("error", "assert"):
                out.append(" ".join(str(a.get("value", a.get("description", ""))) for a in p.get("args", [])))
            elif m == "Log.entryAdded" and p.get("entry", {}).get("level") == "error":
                out.append(str(p["entry"].get("text")))
        return out
