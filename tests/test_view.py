"""The browser viewer: a self-contained page that plays a run's `.glb`, checked in headless
Chromium (installed by `make test`); its command's errors; serving it on localhost."""

from __future__ import annotations

import re
import threading
import urllib.request

import imageio.v2 as imageio
import numpy as np
import pytest

from neuroanimator import NeuroAnimatorError
from neuroanimator.cli import main
from neuroanimator.control import get_task
from neuroanimator.gltf import write_glb
from neuroanimator.physics import load_model
from neuroanimator.view import find_animation, write_page
from neuroanimator.view._serve import server


def pendulum_run(folder, seconds=1.0, fps=30):
    """A run's folder holding control.glb: the active pendulum swinging from a tilted release,
    and, as its emulation, the same motion slowed down, with the reach task's ghost goal."""
    model = load_model("pendulum-active")
    start = np.zeros((1, model.layout.state.size))
    start[0, :3] = (1.0, -0.5, 0.3)
    steps = int(seconds / model.dt)
    fine = model.simulate(start, np.zeros((1, steps, model.layout.control.size)))[0]
    physical = fine[:: round(1 / (fps * model.dt))]
    emulated = physical.copy()
    emulated[:, :3] *= 0.8
    task = get_task("pendulum-reach")
    folder.mkdir(parents=True, exist_ok=True)
    write_glb(model, physical, emulated, folder / "control.glb", fps=fps,
              markers=task.markers(model, np.array([-0.4, 0.2, 0.1])))
    return folder


def test_page_is_self_contained(tmp_path):
    folder = pendulum_run(tmp_path / "run")
    (folder / "summary.json").write_text('{"task": "pendulum-reach", "open_loop": {"met": true, "errors": {"angle": 0.01}}}')
    page = write_page(folder)
    text = page.read_text()
    assert page == folder / "view.html"
    assert "pendulum-reach" in text and "open loop" in text and "met" in text
    # No request leaves the page: no external scripts, styles, images or imports.
    assert not re.search(r"""(src|href)\s*=\s*["']?(https?:)?//""", text)
    assert not re.search(r"""import\s*\(\s*["']https?:""", text)
    assert "</script" not in text.split('<script id="neuroanimator-data" type="application/json">')[1].split("</script>")[0]


def test_view_errors_are_one_line(tmp_path, capsys):
    empty = tmp_path / "empty"
    empty.mkdir()
    assert main(["view", str(empty)]) == 2
    assert "holds no .glb" in capsys.readouterr().err
    assert main(["view", str(tmp_path / "missing")]) == 2
    assert "no such folder" in capsys.readouterr().err
    folder = pendulum_run(tmp_path / "run")
    assert main(["view", str(folder), "--at", "1"]) == 2
    assert "--screenshot" in capsys.readouterr().err
    (folder / "view.html").write_text("mine")
    assert main(["view", str(folder)]) == 2
    assert "--overwrite" in capsys.readouterr().err
    assert (folder / "view.html").read_text() == "mine"  # nothing overwritten
    (folder / "second.glb").write_bytes(b"")
    (folder / "control.glb").rename(folder / "first.glb")
    with pytest.raises(NeuroAnimatorError, match="2 .glb files"):
        find_animation(folder)


def test_served_page_is_the_written_one(tmp_path):
    page = write_page(pendulum_run(tmp_path / "run"))
    httpd = server(page, port=0)
    thread = threading.Thread(target=httpd.serve_forever, daemon=True)
    thread.start()
    try:
        with urllib.request.urlopen(f"http://127.0.0.1:{httpd.server_address[1]}/view.html", timeout=10) as reply:
            assert reply.read() == page.read_bytes()
    finally:
        httpd.shutdown()
        httpd.server_close()


@pytest.mark.slow
def test_page_in_headless_chromium_shows_both_animations_and_the_goal(tmp_path, capsys):
    folder = pendulum_run(tmp_path / "run")
    shot = tmp_path / "shot.png"
    assert main(["view", str(folder), "--screenshot", str(shot), "--at", "0.5", "--size", "960", "540"]) == 0
    out = capsys.readouterr()
    assert "logged" not in out.out, out.out  # no console errors, no uncaught exceptions
    image = imageio.imread(shot)[..., :3].astype(int)
    assert image.shape == (540, 960, 3)
    canvas = image[:, : 960 - 360]  # the side panel is 360 px wide
    r, g, b = canvas[..., 0], canvas[..., 1], canvas[..., 2]
    emulated = (b > r + 60) & (b > g + 15)  # the emulator's blue tint
    physical_green = (g > r + 40) & (g > b + 20)  # the physical pendulum's green link
    goal = (r > g + 60) & (b > g + 40)  # the magenta ghost of the goal pose
    for name, mask in (("emulated", emulated), ("physical", physical_green), ("goal", goal)):
        assert mask.sum() > 100, f"the {name} animation is not drawn ({mask.sum()} pixels)"
    # side by side: the emulation stands to the right of the physical model
    columns = np.arange(canvas.shape[1])
    assert (columns[None] * emulated).sum() / emulated.sum() > (columns[None] * physical_green).sum() / physical_green.sum()
