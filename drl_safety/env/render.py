"""Headless top-down rendering (Pillow): road, lanes, signals, ego, opponents, rangefinder rays.

No display is needed. :func:`render_frame` returns an ``(H, W, 3)`` uint8 array, north up,
following the ego: the view is centred :data:`LOOK_AHEAD_S` seconds of travel ahead of it and
its side fits its speed (:func:`view_extent`: :data:`VIEW_MIN_M` standing, ``VIEW_MIN_M +
VIEW_PER_MPS * v`` moving, at most :data:`VIEW_MAX_M`). Stop lines of traffic lights are drawn
across their lanes in the colour of their current state. :class:`EpisodeRecorder` collects
the frames of an episode (smoothing the zoom) and :func:`save_video` writes GIF (Pillow) or MP4
(imageio with its ffmpeg plugin, ``pip install imageio-ffmpeg``, the ``video`` extra).
"""

from __future__ import annotations

import math
import os
import weakref
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import shapely
from numpy.typing import NDArray
from PIL import Image, ImageDraw

from drl_safety.env.signals import signal_state
from drl_safety.io import atomic_path
from drl_safety.world.geometry import rect_corners

if TYPE_CHECKING:
    from drl_safety.env.driving_env import SumoDrivingEnv
    from drl_safety.world.road import Road

SIZE_PX = 400  # image width and height [px]
VIEW_M = 120.0  # side of the square view at 10 m/s [m] (the old fixed view)
VIEW_MIN_M = 60.0  # side of the view of a standing ego [m]
VIEW_PER_MPS = 6.0  # the side grows by this per m/s of speed [m / (m/s)]: about 3 s each way
VIEW_MAX_M = 400.0  # side of the view at 56 m/s and above [m]
LOOK_AHEAD_S = 1.0  # the view's centre is this much travel ahead of the ego [s]
ZOOM_TAU_S = 2.0  # time constant of the recorder's zoom smoothing [s]
ROAD = (70, 70, 78)
GRASS = (96, 140, 80)
LANE = (110, 110, 118)
EGO = (40, 110, 255)
OPP = (230, 60, 50)
RAY = (255, 220, 60)
WHITE = (255, 255, 255)
BLACK = (0, 0, 0)
SIGNAL_COLOURS = {"red": (235, 30, 30), "amber": (255, 170, 0), "green": (40, 220, 60)}
#: Every colour a frame uses: GIF frames are mapped onto exactly these (no dithering).
PALETTE = (ROAD, GRASS, LANE, EGO, OPP, RAY, WHITE, BLACK, *SIGNAL_COLOURS.values())


def view_extent(speed_mps: float) -> float:
    """Side [m] of the square view for an ego at ``speed_mps`` (module docstring)."""
    return min(max(VIEW_MIN_M + VIEW_PER_MPS * abs(speed_mps), VIEW_MIN_M), VIEW_MAX_M)


def render_frame(
    env: SumoDrivingEnv,
    size_px: int = SIZE_PX,
    view_m: float | None = None,
    rays: bool = True,
    caption: str = "",
) -> NDArray[np.uint8]:
    """Draw the scene around the ego, north up; ``view_m`` None: :func:`view_extent` of its
    speed. ``caption``: a second line of text (e.g. the controller)."""
    st = env.state
    if st is None:
        return np.zeros((size_px, size_px, 3), dtype=np.uint8)
    speed = math.hypot(st.vx, st.vy)
    view = view_extent(speed) if view_m is None else float(view_m)
    scale = size_px / view
    ahead = LOOK_AHEAD_S * max(st.vx, 0.0)
    cx, cy = st.x + ahead * math.cos(st.psi), st.y + ahead * math.sin(st.psi)

    def px(points: NDArray[np.float64]) -> list[tuple[float, float]]:
        p = np.asarray(points, dtype=float)
        u = (p[:, 0] - cx) * scale + size_px / 2
        v = size_px / 2 - (p[:, 1] - cy) * scale
        return list(zip(u.tolist(), v.tolist(), strict=True))

    img = Image.new("RGB", (size_px, size_px), GRASS)
    draw = ImageDraw.Draw(img)
    half = 0.5 * view
    box = (cx - half, cy - half, cx + half, cy + half)
    _draw_road(draw, env, box, px)
    _draw_signals(draw, env, box, px, max(3, round(0.8 * scale)))
    if rays and env.last_obs is not None:
        track = env.last_obs["track"]
        for ang, d in zip(env.sensor_cfg.track_angles, track, strict=True):
            if d <= 0:
                continue
            end = np.array([[st.x + d * math.cos(st.psi + ang), st.y + d * math.sin(st.psi + ang)]])
            draw.line(px(np.array([[st.x, st.y]])) + px(end), fill=RAY, width=1)
    nb = env.neighbours
    if nb is not None and nb.xy.shape[0]:
        corners = rect_corners(nb.xy[:, 0], nb.xy[:, 1], nb.heading, nb.length, nb.width)
        for c in corners:
            draw.polygon(px(c), fill=OPP, outline=BLACK)
    p = env.params
    ego = rect_corners(
        np.array([st.x]),
        np.array([st.y]),
        np.array([st.psi]),
        np.array([p.length]),
        np.array([p.width]),
    )[0]
    draw.polygon(px(ego), fill=EGO, outline=WHITE)
    draw.text((6, 6), _status_text(env.last_info, speed), fill=WHITE)
    if caption:
        draw.text((6, 20), caption, fill=WHITE)
    draw.line([(6, size_px - 8), (6 + 20.0 * scale, size_px - 8)], fill=WHITE, width=2)
    draw.text((10 + 20.0 * scale, size_px - 14), "20 m", fill=WHITE)
    return np.asarray(img, dtype=np.uint8)


def _status_text(info: dict[str, Any], speed: float) -> str:
    """First caption line: time, speed, the signal ahead and how the episode ended."""
    text = f"t={info.get('sim_time_s', 0):.1f}s v={3.6 * speed:.0f}km/h"
    if info.get("signal_state") is not None:
        text += f" signal {info['signal_state']} {info['signal_distance_m']:.0f}m"
    end = info.get("termination") or info.get("truncated_reason")
    return f"{text} [{end}]" if end else text


class _Sketch:
    """What a frame draws of a road, precomputed once per road: the normal lanes' centrelines
    with their bounding boxes, and (once per simulation) every stop line of every traffic light
    as a segment across its lane."""

    def __init__(self, road: Road) -> None:
        self.road = road
        self.lanes = [
            shp for info, shp in zip(road.lanes, road.lane_shapes, strict=True) if not info.internal
        ]
        self.boxes = np.array(
            [(s[:, 0].min(), s[:, 1].min(), s[:, 0].max(), s[:, 1].max()) for s in self.lanes]
        ).reshape(-1, 4)
        self._links_of: int | None = None  # id of the links table the stop lines come from
        self.stop_lines: list[tuple[str, int, NDArray[np.float64]]] = []  # tls, link, (2, 2)

    def visible_lanes(self, box: tuple[float, ...]) -> list[NDArray[np.float64]]:
        """Centrelines whose bounding box overlaps ``box`` (x0, y0, x1, y1)."""
        b = self.boxes
        hit = (b[:, 0] <= box[2]) & (b[:, 2] >= box[0]) & (b[:, 1] <= box[3]) & (b[:, 3] >= box[1])
        return [self.lanes[i] for i in np.flatnonzero(hit).tolist()]

    def update_stop_lines(self, links: dict[str, tuple[str, ...]]) -> None:
        """The stop-line segments of ``links`` (the sim's table; rebuilt when it changes)."""
        if self._links_of == id(links):
            return
        self._links_of = id(links)
        road = self.road
        self.stop_lines = []
        for tls_id, lanes in links.items():
            for k, lane_id in enumerate(lanes):
                i = road.lane_index.get(lane_id)
                if i is None:
                    continue
                shp = road.lane_shapes[i]
                (ax, ay), (bx, by) = shp[-2], shp[-1]
                h = math.atan2(by - ay, bx - ax)
                w = 0.5 * road.lanes[i].width
                nx, ny = -math.sin(h) * w, math.cos(h) * w
                self.stop_lines.append(
                    (tls_id, k, np.array([[bx - nx, by - ny], [bx + nx, by + ny]]))
                )


_SKETCHES: weakref.WeakKeyDictionary[Road, _Sketch] = weakref.WeakKeyDictionary()


def _sketch(road: Road) -> _Sketch:
    """The road's :class:`_Sketch` (built on first use)."""
    sketch = _SKETCHES.get(road)
    if sketch is None:
        sketch = _SKETCHES[road] = _Sketch(road)
    return sketch


def _draw_road(
    draw: ImageDraw.ImageDraw, env: SumoDrivingEnv, box: tuple[float, ...], px: Any
) -> None:
    """The drivable area clipped to the view, and the centrelines of normal lanes in it."""
    clipped = shapely.clip_by_rect(env.road.area, *box)
    for g in getattr(clipped, "geoms", [clipped]):
        if g.is_empty or g.geom_type != "Polygon":
            continue
        draw.polygon(px(np.asarray(g.exterior.coords)), fill=ROAD)
        for ring in g.interiors:
            draw.polygon(px(np.asarray(ring.coords)), fill=GRASS)
    for shp in _sketch(env.road).visible_lanes(box):
        draw.line(px(shp), fill=LANE, width=1)


def _draw_signals(
    draw: ImageDraw.ImageDraw, env: SumoDrivingEnv, box: tuple[float, ...], px: Any, width: int
) -> None:
    """Each traffic light's stop lines in the view, across their lanes, in their state."""
    if not env.sim.running or not env.sim.has_signals:
        return
    x0, y0, x1, y1 = box
    sketch = _sketch(env.road)
    sketch.update_stop_lines(env.sim.signal_links())
    visible = [
        (tls_id, k, seg)
        for tls_id, k, seg in sketch.stop_lines
        if x0 <= seg[0, 0] <= x1 and y0 <= seg[0, 1] <= y1
    ]
    if not visible:
        return
    states = env.sim.signal_states()
    for tls_id, k, seg in visible:
        state = states.get(tls_id, "")
        if k < len(state):
            draw.line(px(seg), fill=SIGNAL_COLOURS[signal_state(state[k])], width=width)


class EpisodeRecorder:
    """Collects an episode's frames for :func:`save_video`: call :meth:`capture` after the
    reset and after every step. The zoom follows the speed smoothed with time constant
    :data:`ZOOM_TAU_S` (no pumping when the ego brakes); GIF frames are kept palette-mapped
    (one byte per pixel, :data:`PALETTE`)."""

    def __init__(self, size_px: int = SIZE_PX, caption: str = "", every: int = 1) -> None:
        if every < 1:
            raise ValueError(f"every must be >= 1 step, got {every}")
        self.size_px = int(size_px)
        self.caption = caption
        self.every = int(every)
        self.frames: list[Image.Image] = []
        self._speed: float | None = None
        self._calls = 0
        pal = Image.new("P", (1, 1))
        pal.putpalette([c for rgb in PALETTE for c in rgb])
        self._palette = pal

    def capture(self, env: SumoDrivingEnv) -> None:
        """Render the env's current state (every ``every``-th call) and keep the frame."""
        st = env.state
        speed = 0.0 if st is None else math.hypot(st.vx, st.vy)
        dt = env.config.step_length
        if self._speed is None:
            self._speed = speed
        else:
            self._speed += (speed - self._speed) * min(1.0, dt / ZOOM_TAU_S)
        self._calls += 1
        if (self._calls - 1) % self.every:
            return
        frame = render_frame(env, self.size_px, view_extent(self._speed), caption=self.caption)
        img = Image.fromarray(frame).quantize(palette=self._palette, dither=Image.Dither.NONE)
        self.frames.append(img)

    def save(self, path: str | os.PathLike[str], fps: float) -> Path:
        """Write the frames (:func:`save_video`) at ``fps`` frames per second."""
        return save_video(self.frames, path, fps)


def save_video(
    frames: Sequence[NDArray[np.uint8] | Image.Image], path: str | os.PathLike[str], fps: float = 10
) -> Path:
    """Write frames (``(H, W, 3)`` uint8 arrays or Pillow images) to ``path``: ``.gif`` with
    Pillow, ``.mp4`` with imageio's ffmpeg plugin, ``fps`` frames per second.

    Written atomically (:func:`drl_safety.io.atomic_path`), so a partial file never remains.
    """
    out = Path(path)
    check_video_path(out)
    if not frames:
        raise ValueError(f"no frames to write to {str(out)!r}")
    with atomic_path(out) as tmp:
        if out.suffix.lower() == ".gif":
            _write_gif(frames, tmp, fps)
        else:
            _write_mp4(frames, tmp, fps)
    return out


def check_video_path(path: str | os.PathLike[str]) -> Path:
    """``path`` if it names a ``.gif`` or ``.mp4`` (for ``.mp4``: imageio-ffmpeg is
    installed), else ValueError naming it: checked before an episode is run for it."""
    out = Path(path)
    suffix = out.suffix.lower()
    if suffix not in (".gif", ".mp4"):
        raise ValueError(f"unsupported video format {suffix!r} for {str(out)!r}: use .gif or .mp4")
    if suffix == ".mp4":
        try:
            import imageio_ffmpeg  # noqa: F401
        except ImportError:
            raise ValueError(
                f"{str(out)!r}: MP4 needs the imageio-ffmpeg package (pip install imageio-ffmpeg,"
                " or the package's 'video' extra); or save as .gif"
            ) from None
    return out


def _write_gif(frames: Sequence[NDArray[np.uint8] | Image.Image], tmp: Path, fps: float) -> None:
    imgs = [f if isinstance(f, Image.Image) else Image.fromarray(f) for f in frames]
    imgs[0].save(
        tmp,
        save_all=True,
        append_images=imgs[1:],
        duration=round(1000 / fps),
        loop=0,
        format="GIF",
    )


def _write_mp4(frames: Sequence[NDArray[np.uint8] | Image.Image], tmp: Path, fps: float) -> None:
    """H.264 in an MP4 container through imageio-ffmpeg's ffmpeg (streamed frame by frame)."""
    try:
        import imageio_ffmpeg
    except ImportError as exc:
        raise RuntimeError(
            "MP4 needs the imageio-ffmpeg package (pip install imageio-ffmpeg); or save as .gif"
        ) from exc
    first = frames[0]
    height, width = (
        np.asarray(first).shape[:2] if not isinstance(first, Image.Image) else first.size[::-1]
    )
    # the temporary file's name does not end in .mp4: name the container for ffmpeg
    writer = imageio_ffmpeg.write_frames(
        str(tmp), (width, height), fps=fps, output_params=["-f", "mp4"], macro_block_size=1
    )
    writer.send(None)  # start ffmpeg
    try:
        for f in frames:
            rgb = np.asarray(f.convert("RGB")) if isinstance(f, Image.Image) else f
            writer.send(np.ascontiguousarray(rgb, dtype=np.uint8))
    finally:
        writer.close()
