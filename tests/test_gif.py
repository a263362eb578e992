"""The animated GIF of :func:`linkage_micp.plotting.animate`: every frame of the turn, one shared
palette, white kept exactly white, and each frame what the scene draws (no visible change from
quantizing)."""

from __future__ import annotations

import numpy as np
from PIL import Image

from linkage_micp.cli import main
from linkage_micp.kinematics import simulate
from linkage_micp.linkage import Linkage
from linkage_micp.outputs import write_concurrently
from linkage_micp.plotting import animate, save_figure
from linkage_micp.plotting.animation import _animation_scene, _palette_frames, _pixels
from linkage_micp.target import save_target

from format_example import FORMAT_EXAMPLE

FOUR_BAR = Linkage.from_dict(FORMAT_EXAMPLE)


def _target(T: int = 12) -> np.ndarray:
    return simulate(FOUR_BAR, T).end_effector_path + 0.05


def _frames(path) -> list[np.ndarray]:
    with Image.open(path) as image:
        out = []
        for frame in range(image.n_frames):
            image.seek(frame)
            out.append(np.asarray(image.convert("RGB")).astype(int))
        return out


def test_the_default_gif_holds_the_whole_turn(tmp_path):
    frames = _frames(animate(FOUR_BAR, tmp_path / "turn.gif", target=_target()))
    assert len(frames) == 72   # animate's default: one frame per 5 degrees
    assert all(not np.array_equal(a, b) for a, b in zip(frames, frames[1:]))   # the crank moves every frame


def test_frames_share_one_palette_with_white(tmp_path):
    path = animate(FOUR_BAR, tmp_path / "palette.gif", frames=6, target=_target())
    with Image.open(path) as image:
        palettes = []
        for frame in range(image.n_frames):
            image.seek(frame)
            palettes.append(image.convert("RGB").getcolors(1 << 16))
    first = np.asarray(Image.open(path).convert("RGB"))
    assert tuple(first[0, 0]) == (255, 255, 255)   # the figure's margin is exactly white, not tinted
    assert len(set().union(*({colour for _, colour in p} for p in palettes))) <= 256   # one palette for all


def test_each_frame_is_the_scene_drawn(tmp_path):
    target = _target()
    frames = _frames(animate(FOUR_BAR, tmp_path / "scene.gif", frames=6, target=target))
    scene = _animation_scene(FOUR_BAR, 6, target, None, labels=False, dpi=80, blit=False)
    canvas = scene.ax.figure.canvas
    for i, gif in enumerate(frames):
        scene.draw(i)
        canvas.draw()
        rgb = np.asarray(canvas.buffer_rgba())[:, :, :3].astype(int)
        white = np.all(rgb == 255, axis=2)
        assert np.mean(white == np.all(gif == 255, axis=2)) > 0.999, i   # white stays white, nothing else turns white
        assert np.abs(gif - rgb).mean() < 1.0, i   # levels of 0..255: invisible


def test_palette_frames_map_each_colour_to_its_nearest_entry():
    still = np.full((2, 3), 0xFFFFFFFF, dtype="<u4")   # white, opaque
    red, near_red = 0xFF0000FE, 0xFF0101F0   # words 0xAABBGGRR
    palette = np.array([[250, 0, 0], [0, 0, 250]] + [[255, 255, 255]] * 254, dtype=np.uint8)
    changes = [(np.array([1]), np.array([red], dtype="<u4")), (np.array([0, 5]), np.array([near_red, red], dtype="<u4"))]
    first, second = (np.asarray(f.convert("RGB")) for f in _palette_frames(still, changes, palette))
    assert first[0, 1].tolist() == [250, 0, 0] and first[0, 0].tolist() == [255, 255, 255]
    assert second[0, 0].tolist() == second[1, 2].tolist() == [250, 0, 0]
    assert second[0, 1].tolist() == [255, 255, 255]   # frame 2 does not keep frame 1's change


def test_pixels_are_the_canvas_words():
    scene = _animation_scene(FOUR_BAR, 2, None, None, labels=False, dpi=40, blit=False)
    canvas = scene.ax.figure.canvas
    canvas.draw()
    words = _pixels(canvas)
    rgba = np.asarray(canvas.buffer_rgba())
    assert words.shape == rgba.shape[:2]
    assert (words & 255 == rgba[:, :, 0]).all() and ((words >> 16) & 255 == rgba[:, :, 2]).all()


def test_a_gif_written_by_a_forked_child_is_the_same_file(tmp_path):
    target = _target()
    alone = animate(FOUR_BAR, tmp_path / "alone.gif", frames=6, target=target)
    written = write_concurrently({"figure": lambda: save_figure(FOUR_BAR, tmp_path / "f.png", target=target),
                                  "animation": lambda: animate(FOUR_BAR, tmp_path / "child.gif", frames=6, target=target)})
    assert written["animation"].read_bytes() == alone.read_bytes()


def test_synth_writes_the_whole_turn(tmp_path):
    csv = save_target(tmp_path / "t.csv", simulate(FOUR_BAR, 12).end_effector_path)
    out = tmp_path / "run"
    assert main(["synth", str(csv), "--max-nodes", "4", "--no-micp", "--time-limit", "20", "--out", str(out),
                 "--quiet"]) == 0
    frames = _frames(out / "animation.gif")
    assert len(frames) == 72 and tuple(frames[0][0, 0]) == (255, 255, 255)
    assert Image.open(out / "figure.png").format == "PNG"
