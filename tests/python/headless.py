"""Drives headless Chromium through the DevTools protocol, with the standard library only.

`load_page(url)` starts `chromium --headless=new`, opens the page, waits for the load event and
returns what a person would check by hand: every JavaScript exception, console error and
browser log error (failed resource loads included), the result of a DOM query, and a
screenshot. Reading the DevTools protocol is more reliable than grepping Chromium's stderr,
whose console lines depend on logging flags and version.
"""

from __future__ import annotations

import base64
import json
import os
import shutil
import socket
import struct
import subprocess
import tempfile
import time
import urllib.parse
import urllib.request
from dataclasses import dataclass, field
from typing import Any

CANDIDATES = ("chromium", "chromium-browser", "google-chrome", "google-chrome-stable")
BASE_FLAGS = ["--headless=new", "--no-sandbox", "--disable-gpu", "--no-first-run",
              "--no-default-browser-check", "--disable-extensions", "--mute-audio",
              "--disable-dev-shm-usage"]


def find_chromium() -> str | None:
    for name in CANDIDATES:
        path = shutil.which(name)
        if path:
            return path
    return None


class WebSocket:
    """A minimal RFC 6455 client: text frames, fragmentation, ping/pong, close."""

    def __init__(self, url: str, timeout: float):
        u = urllib.parse.urlparse(url)
        self.sock = socket.create_connection((u.hostname, u.port), timeout=timeout)
        key = base64.b64encode(os.urandom(16)).decode()
        self.sock.sendall((f"GET {u.path} HTTP/1.1\r\nHost: {u.hostname}:{u.port}\r\n"
                           "Upgrade: websocket\r\nConnection: Upgrade\r\n"
                           f"Sec-WebSocket-Key: {key}\r\nSec-WebSocket-Version: 13\r\n\r\n")
                          .encode())
        resp = b""
        while b"\r\n\r\n" not in resp:
            chunk = self.sock.recv(4096)
            if not chunk:
                raise ConnectionError("websocket handshake: connection closed")
            resp += chunk
        head, self.buf = resp.split(b"\r\n\r\n", 1)
        if b" 101 " not in head.split(b"\r\n", 1)[0]:
            raise ConnectionError(f"websocket handshake failed: {head[:200]!r}")

    def _send_frame(self, opcode: int, payload: bytes) -> None:
        header = bytearray([0x80 | opcode])
        n = len(payload)
        if n < 126:
            header.append(0x80 | n)
        elif n < 1 << 16:
            header.append(0x80 | 126)
            header += struct.pack(">H", n)
        else:
            header.append(0x80 | 127)
            header += struct.pack(">Q", n)
        mask = os.urandom(4)
        header += mask
        masked = bytes(b ^ mask[i & 3] for i, b in enumerate(payload))
        self.sock.sendall(bytes(header) + masked)

    def send(self, text: str) -> None:
        self._send_frame(0x1, text.encode())

    def _read(self, n: int) -> bytes:
        while len(self.buf) < n:
            chunk = self.sock.recv(1 << 16)
            if not chunk:
                raise ConnectionError("websocket closed")
            self.buf += chunk
        out, self.buf = self.buf[:n], self.buf[n:]
        return out

    def recv(self) -> str:
        message = b""
        while True:
            b0, b1 = self._read(2)
            opcode, n = b0 & 0x0F, b1 & 0x7F
            if n == 126:
                n = struct.unpack(">H", self._read(2))[0]
            elif n == 127:
                n = struct.unpack(">Q", self._read(8))[0]
            mask = self._read(4) if b1 & 0x80 else None
            data = self._read(n)
            if mask:
                data = bytes(b ^ mask[i & 3] for i, b in enumerate(data))
            if opcode == 0x8:
                raise ConnectionError("websocket closed by the browser")
            if opcode == 0x9:
                self._send_frame(0xA, data)
                continue
            if opcode == 0xA:
                continue
            message += data
            if b0 & 0x80:
                return message.decode("utf-8")

    def close(self) -> None:
        try:
            self._send_frame(0x8, b"")
        except OSError:
            pass
        self.sock.close()


@dataclass
class PageResult:
    errors: list[str] = field(default_factory=list)  # exceptions, console errors, log errors
    console: list[str] = field(default_factory=list)  # every console message, any level
    dom: Any = None  # the value of the DOM query
    screenshot: bytes = b""
    title: str = ""


class DevTools:
    def __init__(self, ws: WebSocket):
        self.ws = ws
        self.next_id = 0
        self.events: list[dict] = []

    def call(self, method: str, params: dict | None = None, timeout: float = 60) -> dict:
        self.next_id += 1
        my_id = self.next_id
        self.ws.send(json.dumps({"id": my_id, "method": method, "params": params or {}}))
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            msg = json.loads(self.ws.recv())
            if msg.get("id") == my_id:
                if "error" in msg:
                    raise RuntimeError(f"{method}: {msg['error']}")
                return msg.get("result", {})
            if "method" in msg:
                self.events.append(msg)
        raise TimeoutError(method)

    def wait_for(self, method: str, timeout: float = 60) -> dict:
        for e in self.events:
            if e["method"] == method:
                return e
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            msg = json.loads(self.ws.recv())
            if "method" in msg:
                self.events.append(msg)
                if msg["method"] == method:
                    return msg
        raise TimeoutError(method)


def _event_errors(events: list[dict]) -> tuple[list[str], list[str]]:
    errors, console = [], []
    for e in events:
        m, p = e["method"], e.get("params", {})
        if m == "Runtime.exceptionThrown":
            d = p.get("exceptionDetails", {})
            desc = (d.get("exception") or {}).get("description") or d.get("text", "exception")
            errors.append(f"exception: {desc} (line {d.get('lineNumber')})")
        elif m == "Runtime.consoleAPICalled":
            text = " ".join(str(a.get("value", a.get("description", ""))) for a in p.get("args", []))
            console.append(f"{p.get('type')}: {text}")
            if p.get("type") in ("error", "assert"):
                errors.append(f"console.{p.get('type')}: {text}")
        elif m == "Log.entryAdded":
            entry = p.get("entry", {})
            console.append(f"log {entry.get('level')}: {entry.get('text')}")
            if entry.get("level") == "error":
                errors.append(f"log ({entry.get('source')}): {entry.get('text')} "
                              f"{entry.get('url', '')}".strip())
    return errors, console


def load_page(url: str, dom_query: str = "null", width: int = 1280, height: int = 2000,
              timeout: float = 90, settle_s: float = 0.5) -> PageResult:
    """Opens `url` in headless Chromium and reports errors, `dom_query`'s value, a screenshot.

    `dom_query` is a JavaScript expression evaluated after the load event (return JSON-able
    values).
    """
    chromium = find_chromium()
    if not chromium:
        raise FileNotFoundError("chromium is not installed")
    profile = tempfile.mkdtemp(prefix="raylab-chromium-")
    proc = subprocess.Popen([chromium, *BASE_FLAGS, f"--user-data-dir={profile}",
                             "--remote-debugging-port=0", f"--window-size={width},{height}",
                             "about:blank"],
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    ws = None
    try:
        port_file = os.path.join(profile, "DevToolsActivePort")
        deadline = time.monotonic() + timeout
        port = None
        while time.monotonic() < deadline:
            if proc.poll() is not None:
                raise RuntimeError(f"chromium exited with {proc.returncode} before DevTools "
                                   "started")
            try:
                with open(port_file) as f:
                    port = int(f.readline().strip())
                break
            except (OSError, ValueError):
                time.sleep(0.1)
        if port is None:
            raise TimeoutError("chromium did not open a DevTools port")
        targets = []
        while time.monotonic() < deadline:
            with urllib.request.urlopen(f"http://127.0.0.1:{port}/json/list", timeout=10) as r:
                targets = [t for t in json.load(r) if t.get("type") == "page"]
            if targets:
                break
            time.sleep(0.1)
        if not targets:
            raise TimeoutError("no page target in chromium")
        ws = WebSocket(targets[0]["webSocketDebuggerUrl"], timeout=timeout)
        dt = DevTools(ws)
        dt.call("Page.enable")
        dt.call("Runtime.enable")
        dt.call("Log.enable")
        dt.call("Emulation.setDeviceMetricsOverride",
                {"width": width, "height": height, "deviceScaleFactor": 1, "mobile": False})
        dt.events.clear()
        nav = dt.call("Page.navigate", {"url": url})
        if nav.get("errorText"):
            raise RuntimeError(f"navigation to {url} failed: {nav['errorText']}")
        dt.wait_for("Page.loadEventFired", timeout=timeout)
        time.sleep(settle_s)  # let late errors (timers, decoding) arrive
        value = dt.call("Runtime.evaluate", {"expression": dom_query, "returnByValue": True,
                                             "awaitPromise": True})
        title = dt.call("Runtime.evaluate", {"expression": "document.title",
                                             "returnByValue": True})
        shot = dt.call("Page.captureScreenshot", {"format": "png", "captureBeyondViewport":
                                                  True})
        errors, console = _event_errors(dt.events)
        if "exceptionDetails" in value:
            errors.append(f"dom query failed: {value['exceptionDetails'].get('text')}")
        return PageResult(errors=errors, console=console,
                          dom=value.get("result", {}).get("value"),
                          screenshot=base64.b64decode(shot["data"]),
                          title=title.get("result", {}).get("value", ""))
    finally:
        if ws:
            ws.close()
        proc.terminate()
        try:
            proc.wait(timeout=10)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()
        shutil.rmtree(profile, ignore_errors=True)


def dump_dom(url: str, timeout: float = 90) -> str:
    """`chromium --dump-dom`: the DOM after load, as HTML."""
    chromium = find_chromium()
    if not chromium:
        raise FileNotFoundError("chromium is not installed")
    profile = tempfile.mkdtemp(prefix="raylab-chromium-")
    try:
        p = subprocess.run([chromium, *BASE_FLAGS, f"--user-data-dir={profile}", "--dump-dom",
                            url], capture_output=True, text=True, timeout=timeout)
        if p.returncode != 0:
            raise RuntimeError(f"chromium --dump-dom exited {p.returncode}: {p.stderr[-500:]}")
        return p.stdout
    finally:
        shutil.rmtree(profile, ignore_errors=True)
