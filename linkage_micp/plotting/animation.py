"""An animated GIF of one crank cycle: the static scene drawn once, the moving pose blitted."""

from __future__ import annotations

from collections.abc import Callable
import math
from pathlib import Path
from typing import TYPE_CHECKING, NamedTuple

import numpy as np
from numpy.typing import ArrayLike

from ..errors import OptionsError
from ..kinematics import crank_angles, simulate
from ..linkage import Linkage
from .layout import _label_joints, _title
from .parts import _draw_frame, _draw_met, _draw_pose, _draw_target
from .scene import (_FAIL, _PATH, _PATH_ZORDER, _Samples, _bounds, _dense, _lock_message, _new_axes, _samples, _size,
                    _style_axes)

if TYPE_CHECKING:
    from matplotlib.artist import Artist
    from matplotlib.axes import Axes
    from matplotlib.transforms import Bbox

__all__ = ["animate"]


class _Scene(NamedTuple):
    """A one-cycle animation: its axes, ``draw(i)`` that puts frame ``i`` on them, and the crank
    angle of every frame."""

    ax: Axes
    draw: Callable[[int], list[Artist]]
    angles: np.ndarray


def _frame_steps(frames: int, substeps: int, samples: _Samples | None) -> tuple[np.ndarray, np.ndarray]:
    """The crank angles simulated for the traced path and the index among them of every frame.

    The frames are ``2*pi*i/frames``, each ``substeps`` path steps apart; under free timing the
    matched angles of the samples (taken modulo ``2*pi``) are frames and path steps too, so the
    crank passes every sample at its matched angle.
    """
    path = crank_angles(frames * substeps)
    if samples is None or not samples.free:
        return path, np.arange(frames) * substeps
    steps = np.unique(np.concatenate([path, samples.in_turn]))
    return steps, np.searchsorted(steps, np.unique(np.concatenate([path[::substeps], samples.in_turn])))


def _animation_scene(
    linkage: Linkage, frames: int, target: ArrayLike | None, title: str | None, labels: bool, dpi: float,
    blit: bool, timing: str = "timed", closed: bool = True, drawing: ArrayLike | None = None,
) -> _Scene:
    """The static figure of a one-cycle animation and ``draw(i)``, which puts frame ``i`` on it.

    Frame ``i`` shows crank angle ``angles[i]`` with the path traced so far: ``2*pi*i/frames``,
    and under free timing the samples' matched angles too, with every sample met so far
    marked (:func:`_frame_steps`). ``draw`` removes the previous frame's pose and returns every
    moving artist. With ``blit`` the moving artists are marked animated (a normal draw skips
    them; the caller blits them onto the background).
    """
    if frames < 1:
        raise OptionsError(f"animate: frames must be at least 1, got {frames}")
    samples = _samples(linkage, target, timing, closed, drawing)
    steps, shown_at = _frame_steps(frames, max(1, math.ceil(360 / frames)), samples)
    dense = simulate(linkage, steps)
    low, high = _bounds(linkage, dense, None if samples is None else samples.extent)
    size = _size(low, high)
    ax = _new_axes(low, high, dpi=dpi)
    _style_axes(ax, low, high)
    _draw_frame(ax, linkage, size)
    if samples is not None:
        _draw_target(ax, samples, whiskers=False)
    check = _dense(linkage, dense)
    full_title = _title(title, _lock_message(check))
    if full_title:
        ax.set_title(full_title, fontsize=10, color=_FAIL if check.failure else "black")
    path = dense.end_effector_path
    (traced,) = ax.plot([], [], color=_PATH, linewidth=1.8, zorder=_PATH_ZORDER, animated=blit)
    clock = ax.text(0.02, 0.97, "", transform=ax.transAxes, fontsize=9, va="top", color="#34495e", animated=blit,
                    bbox={"facecolor": "white", "edgecolor": "none", "alpha": 0.8, "pad": 1.5})
    shown: list[Artist] = []
    avoid: list[Bbox] = []   # the static texts, which joint labels keep clear of (measured once)
    met = None if samples is None or not samples.free else samples.in_turn

    def draw(frame: int) -> list[Artist]:
        for artist in shown:
            artist.remove()
        k = shown_at[frame]
        traced.set_data(path[: k + 1, 0], path[: k + 1, 1])
        clock.set_text(f"t = {math.degrees(dense.angles[k]):5.1f}\N{DEGREE SIGN}")
        shown[:] = _draw_pose(ax, linkage, dense.positions[k])
        if met is not None:
            shown.extend(_draw_met(ax, samples, met <= steps[k], met == steps[k]))
        if labels:
            if not avoid:
                avoid.extend(text.get_window_extent() for text in ax.texts if text is not clock)
            shown.extend(_label_joints(ax, linkage, dense.positions[k], avoid))
        for artist in shown:
            artist.set_animated(blit)
        return [traced, *shown, clock]

    return _Scene(ax, draw, steps[shown_at])


def animate(
    linkage: Linkage,
    path_gif: str | Path,
    *,
    frames: int = 72,
    fps: int = 24,
    target: ArrayLike | None = None,
    title: str | None = None,
    labels: bool = False,
    dpi: float = 80,
    timing: str = "timed",
    closed: bool = True,
    drawing: ArrayLike | None = None,
) -> Path:
    """Write an animated GIF of one crank cycle in ``frames`` frames, tracing the path as it goes.

    The axis limits are fixed to cover the whole motion (and ``target``); frame ``i`` shows crank
    angle ``2*pi*i/frames``. With ``timing="free"`` the target is drawn as in
    :func:`~linkage_micp.plotting.draw_linkage` (the ``drawing`` as a polyline, the samples as
    points) and the samples' matched angles are frames too (``frames + T`` frames at most): the
    crank passes each sample at its matched angle, where it is marked met, with its whisker. A
    linkage that locks is drawn as far as it assembles in every frame. The static parts are
    rendered once and the moving ones blitted onto them (what matplotlib's ``PillowWriter`` does,
    without redrawing the axes every frame); pillow writes the looping GIF.
    """
    from PIL import Image

    ax, draw, angles = _animation_scene(linkage, frames, target, title, labels, dpi, blit=True, timing=timing,
                                        closed=closed, drawing=drawing)
    canvas = ax.figure.canvas
    canvas.draw()  # the static parts once; each frame blits the moving artists onto a copy of them
    background = canvas.copy_from_bbox(ax.figure.bbox)
    images = []
    for frame in range(len(angles)):
        artists = draw(frame)
        canvas.restore_region(background)
        for artist in sorted(artists, key=lambda a: a.get_zorder()):
            ax.draw_artist(artist)
        images.append(Image.frombuffer("RGBA", canvas.get_width_height(), canvas.buffer_rgba()).convert("RGB"))
    path_gif = Path(path_gif)
    images[0].save(path_gif, format="GIF", save_all=True, append_images=images[1:],
                   duration=round(1000 / fps), loop=0)
    return path_gif
