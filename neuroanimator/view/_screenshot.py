"""`screenshot`: the viewer page loaded in headless Chromium (driven by Playwright, the
`viewer` extra), what it shows saved as a PNG and what it logged returned."""

from __future__ import annotations

import dataclasses
import os
import shutil
from pathlib import Path

from .. import _io
from .._errors import NeuroAnimatorError

BROWSERS = ("chromium", "chromium-browser", "google-chrome", "chrome")
# Headless and offline: no GPU (WebGL on SwiftShader, on the CPU), no background connections
# (a closed network refuses them, and each refusal is logged).
FLAGS = ["--no-sandbox", "--disable-gpu", "--use-angle=swiftshader", "--enable-unsafe-swiftshader",
         "--disable-quic", "--no-first-run", "--disable-background-networking", "--disable-component-update",
         "--disable-sync"]


@dataclasses.dataclass(frozen=True)
class Shot:
    """A screenshot's file, the page's console errors and uncaught exceptions, the frames drawn."""

    path: Path
    errors: tuple[str, ...]
    frames: int


def browser() -> str:
    """The Chromium to drive: $NEUROANIMATOR_CHROMIUM, else the first on PATH, or a one-line error."""
    chosen = os.environ.get("NEUROANIMATOR_CHROMIUM")
    if chosen:
        if not Path(chosen).is_file():
            raise NeuroAnimatorError(f"NEUROANIMATOR_CHROMIUM={chosen}: no such file")
        return chosen
    for name in BROWSERS:
        found = shutil.which(name)
        if found:
            return found
    raise NeuroAnimatorError("no Chromium found for the screenshot: install one (Debian: apt-get install chromium) "
                             "or set NEUROANIMATOR_CHROMIUM")


def screenshot(page: str | Path, out: str | Path, *, width: int = 1280, height: int = 720, at: float | None = None,
               timeout: float = 60.0) -> Shot:
    """Load `page` (an HTML file) in headless Chromium, wait until the animation is drawn,
    (with `at`, paused at that time in seconds) and save a `width` x `height` PNG to `out`."""
    try:
        from playwright.sync_api import Error as PlaywrightError
        from playwright.sync_api import sync_playwright
    except ImportError:
        raise NeuroAnimatorError("a screenshot needs the viewer extra (playwright is not installed): "
                                 "pip install 'neuroanimator[viewer]'") from None
    page = Path(page).resolve()
    if not page.is_file():
        raise NeuroAnimatorError(f"{page}: no such page")
    executable = browser()
    errors: list[str] = []
    try:
        with sync_playwright() as driver:
            chromium = driver.chromium.launch(executable_path=executable, headless=True, args=FLAGS)
            try:
                tab = chromium.new_page(viewport={"width": width, "height": height})
                tab.on("console", lambda m: errors.append(m.text) if m.type == "error" else None)
                tab.on("pageerror", lambda e: errors.append(str(e)))
                tab.goto(page.as_uri())
                tab.wait_for_function("document.body.dataset.ready === '1' && window.neuroanimator.frames > 2",
                                      timeout=1000 * timeout)
                if at is not None:
                    tab.evaluate("t => { const s = document.getElementById('time'); s.value = t;"
                                 " s.dispatchEvent(new Event('input')); }", at)
                    tab.wait_for_function(f"window.neuroanimator.frames > {tab.evaluate('window.neuroanimator.frames')} + 2",
                                          timeout=1000 * timeout)
                frames = int(tab.evaluate("window.neuroanimator.frames"))
                with _io.atomic_path(Path(out), suffix=".png") as tmp:
                    tab.screenshot(path=str(tmp))
            finally:
                chromium.close()
    except PlaywrightError as e:
        message = str(e).strip().splitlines()[0] if str(e).strip() else type(e).__name__
        raise NeuroAnimatorError(f"the browser failed on {page.name}: {message}"
                                 + (f" (the page logged: {errors[0]})" if errors else "")) from None
    return Shot(Path(out), tuple(errors), frames)
