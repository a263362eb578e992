"""Figures and GIFs: what is drawn, where, and that locked linkages are drawn as far as they go."""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from matplotlib.collections import LineCollection, PolyCollection
from matplotlib.patches import Circle
from matplotlib.text import Text
from PIL import Image

from linkage_micp.errors import OptionsError, TargetCurveError
from linkage_micp.kinematics import crank_angles, simulate
from linkage_micp.linkage import Linkage, Motor, Node
from linkage_micp.plotting import animate, draw_linkage, save_figure
from linkage_micp.plotting.animation import _animation_scene
from linkage_micp.timing import match_timing
from linkage_micp.references import jansen

from format_example import FORMAT_EXAMPLE

FOUR_BAR = Linkage.from_dict(FORMAT_EXAMPLE)

def _two_dyads(pivot, n3_lengths, n4_lengths) -> Linkage:
    """Crank of radius 1 at the origin, fixed pivot n2 at ``pivot``, n3 on (n1, n2), n4 on (n1, n3)."""
    return Linkage(
        Motor((0.0, 0.0), 1.0),
        (
            Node("n1", "motor"),
            Node("n2", "fixed", position=pivot),
            Node("n3", "movable", parents=("n1", "n2"), lengths=n3_lengths, orientation=1),
            Node("n4", "movable", parents=("n1", "n3"), lengths=n4_lengths, orientation=-1),
        ),
        end_effector="n4",
    )


# n3's rods (2.0 + 1.5) cannot reach across the crank-to-pivot distance near t = pi.
LOCKED = _two_dyads((3.0, 0.0), (2.0, 1.5), (1.5, 1.2))
# n2 is 0.11 from the motor node at t = 0 in a drawing 8 across: labels at one offset would collide.
CROWDED = _two_dyads((1.1, 0.05), (3.0, 3.0), (4.0, 4.0))


def _slender(wide: bool) -> Linkage:
    """A mechanism 13 units tall (or, mirrored in y = x, wide) and 3 across, its curve 2 across."""
    return _two_dyads((12.0, 0.5) if wide else (0.5, 12.0), (12.0, 1.2), (6.5, 6.5))


def _target(T: int = 12) -> np.ndarray:
    """A target near the four-bar's own path, offset so the whiskers have length."""
    return simulate(FOUR_BAR, T).end_effector_path + [0.05, -0.03]


def test_axes_are_equal_aspect_and_cover_motion_and_target():
    target = _target()
    ax = draw_linkage(FOUR_BAR, target=target)
    assert ax.get_aspect() == 1.0
    points = np.vstack([simulate(FOUR_BAR, 360).positions.reshape(-1, 2), target])
    (x0, x1), (y0, y1) = ax.get_xlim(), ax.get_ylim()
    assert x0 < points[:, 0].min() and points[:, 0].max() < x1
    assert y0 < points[:, 1].min() and points[:, 1].max() < y1


def test_target_samples_are_joined_to_the_end_effector_at_their_times():
    target = _target(12)
    ax = draw_linkage(FOUR_BAR, target=target)
    reached = simulate(FOUR_BAR, crank_angles(12)).end_effector_path
    whiskers = [c for c in ax.collections if isinstance(c, LineCollection) and len(c.get_segments()) == 12]
    assert len(whiskers) == 1
    segments = np.array(whiskers[0].get_segments())
    np.testing.assert_allclose(segments[:, 0], reached)
    np.testing.assert_allclose(segments[:, 1], target)
    labels = {text.get_text() for text in ax.texts}
    assert {"0", "n1", "n4"} <= labels


def test_pose_rods_include_the_crank():
    ax = draw_linkage(FOUR_BAR, t=0.5, show_path=False, labels=False)
    pose = simulate(FOUR_BAR, [0.5]).positions[0]
    rods = [c for c in ax.collections if isinstance(c, LineCollection)]
    assert len(rods) == 1 and len(rods[0].get_segments()) == len(FOUR_BAR.rods)
    ends = np.array([[0.0, 0.0], pose[0]])
    crank = [line for line in ax.lines if line.get_xydata().shape == (2, 2) and np.allclose(line.get_xydata(), ends)]
    assert len(crank) == 1
    assert not any(text.get_text() == "n1" for text in ax.texts)


def test_rigid_triangles_are_shaded():
    linkage = jansen()
    ax = draw_linkage(linkage, show_path=False)
    (plates,) = [c for c in ax.collections if isinstance(c, PolyCollection)]
    pose = simulate(linkage, [0.0]).positions[0]
    drawn = sorted(sorted(map(tuple, np.round(p.vertices[:3], 9))) for p in plates.get_paths())
    ids = [("upper", "pivot", "back"), ("knee", "lower", "foot")]  # Jansen's two ternary links
    expected = sorted(sorted(tuple(np.round(pose[linkage.index(i)], 9)) for i in tri) for tri in ids)
    assert drawn == expected


def test_draws_on_given_axes():
    first = draw_linkage(FOUR_BAR)
    fig = first.figure
    other = fig.add_subplot(2, 1, 2)
    assert draw_linkage(LOCKED, ax=other) is other


def test_locked_linkage_title_and_failure_circles():
    ax = draw_linkage(LOCKED, t=np.pi)
    assert "locks at t = " in ax.get_title() and "(node n3)" in ax.get_title()
    labelled = [p for p in ax.patches if isinstance(p, Circle) and str(p.get_label()).startswith("rods of n3")]
    assert [p.get_radius() for p in labelled] == [2.0]  # the legend entry sits on the first of n3's circles
    circles = {round(p.get_radius(), 9) for p in ax.patches if isinstance(p, Circle)}
    assert {1.0, 1.5, 2.0} <= circles  # crank circle and both of n3's rod circles


def test_assembling_linkage_has_no_lock_title():
    assert "locks" not in draw_linkage(FOUR_BAR, title="four-bar").get_title()


def test_save_figure_writes_png(tmp_path):
    path = save_figure(LOCKED, tmp_path / "locked.png", target=_target(), title="locked")
    with Image.open(path) as image:
        assert image.format == "PNG" and image.width > 600 and image.height > 600


def test_animate_writes_one_frame_per_step(tmp_path):
    path = animate(LOCKED, tmp_path / "locked.gif", frames=8, fps=10, target=_target())
    with Image.open(path) as image:
        assert image.format == "GIF" and image.n_frames == 8 and image.info["duration"] == 100
        frames = []
        for frame in range(image.n_frames):
            image.seek(frame)
            frames.append(np.asarray(image.convert("RGB")))
    assert len({frame.shape for frame in frames}) == 1
    assert not np.array_equal(frames[0], frames[4])  # the crank has turned half a cycle


def test_rejects_bad_target_and_frame_count(tmp_path):
    with pytest.raises(TargetCurveError, match=r"shape \(T, 2\)"):
        draw_linkage(FOUR_BAR, target=np.zeros((4, 3)))
    with pytest.raises(OptionsError, match="frames"):
        animate(FOUR_BAR, tmp_path / "x.gif", frames=0)


def test_importing_plotting_does_not_import_matplotlib():
    code = "import sys, linkage_micp.plotting; print('matplotlib' in sys.modules)"
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    assert done.stdout.strip() == "False"


def _drawn_texts(fig) -> list[Text]:
    """Every non-empty visible text of ``fig``, tick labels only where their tick is in view."""
    stale = set()
    for ax in fig.axes:
        for axis in (ax.xaxis, ax.yaxis):
            low, high = sorted(axis.get_view_interval())
            stale |= {id(tick.label1) for tick in axis.get_major_ticks() + axis.get_minor_ticks()
                      if not low - 1e-9 <= tick.get_loc() <= high + 1e-9}
    return [t for t in fig.findobj(Text) if t.get_visible() and t.get_text() and id(t) not in stale]


def _overlap_area(a, b) -> float:
    return max(0.0, min(a.x1, b.x1) - max(a.x0, b.x0)) * max(0.0, min(a.y1, b.y1) - max(a.y0, b.y0))


def _joint_label_boxes(ax, linkage):
    ids = set(linkage.ids)
    return [t.get_window_extent() for t in ax.texts if t.get_text() in ids]


@pytest.mark.parametrize("linkage", [_slender(wide=False), _slender(wide=True), CROWDED, jansen()],
                         ids=["tall", "wide", "crowded", "jansen"])
def test_no_text_is_clipped_and_joint_labels_do_not_overlap(linkage):
    target = simulate(linkage, 12).end_effector_path + 0.05
    ax = draw_linkage(linkage, target=target, title="a title that names the mechanism and its error")
    fig = ax.figure
    fig.draw_without_rendering()
    frame = fig.bbox
    texts = _drawn_texts(fig)
    assert any(t.get_text() == "target (12 points)" for t in texts)  # the legend is among them
    for text in texts:
        box = text.get_window_extent()
        assert frame.x0 - 0.5 <= box.x0 and box.x1 <= frame.x1 + 0.5, text.get_text()
        assert frame.y0 - 0.5 <= box.y0 and box.y1 <= frame.y1 + 0.5, text.get_text()
    boxes = _joint_label_boxes(ax, linkage)
    assert len(boxes) == len(linkage.nodes)
    for i, a in enumerate(boxes):
        for b in boxes[:i]:
            assert _overlap_area(a, b) == 0.0


def test_figure_follows_the_mechanism_aspect():
    tall = draw_linkage(_slender(wide=False)).figure.get_size_inches()
    wide = draw_linkage(_slender(wide=True)).figure.get_size_inches()
    assert tall[1] > 1.4 * tall[0] and wide[0] > 2 * wide[1]


def test_inset_zooms_on_a_small_curve():
    linkage = _slender(wide=False)
    target = simulate(linkage, 12).end_effector_path + 0.05
    ax = draw_linkage(linkage, target=target)
    (inset,) = ax.child_axes
    (x0, x1), (y0, y1) = inset.get_xlim(), inset.get_ylim()
    assert x0 < target[:, 0].min() and target[:, 0].max() < x1 and y0 < target[:, 1].min() and target[:, 1].max() < y1
    assert x1 - x0 < 0.4 * np.ptp(ax.get_ylim())  # zoomed: the mechanism is 13 tall, the view 2-3 across
    assert {t.get_text() for t in inset.texts} >= {"0", "11"}  # the numbers are where they can be read
    assert not any(t.get_text() == "0" for t in ax.texts)
    assert ax.figure.bbox.contains(*inset.get_window_extent().p0)


def test_no_inset_when_the_curve_is_as_large_as_the_mechanism():
    assert draw_linkage(FOUR_BAR, target=_target()).child_axes == []


def test_animation_with_joint_labels_writes_every_frame(tmp_path):
    path = animate(CROWDED, tmp_path / "crowded.gif", frames=2, labels=True)
    with Image.open(path) as image:
        assert image.n_frames == 2


# -- targets without timing (docs/timing.md) ---------------------------------------------------
def _uneven_samples(T: int = 14, seed: int = 3) -> tuple[np.ndarray, np.ndarray]:
    """The four-bar's end effector at ``T`` sorted random (uneven, unknown) crank angles, offset
    so the whiskers have length; and those angles."""
    angles = np.sort(np.random.default_rng(seed).uniform(0.0, 2 * np.pi, T))
    return simulate(FOUR_BAR, angles).end_effector_path + [0.03, -0.02], angles


def _whiskers(ax, T: int) -> np.ndarray:
    (whiskers,) = [c for c in ax.collections if isinstance(c, LineCollection) and len(c.get_segments()) == T]
    return np.array(whiskers.get_segments())


def test_free_timing_figure_joins_samples_to_the_path_at_their_matched_angles():
    target, _ = _uneven_samples()
    drawing = np.vstack([target, target[:1]])  # a drawing that repeats its first point, as digitized ones do
    ax = draw_linkage(FOUR_BAR, target=target, timing="free", drawing=drawing)
    matched = match_timing(FOUR_BAR, target)
    on_path = simulate(FOUR_BAR, matched.angles).end_effector_path
    segments = _whiskers(ax, len(target))
    np.testing.assert_allclose(segments[:, 0], on_path, atol=1e-9)
    np.testing.assert_allclose(segments[:, 1], target, atol=0)
    assert np.max(np.linalg.norm(segments[:, 0] - target - [-0.03, 0.02], axis=1)) < 0.05  # near the true angles
    (polyline,) = [line for line in ax.lines if line.get_label().startswith("drawing")]
    np.testing.assert_array_equal(polyline.get_xydata(), np.vstack([drawing, drawing[:1]]))
    assert {"samples (14 points)", "drawing (15 points)"} <= set(ax.get_legend_handles_labels()[1])


def test_free_timing_figure_of_an_open_path_draws_the_samples_as_an_open_polyline():
    target, _ = _uneven_samples()
    ax = draw_linkage(FOUR_BAR, target=target[:9], timing="free", closed=False)
    (polyline,) = [line for line in ax.lines if line.get_label().startswith("drawing")]
    np.testing.assert_array_equal(polyline.get_xydata(), target[:9])
    timed = draw_linkage(FOUR_BAR, target=target)
    assert not any(line.get_label().startswith("drawing") for line in timed.lines)


def _effector(artists) -> np.ndarray:
    (marker,) = [a for a in artists if a.get_gid() == "end-effector"]
    return np.asarray(marker.get_xydata(), dtype=float).reshape(2)


def test_free_timing_animation_passes_every_sample_at_its_matched_angle():
    target, _ = _uneven_samples()
    scene = _animation_scene(FOUR_BAR, 36, target, None, labels=False, dpi=60, blit=False, timing="free")
    matched = match_timing(FOUR_BAR, target)
    on_path = simulate(FOUR_BAR, matched.angles).end_effector_path
    assert len(scene.angles) == 36 + len(target) and np.all(np.diff(scene.angles) > 0)
    for d, angle in enumerate(np.mod(matched.angles, 2 * np.pi)):
        (frame,) = np.flatnonzero(scene.angles == angle)
        artists = scene.draw(frame)
        np.testing.assert_allclose(_effector(artists), on_path[d], atol=1e-6)
        rings = [a for a in artists if getattr(a, "get_markersize", lambda: 0)() == 11]
        assert len(rings) == 1 and np.any(np.all(np.isclose(rings[0].get_xydata(), target[d]), axis=1))
    last = scene.draw(len(scene.angles) - 1)
    whiskers = [a for a in last if isinstance(a, LineCollection) and len(a.get_segments()) == len(target)]
    assert len(whiskers) == 1  # every sample met by the end of the cycle
    np.testing.assert_allclose(np.array(whiskers[0].get_segments())[:, 1], target)


def test_timed_animation_frames_are_the_equal_crank_steps():
    scene = _animation_scene(FOUR_BAR, 8, _target(), None, labels=False, dpi=60, blit=False)
    np.testing.assert_array_equal(scene.angles, crank_angles(360)[::45])
    np.testing.assert_allclose(_effector(scene.draw(2)), simulate(FOUR_BAR, [np.pi / 2]).end_effector_path[0])


def test_free_timing_gif_has_a_frame_per_sample(tmp_path):
    target, _ = _uneven_samples(T=6)
    path = animate(FOUR_BAR, tmp_path / "free.gif", frames=12, target=target, timing="free")
    with Image.open(path) as image:
        assert image.n_frames == 12 + 6


def test_a_drawing_without_samples_and_a_bad_timing_are_refused():
    with pytest.raises(TargetCurveError, match="target="):
        draw_linkage(FOUR_BAR, drawing=_target())
    with pytest.raises(OptionsError, match="timing"):
        draw_linkage(FOUR_BAR, target=_target(), timing="untimed")


def test_the_pictures_example_of_the_timing_page_runs(tmp_path, monkeypatch):
    page = (Path(__file__).resolve().parents[1] / "docs" / "timing.md").read_text()
    pictures = page[page.index("## Pictures"):page.index("## How the angles are found")]
    (code,) = re.findall(r"```python\n(.*?)```", pictures, flags=re.S)
    assert "images/free_timing.png" in pictures and "docs/images/free_timing.png" in code
    monkeypatch.chdir(tmp_path)
    (tmp_path / "docs" / "images").mkdir(parents=True)
    exec(compile(code, "timing.md Pictures", "exec"), {})
    with Image.open(tmp_path / "docs" / "images" / "free_timing.png") as image:
        assert image.format == "PNG" and image.width > 400


def test_a_free_timing_result_is_drawn_with_its_samples_and_its_drawing():
    from linkage_micp.display import result_png, target_view
    from linkage_micp.synthesis import synthesize

    angles = np.sort(np.random.default_rng(7).uniform(0.0, 2 * np.pi, 100))
    drawing = simulate(FOUR_BAR, angles).end_effector_path
    result = synthesize(drawing, timing="free", samples=10, max_nodes=4, micp=False, time_limit=20)
    assert result.ok
    view = target_view(result)
    assert view["timing"] == "free" and view["closed"] is True
    np.testing.assert_array_equal(view["target"], result.samples)
    np.testing.assert_array_equal(view["drawing"], drawing)
    ax = draw_linkage(result.linkage, **view)
    on_path = simulate(result.linkage, result.verification.angles).end_effector_path
    segments = _whiskers(ax, 10)
    np.testing.assert_allclose(segments[:, 0], on_path, atol=1e-9)
    np.testing.assert_array_equal(segments[:, 1], result.samples)
    assert result_png(result).startswith(b"\x89PNG")
    timed = synthesize(drawing[::10], max_nodes=4, micp=False, time_limit=20)
    timed_view = target_view(timed)
    assert list(timed_view) == ["target"] and timed_view["target"] is timed.target
