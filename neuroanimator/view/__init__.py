"""The browser viewer: `write_page` writes one self-contained HTML page that plays a `.glb`
animation (the physical model beside its emulation, the goal markers in each view) with
orbit, pause, scrub and speed controls, the run's plot and summary beside it; `serve` serves
it on localhost; `screenshot` loads it in headless Chromium (the `viewer` extra) and saves
what it shows. The page's JavaScript (three.js, bundled from the npm registry when the
package is built: `make viewer`) ships inside the package, so nothing is fetched at run time."""

from ._page import PAGE as PAGE
from ._page import find_animation as find_animation
from ._page import write_page as write_page
from ._screenshot import screenshot as screenshot
from ._serve import serve as serve
