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
    from PIL import Image
    from matplotlib.artist import Artist
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.axes import Axes
    from matplotlib.transforms import Bbox

__all__ = ["animate"]

_PALETTE_SIZE = 255
"""Colours cut from the frames for the GIF's one palette; its last entry is pure white."""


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
    without redrawing the axes every frame); the frames share one palette (:func:`_palette_frames`)
    and pillow writes the looping GIF.
    """
    ax, draw, angles = _animation_scene(linkage, frames, target, title, labels, dpi, blit=True, timing=timing,
                                        closed=closed, drawing=drawing)
    canvas = ax.figure.canvas
    canvas.draw()  # the static parts once; each frame blits the moving artists onto a copy of them
    background = canvas.copy_from_bbox(ax.figure.bbox)
    still = _pixels(canvas)
    count = len(angles)
    sheet = sorted({0, count // 2, count - 1})   # for the palette: the static scene, the moving parts, the whole path
    changes, picks = [], []
    for frame in range(count):
        artists = draw(frame)
        canvas.restore_region(background)
        for artist in sorted(artists, key=lambda a: a.get_zorder()):
            ax.draw_artist(artist)
        pixels = _pixels(canvas)
        moved = np.flatnonzero(pixels != still)
        changes.append((moved, pixels.ravel()[moved]))
        if frame in sheet:
            picks.append(pixels)
    path_gif = Path(path_gif)
    first, *rest = _palette_frames(still, changes, _palette(picks))
    first.save(path_gif, format="GIF", save_all=True, append_images=rest, duration=round(1000 / fps), loop=0)
    return path_gif


def _pixels(canvas: FigureCanvasAgg) -> np.ndarray:
    """A copy of the Agg canvas's pixels, one little-endian ``0xAABBGGRR`` word each ``(H, W)``."""
    return np.array(canvas.buffer_rgba()).view("<u4")[:, :, 0]


def _rgb(words: np.ndarray) -> np.ndarray:
    """Words of :func:`_pixels` as RGB, ``(..., 3)`` uint8."""
    return np.stack([words & 255, (words >> 8) & 255, (words >> 16) & 255], axis=-1).astype(np.uint8)


def _palette(picks: list[np.ndarray]) -> np.ndarray:
    """``(256, 3)`` uint8: :data:`_PALETTE_SIZE` colours cut (median cut) from a sheet of the
    frames ``picks`` (:func:`_pixels`), then pure white."""
    from PIL import Image

    sheet = Image.fromarray(_rgb(np.concatenate(picks, axis=0)))
    cut = sheet.quantize(_PALETTE_SIZE, method=Image.Quantize.MEDIANCUT, dither=Image.Dither.NONE)
    colours = np.array(cut.getpalette()[: 3 * _PALETTE_SIZE], dtype=np.uint8).reshape(-1, 3)
    return np.vstack([colours, np.full((256 - len(colours), 3), 255, dtype=np.uint8)])


def _palette_frames(still: np.ndarray, changes: list[tuple[np.ndarray, np.ndarray]],
                    palette: np.ndarray) -> list[Image.Image]:
    """The GIF's frames as palette images sharing ``palette``: frame ``i`` is the static scene
    ``still`` (:func:`_pixels`) with the pixels ``changes[i]`` (flat indices, their words), every
    colour mapped to its nearest palette entry (Euclidean in RGB, no dithering), so white stays
    exactly white.

    Quantizing each frame to its own palette, as pillow does by default, cost most of the time of
    writing a GIF (about 3 s of 72 frames), and pillow's mapping to a given palette goes through
    a coarse colour cache that tints the white background. Here each distinct colour of the
    animation is matched once. One palette also keeps a colour from flickering between frames.
    """
    from PIL import Image

    words = np.concatenate([still.ravel(), *(values for _, values in changes)])
    colours, inverse = np.unique(words, return_inverse=True)
    indices = _nearest(_rgb(colours), palette)[inverse.ravel()]
    still_indices, offset = indices[: still.size], still.size
    flat = palette.ravel().tolist()
    frames = []
    for moved, values in changes:
        frame = still_indices.copy()
        frame[moved] = indices[offset: offset + len(values)]
        offset += len(values)
        image = Image.fromarray(frame.reshape(still.shape))
        image.putpalette(flat)   # an "L" image with a palette becomes a "P" image
        frames.append(image)
    return frames


def _nearest(rgb: np.ndarray, palette: np.ndarray, chunk: int = 4096) -> np.ndarray:
    """The index (uint8) of the ``palette`` colour nearest to each of the colours ``rgb``
    ``(n, 3)`` (squared Euclidean distance in RGB, the first on ties), ``chunk`` colours at a time."""
    entries = palette.astype(np.int32)[None, :, :]
    parts = [((rgb[i: i + chunk].astype(np.int32)[:, None, :] - entries) ** 2).sum(axis=2).argmin(axis=1)
             for i in range(0, len(rgb), chunk)]
    return np.concatenate(parts).astype(np.uint8)
