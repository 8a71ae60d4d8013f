"""A real headless browser for tests: the system's Chromium (``scripts/setup.sh --dev`` installs
Debian's) driven over the DevTools protocol (``websocket-client``).

:func:`open_page` loads a page and reports every ``<img>`` with its natural width once each has
loaded or failed (lazy ones made eager first), every console error, uncaught exception and
failed load the browser logged, and the page's text.
"""

from __future__ import annotations

import json
import shutil
import subprocess
import tempfile
import time
import urllib.request
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any

#: Chromium's names on Debian and elsewhere.
BROWSERS = ("chromium", "chromium-browser", "google-chrome")

_IMAGES_JS = """(async () => {
  const images = [...document.images];
  for (const img of images) img.loading = "eager";
  await Promise.all(images.map(img => img.complete ? null : new Promise(done => {
    img.addEventListener("load", done); img.addEventListener("error", done);
    setTimeout(done, 20000);
  })));
  return JSON.stringify({images: images.map(img => [img.getAttribute("src"), img.naturalWidth]),
                         text: document.body.innerText});
})()"""


def browser_path() -> str:
    """The Chromium executable; an error naming the setup step when there is none."""
    for name in BROWSERS:
        found = shutil.which(name)
        if found:
            return found
    raise FileNotFoundError("expected Chromium (one of " + ", ".join(BROWSERS) + ") on PATH: "
                            "run `bash scripts/setup.sh --dev` (apt-get install chromium)")


@dataclass(frozen=True)
class PageReport:
    """What a loaded page showed: ``images`` [(src, naturalWidth)], ``errors`` (console errors,
    exceptions, failed loads, as text) and ``text`` (the body's rendered text)."""

    images: list[tuple[str, int]]
    errors: list[str]
    text: str


class _Session:
    """One DevTools websocket: commands by id, events kept."""

    def __init__(self, url: str) -> None:
        import websocket

        self.ws = websocket.create_connection(url, timeout=60, suppress_origin=True)
        self.next_id = 0
        self.events: list[dict[str, Any]] = []

    def call(self, method: str, **params: Any) -> dict[str, Any]:
        self.next_id += 1
        self.ws.send(json.dumps({"id": self.next_id, "method": method, "params": params}))
        while True:
            message: dict[str, Any] = json.loads(self.ws.recv())
            if message.get("id") == self.next_id:
                if "error" in message:
                    raise RuntimeError(f"{method}: {message['error']}")
                result: dict[str, Any] = message.get("result", {})
                return result
            self.events.append(message)

    def wait_for(self, event: str, timeout: float = 60) -> None:
        deadline = time.monotonic() + timeout
        while not any(e.get("method") == event for e in self.events):
            if time.monotonic() > deadline:
                raise TimeoutError(f"no {event} within {timeout} s")
            self.events.append(json.loads(self.ws.recv()))

    def errors(self) -> list[str]:
        out = []
        for e in self.events:
            method, params = e.get("method"), e.get("params", {})
            if method == "Runtime.consoleAPICalled" and params.get("type") in ("error", "assert"):
                out.append("console: " + " ".join(str(a.get("value", a.get("description")))
                                                  for a in params.get("args", [])))
            elif method == "Runtime.exceptionThrown":
                out.append("exception: " + json.dumps(params.get("exceptionDetails"))[:500])
            elif method == "Log.entryAdded" and params["entry"].get("level") == "error":
                entry = params["entry"]
                out.append(f"log: {entry.get('text')} {entry.get('url', '')}")
        return out


@contextmanager
def chromium() -> Iterator[str]:
    """A headless Chromium for the block; yields its DevTools HTTP address."""
    with tempfile.TemporaryDirectory(prefix="objchange-chromium-") as profile:
        process = subprocess.Popen(
            [browser_path(), "--headless", "--no-sandbox", "--disable-gpu",
             "--disable-dev-shm-usage", "--no-first-run", "--remote-debugging-port=0",
             f"--user-data-dir={profile}", "--window-size=1600,1000", "about:blank"],
            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        try:
            port_file = Path(profile) / "DevToolsActivePort"
            deadline = time.monotonic() + 60
            while not (port_file.is_file() and port_file.read_text().strip()):
                if process.poll() is not None or time.monotonic() > deadline:
                    raise RuntimeError(f"Chromium did not start (exit {process.poll()})")
                time.sleep(0.1)
            yield f"http://127.0.0.1:{port_file.read_text().split()[0]}"
        finally:
            process.terminate()
            try:
                process.wait(10)
            except subprocess.TimeoutExpired:
                process.kill()
                process.wait()


def open_page(url: str) -> PageReport:
    """Load ``url`` (e.g. a ``file://`` URL) in a fresh headless Chromium and report it."""
    with chromium() as devtools:
        request = urllib.request.Request(f"{devtools}/json/new?about:blank", method="PUT")
        with urllib.request.urlopen(request, timeout=30) as response:
            target = json.loads(response.read())
        session = _Session(target["webSocketDebuggerUrl"])
        try:
            for domain in ("Page", "Runtime", "Log"):
                session.call(f"{domain}.enable")
            session.call("Page.navigate", url=url)
            session.wait_for("Page.loadEventFired")
            value = session.call("Runtime.evaluate", expression=_IMAGES_JS, awaitPromise=True,
                                 returnByValue=True)["result"]["value"]
            session.call("Runtime.evaluate", expression="1")  # events logged so far arrive first
            seen = json.loads(value)
            return PageReport([(src, int(w)) for src, w in seen["images"]], session.errors(),
                              seen["text"])
        finally:
            session.ws.close()
