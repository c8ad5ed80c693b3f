"""Render run frames as images: antialiased disks in a periodic box, on Taichi kernels.

The snapshots follow the paper's Figs. 6 and 8: driven particles black, passive particles
orange. Two more colourings show dynamics: ``displacement`` (|r(t) - r(t_ref)| from the
unwrapped positions) and ``speed`` (|v|), both through a matplotlib colormap.

Rasterisation works in pixel units. Each disk visits only the pixels of its own bounding
box (per row, just the span it can touch): cost ~ N x pi (R_px + 1)^2, independent of the
image area. Pixel indices are taken modulo the image size, so a disk that crosses an edge
of the periodic box appears on both sides (disks must be smaller than the box). Coverage
is ``clamp(R + 1/2 - dist, 0, 1)`` with ``dist`` the distance of the pixel centre from the
disk centre, in pixels: a 1-px linear ramp whose integral is pi (R^2 + 1/12), i.e. the
disk area up to a negligible bias (so the ink of an image measures the packing fraction).

Determinism: disks are composited with the "over" operator in one *serial* loop, in an
order that is a fixed function of the input (bands of pixel rows, ties in id order), so
the result does not depend on thread scheduling and re-rendering gives identical bytes.
The serial loop costs ~5 ms at N = 2500, 1000 px. The other kernels are per-pixel
parallel loops without races.

Image buffers are Taichi ndarrays cached per image size; there are five kernels with one
compiled variant each, shared by all image sizes and particle counts.
"""
# No `from __future__ import annotations`: Taichi reads kernel annotations at runtime.
import importlib
import logging
import os
import re
from collections import OrderedDict
from typing import Callable, Iterable, Sequence, Union

import numpy as np
import taichi as ti
from numpy.typing import ArrayLike

from taichi_gran import _taichi
from taichi_gran.errors import RenderError
from taichi_gran.outputs import atomic_output, check_output
from taichi_gran.runfile import RunFile

log = logging.getLogger(__name__)

#: A colour as :func:`to_rgb` takes it: '#RRGGBB', a matplotlib name, or (r, g, b).
ColorLike = Union[str, Sequence[float]]
#: A frame selection as :func:`parse_frames` takes it.
FrameSpec = Union[str, int, Iterable[int]]

__all__ = [
    "PAPER_PALETTE",
    "TRACER_COLOR",
    "RenderError",
    "MissingDependencyError",
    "render_frame",
    "render_run",
    "parse_frames",
    "scalar_colors",
    "to_rgb",
]

#: Paper colours (Okabe-Ito): index 0 = driven ("active", black), 1 = passive (orange).
PAPER_PALETTE: tuple[str, ...] = ("#000000", "#E69F00")
#: Default colour of tracer paths (Okabe-Ito blue: distinct from black and orange).
TRACER_COLOR = "#0072B2"
# Extra colours if a run has more species than the palette names (Okabe-Ito order).
_EXTRA_COLORS = ("#56B4E9", "#009E73", "#F0E442", "#0072B2", "#D55E00", "#CC79A7", "#999999")

_COLOR_MODES = ("species", "displacement", "speed")
_IMAGE_FORMATS = ("png", "jpg", "jpeg")
_VIDEO_FORMATS = ("mp4", "gif")


class MissingDependencyError(RenderError, ImportError):
    """An optional package needed for the requested output (e.g. imageio-ffmpeg) is missing."""


# --------------------------------------------------------------------------------------
# Taichi kernels (pixel units; row 0 of the image is the top, so y pixel j -> row H-1-j)
# --------------------------------------------------------------------------------------
# Buffers are flat (row-major H x W x 3): measured ~1.5-2x faster than 3-D ndarray indexing.
@ti.kernel
def _k_clear(acc: ti.types.ndarray(dtype=ti.f32, ndim=1), r: ti.f32, g: ti.f32, b: ti.f32):
    for p in range(acc.shape[0] // 3):
        acc[3 * p] = r
        acc[3 * p + 1] = g
        acc[3 * p + 2] = b


@ti.kernel
def _k_disks(
    acc: ti.types.ndarray(dtype=ti.f32, ndim=1),
    H: ti.i32,
    W: ti.i32,
    centre: ti.types.ndarray(dtype=ti.f32, ndim=2),
    rad: ti.types.ndarray(dtype=ti.f32, ndim=1),
    rgb: ti.types.ndarray(dtype=ti.f32, ndim=2),
):
    # Serial in id order: "over" compositing of overlapping edges is then independent of
    # thread scheduling (bit-identical re-renders).
    ti.loop_config(serialize=True)
    for k in range(rad.shape[0]):
        cx = centre[k, 0]
        cy = centre[k, 1]
        r = rad[k]
        cr = rgb[k, 0]
        cg = rgb[k, 1]
        cb = rgb[k, 2]
        ro = r + ti.f32(0.5)  # coverage > 0 inside radius r + 1/2
        j0 = ti.cast(ti.floor(cy - ro - ti.f32(0.5)), ti.i32)
        j1 = ti.cast(ti.ceil(cy + ro - ti.f32(0.5)), ti.i32) + 1
        for j in range(j0, j1):
            dy = ti.cast(j, ti.f32) + ti.f32(0.5) - cy
            h2 = ro * ro - dy * dy
            if h2 > 0.0:
                # Only the pixels of this row that the disk can touch.
                xr = ti.sqrt(h2)
                i0 = ti.cast(ti.floor(cx - xr - ti.f32(0.5)), ti.i32)
                i1 = ti.cast(ti.ceil(cx + xr - ti.f32(0.5)), ti.i32) + 1
                rowbase = (H - 1 - ((j % H + H) % H)) * W  # periodic in y; y axis up
                col = (i0 % W + W) % W  # periodic in x (one modulo per row, then wrap)
                for i in range(i0, i1):
                    dx = ti.cast(i, ti.f32) + ti.f32(0.5) - cx
                    a = ti.min(ti.max(ro - ti.sqrt(dx * dx + dy * dy), ti.f32(0.0)), ti.f32(1.0))
                    if a > 0.0:
                        base = 3 * (rowbase + col)
                        o0 = acc[base]
                        o1 = acc[base + 1]
                        o2 = acc[base + 2]
                        acc[base] = o0 + (cr - o0) * a
                        acc[base + 1] = o1 + (cg - o1) * a
                        acc[base + 2] = o2 + (cb - o2) * a
                    col += 1
                    if col == W:
                        col = 0


@ti.kernel
def _k_lines(
    lcov: ti.types.ndarray(dtype=ti.f32, ndim=1),
    lrgb: ti.types.ndarray(dtype=ti.f32, ndim=1),
    H: ti.i32,
    W: ti.i32,
    seg: ti.types.ndarray(dtype=ti.f32, ndim=2),
    segrgb: ti.types.ndarray(dtype=ti.f32, ndim=2),
    hw: ti.f32,
):
    # Max coverage per pixel (not "over"): joints of a polyline are not drawn twice darker.
    # Serial, and ties keep the earlier segment, so the result is deterministic.
    ti.loop_config(serialize=True)
    for k in range(seg.shape[0]):
        ax = seg[k, 0]
        ay = seg[k, 1]
        bx = seg[k, 2]
        by = seg[k, 3]
        ex = bx - ax
        ey = by - ay
        l2 = ex * ex + ey * ey
        i0 = ti.cast(ti.floor(ti.min(ax, bx) - hw - ti.f32(1.0)), ti.i32)
        i1 = ti.cast(ti.ceil(ti.max(ax, bx) + hw + ti.f32(1.0)), ti.i32)
        j0 = ti.cast(ti.floor(ti.min(ay, by) - hw - ti.f32(1.0)), ti.i32)
        j1 = ti.cast(ti.ceil(ti.max(ay, by) + hw + ti.f32(1.0)), ti.i32)
        for j in range(j0, j1):
            py = ti.cast(j, ti.f32) + ti.f32(0.5)
            row = H - 1 - ((j % H + H) % H)
            for i in range(i0, i1):
                px = ti.cast(i, ti.f32) + ti.f32(0.5)
                t = ti.f32(0.0)
                if l2 > 0.0:
                    t = ti.min(ti.max(((px - ax) * ex + (py - ay) * ey) / l2, ti.f32(0.0)), ti.f32(1.0))
                qx = px - ax - t * ex
                qy = py - ay - t * ey
                a = ti.min(ti.max(hw + ti.f32(0.5) - ti.sqrt(qx * qx + qy * qy), ti.f32(0.0)), ti.f32(1.0))
                p = row * W + (i % W + W) % W
                if a > lcov[p]:
                    lcov[p] = a
                    for c in ti.static(range(3)):
                        lrgb[3 * p + c] = segrgb[k, c]


@ti.kernel
def _k_composite_lines(
    acc: ti.types.ndarray(dtype=ti.f32, ndim=1),
    lcov: ti.types.ndarray(dtype=ti.f32, ndim=1),
    lrgb: ti.types.ndarray(dtype=ti.f32, ndim=1),
):
    for p in range(lcov.shape[0]):
        a = lcov[p]
        if a > 0.0:
            for c in ti.static(range(3)):
                old = acc[3 * p + c]
                acc[3 * p + c] = old + (lrgb[3 * p + c] - old) * a
            lcov[p] = ti.f32(0.0)  # leave the buffer clean for the next frame


@ti.kernel
def _k_to_u8(
    acc: ti.types.ndarray(dtype=ti.f32, ndim=1),
    out: ti.types.ndarray(dtype=ti.u8, ndim=1),
    r: ti.f32,
    g: ti.f32,
    b: ti.f32,
):
    # Also resets the buffer to the background, saving a separate clearing pass per frame.
    for p in range(acc.shape[0] // 3):
        for c in ti.static(range(3)):
            v = acc[3 * p + c] * ti.f32(255.0) + ti.f32(0.5)
            out[3 * p + c] = ti.cast(ti.min(ti.max(v, ti.f32(0.0)), ti.f32(255.0)), ti.u8)
        acc[3 * p] = r
        acc[3 * p + 1] = g
        acc[3 * p + 2] = b


# Image buffers per (H, W), valid for one Taichi initialisation; two sizes kept at most
# (a 2000 px frame holds ~110 MB of float buffers).
_buffers: OrderedDict = OrderedDict()
_MAX_CACHED_SIZES = 2


def _get_buffers(h: int, w: int) -> dict:
    key = (h, w, _taichi.current())
    bufs = _buffers.get(key)
    if bufs is None:
        for old in [k for k in _buffers if k[2] != key[2]]:
            del _buffers[old]  # stale after a Taichi reset
        while len(_buffers) >= _MAX_CACHED_SIZES:
            _buffers.popitem(last=False)
        lcov = ti.ndarray(ti.f32, shape=(h * w,))
        lcov.fill(0.0)
        bufs = {
            "acc": ti.ndarray(ti.f32, shape=(h * w * 3,)),
            "lcov": lcov,
            "lrgb": ti.ndarray(ti.f32, shape=(h * w * 3,)),
        }
        _buffers[key] = bufs
    else:
        _buffers.move_to_end(key)
    return bufs


# --------------------------------------------------------------------------------------
# Colours
# --------------------------------------------------------------------------------------
def to_rgb(color: ColorLike) -> tuple[float, float, float]:
    """Convert a colour to an RGB triple of floats in [0, 1].

    Args:
        color: '#RRGGBB' / 'RRGGBB' hex string, a matplotlib colour name, or a sequence of
            three numbers (floats in [0, 1], or ints 0..255 if any exceeds 1).

    Returns:
        (r, g, b) floats in [0, 1].

    Raises:
        RenderError: the colour cannot be interpreted.
    """
    if isinstance(color, str):
        s = color.strip()
        m = re.fullmatch(r"#?([0-9a-fA-F]{6})", s)
        if m:
            h = m.group(1)
            return tuple(int(h[i : i + 2], 16) / 255.0 for i in (0, 2, 4))
        try:
            import matplotlib.colors as mcolors

            return tuple(float(v) for v in mcolors.to_rgb(s))
        except (ImportError, ValueError):
            raise RenderError(f"unknown colour {color!r}: use '#RRGGBB', a colour name or (r, g, b)") from None
    try:
        v = np.asarray(color, dtype=float).reshape(-1)
    except (TypeError, ValueError):
        raise RenderError(f"unknown colour {color!r}: use '#RRGGBB', a colour name or (r, g, b)") from None
    if v.size != 3 or not np.all(np.isfinite(v)) or np.any(v < 0):
        raise RenderError(f"bad colour {color!r}: need three non-negative numbers")
    if np.any(v > 1.0):
        v = v / 255.0
    return tuple(float(x) for x in np.clip(v, 0.0, 1.0))


def scalar_colors(values: ArrayLike, vmin: float = 0.0, vmax: float | None = None,
                  cmap: str = "viridis") -> np.ndarray:
    """Map scalars (e.g. |dr| or |v|) to RGB through a matplotlib colormap.

    Args:
        values: (N,) values.
        vmin: value mapped to the colormap's low end.
        vmax: value mapped to the high end; None uses the values' 99th percentile (robust to
            a few rattlers), or vmin + 1 if that is not above vmin.
        cmap: matplotlib colormap name.

    Returns:
        (N, 3) float array in [0, 1].
    """
    import matplotlib

    values = np.asarray(values, dtype=float).reshape(-1)
    if vmax is None:
        vmax = float(np.percentile(values, 99)) if values.size else vmin + 1.0
    if not vmax > vmin:
        vmax = vmin + 1.0 if vmax == vmin or not np.isfinite(vmax) else vmax
    try:
        cm = matplotlib.colormaps[cmap]
    except KeyError:
        raise RenderError(f"unknown colormap {cmap!r} (any matplotlib colormap name)") from None
    t = np.clip((values - vmin) / (vmax - vmin), 0.0, 1.0)
    return np.asarray(cm(t))[:, :3].astype(float)


def _particle_rgb(color_index_or_rgb: ArrayLike, n: int, palette: Sequence[ColorLike]) -> np.ndarray:
    c = np.asarray(color_index_or_rgb)
    if c.ndim == 1 or c.ndim == 0:
        c = np.broadcast_to(c, (n,))
        if not np.issubdtype(c.dtype, np.integer):
            raise RenderError("colour indices must be integers; pass (N, 3) RGB values for direct colours")
        pal = np.array([to_rgb(p) for p in palette], dtype=float).reshape(-1, 3)
        if c.size and (c.min() < 0 or c.max() >= len(pal)):
            raise RenderError(
                f"colour index {int(c.max()) if c.max() >= len(pal) else int(c.min())} outside the "
                f"palette (0..{len(pal) - 1})"
            )
        return pal[c]
    if c.shape != (n, 3):
        raise RenderError(f"colours must have shape ({n},) (palette indices) or ({n}, 3) (RGB), got {c.shape}")
    if np.issubdtype(c.dtype, np.integer):
        return c.astype(float) / 255.0  # uint8-style RGB
    return np.clip(c.astype(float), 0.0, 1.0)


# --------------------------------------------------------------------------------------
# One frame
# --------------------------------------------------------------------------------------
def _image_shape(box: ArrayLike, size: int) -> tuple[int, int, float, float]:
    lx, ly = (float(v) for v in np.asarray(box, dtype=float).reshape(-1)[:2])
    if not (lx > 0 and ly > 0 and np.isfinite(lx) and np.isfinite(ly)):
        raise RenderError(f"box must be two positive side lengths (Lx, Ly), got {box!r}")
    size = int(size)
    if size < 2:
        raise RenderError(f"size must be at least 2 pixels, got {size}")
    if lx >= ly:
        w, h = size, max(1, int(round(size * ly / lx)))
    else:
        h, w = size, max(1, int(round(size * lx / ly)))
    # Separate x/y scales so the image tiles the periodic box exactly (anisotropy < 1 px).
    return h, w, w / lx, h / ly


def render_frame(
    position: ArrayLike,
    radius: ArrayLike,
    color_index_or_rgb: ArrayLike,
    box: ArrayLike,
    size: int = 1000,
    palette: Sequence[ColorLike] = PAPER_PALETTE,
    background: ColorLike = (1.0, 1.0, 1.0),
    tracer_paths: Iterable[ArrayLike] | None = None,
    tracer_color: ColorLike | Sequence[ColorLike] = TRACER_COLOR,
    tracer_width: float = 1.5,
) -> np.ndarray:
    """Rasterise one configuration of disks in a periodic box.

    Args:
        position: (N, 2) positions; may be unwrapped (anywhere), they are wrapped into the box.
        radius: (N,) disk radii (or one radius for all), in the units of ``box``.
        color_index_or_rgb: (N,) integer indices into ``palette``, or (N, 3) RGB (floats in
            [0, 1], or integers 0..255).
        box: (Lx, Ly); the box spans [0, Lx) x [0, Ly) and is periodic in both directions.
        size: pixels along the longer box side; the other side follows the box aspect ratio.
        palette: colours for the indices (default: 0 = driven/black, 1 = passive/orange).
        background: background colour.
        tracer_paths: optional sequence of (M_k, 2) arrays, each one particle's unwrapped
            positions over time (oldest first), drawn as polylines on top of the disks. Each
            path is shifted by whole box lengths so that its last point lies in the box, and
            it wraps across the edges like the disks.
        tracer_color: one colour for all paths, or a sequence with one colour per path.
        tracer_width: line width in pixels.

    Returns:
        (H, W, 3) uint8 image, row 0 at the top (the y axis points up).

    Raises:
        RenderError: inconsistent shapes, bad colours or box.
    """
    _taichi.ensure_init()
    h, w, sx, sy = _image_shape(box, size)
    lx, ly = w / sx, h / sy
    pos = np.asarray(position, dtype=float)
    if pos.ndim != 2 or pos.shape[1] != 2:
        raise RenderError(f"position must have shape (N, 2), got {pos.shape}")
    n = pos.shape[0]
    rad = np.broadcast_to(np.asarray(radius, dtype=float), (n,))
    if n and not (np.all(np.isfinite(pos)) and np.all(np.isfinite(rad)) and np.all(rad >= 0)):
        raise RenderError("positions and radii must be finite, radii non-negative")
    rgb = _particle_rgb(color_index_or_rgb, n, palette)

    # Wrap in float64 before going to pixels (unwrapped positions may be far outside).
    x = np.mod(pos[:, 0], lx)
    y = np.mod(pos[:, 1], ly)
    s = np.sqrt(sx * sy)
    # Draw in bands of 32 pixel rows (stable sort: ties keep id order), so the serial loop
    # sweeps the image buffer in memory order (~1.6x faster at 2000 px than id order). The
    # order is a fixed function of the input, so overlapping edges still composite the same
    # way on every render.
    order = np.argsort(np.floor(y * sy / 32.0) * (w + 1.0) + np.floor(x * sx), kind="stable")
    centre = np.ascontiguousarray(np.stack([x[order] * sx, y[order] * sy], axis=1), dtype=np.float32)
    rad_px = np.ascontiguousarray(rad[order] * s, dtype=np.float32)
    rgb = rgb[order]

    bufs = _get_buffers(h, w)
    bg = to_rgb(background)
    if bufs.get("bg") != bg:
        _k_clear(bufs["acc"], *bg)
    bufs["bg"] = None  # dirty until _k_to_u8 has reset it (an exception may stop us midway)
    if n:
        _k_disks(bufs["acc"], h, w, centre, rad_px, np.ascontiguousarray(rgb, dtype=np.float32))

    if tracer_paths is not None:
        seg, segrgb = _tracer_segments(tracer_paths, tracer_color, lx, ly, sx, sy)
        if len(seg):
            if not bufs.get("lines_clean", True):
                bufs["lcov"].fill(0.0)
            bufs["lines_clean"] = False
            _k_lines(bufs["lcov"], bufs["lrgb"], h, w, seg, segrgb, float(tracer_width) / 2.0)
            _k_composite_lines(bufs["acc"], bufs["lcov"], bufs["lrgb"])
            bufs["lines_clean"] = True

    out = np.empty((h, w, 3), dtype=np.uint8)
    _k_to_u8(bufs["acc"], out.reshape(-1), *bg)
    bufs["bg"] = bg
    return out


def _tracer_segments(paths, colors, lx, ly, sx, sy):
    paths = [np.asarray(p, dtype=float).reshape(-1, 2) for p in paths]
    if isinstance(colors, str) or np.ndim(colors) == 1 and len(colors) == 3 and not isinstance(colors[0], str):
        cols = [to_rgb(colors)] * len(paths)
    else:
        cols = [to_rgb(c) for c in colors]
        if len(cols) != len(paths):
            raise RenderError(f"tracer_color has {len(cols)} colours for {len(paths)} paths")
    segs, segcols = [], []
    for p, c in zip(paths, cols):
        if len(p) == 0:
            continue
        if not np.all(np.isfinite(p)):
            raise RenderError("tracer paths must be finite")
        # Shift by whole periods so the newest point (the particle now) is inside the box.
        shift = np.floor(p[-1] / (lx, ly)) * (lx, ly)
        q = (p - shift) * (sx, sy)
        if len(q) == 1:
            q = np.vstack([q, q])  # a single point: a dot
        segs.append(np.hstack([q[:-1], q[1:]]))
        segcols.append(np.broadcast_to(c, (len(q) - 1, 3)))
    if not segs:
        return np.zeros((0, 4), np.float32), np.zeros((0, 3), np.float32)
    return (
        np.ascontiguousarray(np.vstack(segs), dtype=np.float32),
        np.ascontiguousarray(np.vstack(segcols), dtype=np.float32),
    )


# --------------------------------------------------------------------------------------
# Runs
# --------------------------------------------------------------------------------------
_FRAME_SPEC_HELP = (
    "use 'all', an index ('5', '-1' = last), a comma list ('0,10,20') or a slice "
    "('start:stop:step', e.g. '0:100:10'); indices are frame numbers 0..F-1"
)


def _frame_count_text(name: str, n_frames: int) -> str:
    return f"{name} has {n_frames} frames" + (f" (0..{n_frames - 1})" if n_frames else "")


def _check_index(i: int, n_frames: int, name: str, what: str = "frame") -> int:
    if not -n_frames <= i < n_frames:
        raise RenderError(
            f"{what} {i} out of range: {_frame_count_text(name, n_frames)}; negative indices count from the end"
        )
    return i % n_frames


def parse_frames(spec: FrameSpec, n_frames: int, name: str = "run") -> list[int]:
    """Turn a frame selection into a list of frame indices.

    Args:
        spec: 'all'; one index ('5', '-1' = last; an int also works); a comma list
            ('0,10,20'; a sequence of ints also works); or a Python-style slice
            'start:stop:step' ('0:100:10', '::5', '-10:'). A slice's stop may exceed the
            number of frames (it is clipped, as in Python); every listed index and a slice's
            start must exist.
        n_frames: number of frames in the run.
        name: file name used in error messages.

    Returns:
        Frame indices (0..n_frames-1) in the given order, duplicates dropped.

    Raises:
        RenderError: malformed spec, an index out of range, or an empty selection.
    """
    if n_frames <= 0:
        raise RenderError(f"{name} has no frames to render")
    if isinstance(spec, (int, np.integer)) and not isinstance(spec, bool):
        return [_check_index(int(spec), n_frames, name)]
    if not isinstance(spec, str):
        try:
            items = list(spec)
        except TypeError:
            raise RenderError(f"bad frame spec {spec!r}: {_FRAME_SPEC_HELP}") from None
        if not items or not all(isinstance(v, (int, np.integer)) and not isinstance(v, bool) for v in items):
            raise RenderError(f"bad frame spec {spec!r}: {_FRAME_SPEC_HELP}")
        idx = [_check_index(int(v), n_frames, name) for v in items]
        return list(dict.fromkeys(idx))

    s = spec.strip().lower()
    if s in ("all", ":", "::"):
        return list(range(n_frames))
    int_re = r"[+-]?\d+"
    if re.fullmatch(int_re, s):
        return [_check_index(int(s), n_frames, name)]
    if re.fullmatch(rf"{int_re}(\s*,\s*{int_re})*\s*,?", s):
        idx = [_check_index(int(v), n_frames, name) for v in s.rstrip(",").split(",")]
        return list(dict.fromkeys(idx))
    m = re.fullmatch(rf"({int_re})?\s*:\s*({int_re})?(\s*:\s*({int_re})?)?", s)
    if m:
        start = int(m.group(1)) if m.group(1) else None
        stop = int(m.group(2)) if m.group(2) else None
        step = int(m.group(4)) if m.group(4) else None
        if step == 0:
            raise RenderError(f"bad frame spec {spec!r}: slice step cannot be 0")
        if start is not None:
            _check_index(start, n_frames, name, what=f"slice start {spec!r}: frame")
        idx = list(range(n_frames)[slice(start, stop, step)])
        if not idx:
            raise RenderError(f"frame spec {spec!r} selects no frames: {_frame_count_text(name, n_frames)}")
        return idx
    raise RenderError(f"bad frame spec {spec!r}: {_FRAME_SPEC_HELP}")


def _species_colors(run: RunFile, palette: Sequence[ColorLike] | None) -> tuple[np.ndarray, list]:
    species = run.species
    n_species = int(species.max()) + 1 if species.size else 0
    if palette is not None:
        pal = list(palette)
        if len(pal) < n_species:
            raise RenderError(f"palette has {len(pal)} colours but {run.name} has {n_species} species (one each)")
        return species, pal
    driven = run.parameter("driven", None)
    if driven is not None and len(np.atleast_1d(driven)) >= n_species:
        # Paper colours: every driven species black, every passive species orange.
        d = np.atleast_1d(np.asarray(driven)).astype(bool)
        return np.where(d[species], 0, 1), list(PAPER_PALETTE)
    pal = list(PAPER_PALETTE) + list(_EXTRA_COLORS)
    return species % len(pal), pal


def render_run(
    path: str | os.PathLike,
    frames: FrameSpec = "all",
    out_dir: str | os.PathLike = ".",
    size: int = 1000,
    color: str = "species",
    ref_frame: int = 0,
    fmt: str | None = "png",
    video: str | None = None,
    fps: float = 10,
    palette: Sequence[ColorLike] | None = None,
    cmap: str = "viridis",
    vmax: float | None = None,
    background: ColorLike = (1.0, 1.0, 1.0),
    tracers: Sequence[int] | None = None,
    tracer_color: ColorLike | Sequence[ColorLike] = TRACER_COLOR,
    progress: bool = False,
    overwrite: bool = True,
) -> list[str]:
    """Render frames of a run file to numbered images and optionally a video.

    Images are named ``frame_<step>.png`` where ``<step>`` is the frame's integration step
    (``/particles/all/position/step``; with the default stroboscopic output the driving
    cycle is ``step / steps_per_frame``), zero-padded to at least 6 digits and to the width
    of the run's largest step, so names sort in time order.

    Args:
        path: run file (HDF5, docs/file-layout.md).
        frames: frame selection, see :func:`parse_frames` ('all', '-1', '0,10,20', '0:100:10').
        out_dir: output folder (created if needed).
        size: pixels along the longer box side.
        color: 'species' (driven black, passive orange as in the paper), 'displacement'
            (|r - r(ref_frame)| from unwrapped positions) or 'speed' (|v|).
        ref_frame: reference frame index for 'displacement' (negative counts from the end).
        fmt: still-image format 'png' or 'jpg'; None writes no stills (video only).
        video: None, 'mp4' (needs the optional package imageio-ffmpeg) or 'gif'; written as
            ``<run stem>_<color>.<video>`` in out_dir, frames in the order selected.
        fps: video frame rate.
        palette: 'species' colours, one per species index; None: paper colours by the
            ``driven`` flag of each species.
        cmap: matplotlib colormap for 'displacement' and 'speed'.
        vmax: value at the top of the colormap (0 at the bottom); None: the largest
            per-frame 99th percentile over the selected frames, so all frames share a scale.
        background: background colour.
        tracers: particle ids whose paths are drawn from the first selected frame up to each
            frame (from the tracer samples at full time resolution, ``/particles/tracers`` or
            ``/observables/tracers`` in older files, when they hold all of them, else from the
            stored frames).
        tracer_color: one colour, or one per tracer.
        progress: log one line per written frame (logger ``taichi_gran.render``, level INFO).
        overwrite: replace images or a video of these names in ``out_dir`` (False: refuse before
            rendering any; ``taichi-gran render`` without ``--overwrite``). Each file is written to
            a temporary file beside it and renamed when complete.

    Returns:
        Paths written: the images in frame order, then the video if one was requested.

    Raises:
        RunFileError: not a run file, a damaged one, or one without the velocities ``color='speed'``
            needs (a RenderError too, see :mod:`taichi_gran.errors`).
        RenderError: bad frame spec or index, bad option.
        MissingDependencyError: ``video='mp4'`` without imageio-ffmpeg installed.
    """
    if color not in _COLOR_MODES:
        raise RenderError(f"unknown color {color!r}: use one of {', '.join(_COLOR_MODES)}")
    if fmt is not None:
        fmt = str(fmt).lower().lstrip(".")
        if fmt not in _IMAGE_FORMATS:
            raise RenderError(f"unknown image format {fmt!r}: use 'png', 'jpg' or None")
    if video is not None:
        video = str(video).lower().lstrip(".")
        if video not in _VIDEO_FORMATS:
            raise RenderError(f"unknown video format {video!r}: use 'mp4', 'gif' or None")
        if not fps > 0:
            raise RenderError(f"fps must be positive, got {fps!r}")
    if fmt is None and video is None:
        raise RenderError("nothing to write: fmt and video are both None")
    if video == "mp4":
        _require_ffmpeg()

    import imageio.v2 as iio2
    import imageio.v3 as iio

    run = RunFile(path)
    try:
        idx = parse_frames(frames, run.n_frames, run.name)
        if color == "displacement":
            ref = _check_index(int(ref_frame), run.n_frames, run.name, what="ref_frame")
            r_ref = np.asarray(run.positions[ref], dtype=float)
        if color == "speed":
            vel = run.values("velocity", "color='speed'")
        if color == "species":
            cidx, pal = _species_colors(run, palette)
        else:
            pal = PAPER_PALETTE

        def positions(f):
            return np.asarray(run.positions[f], dtype=float)

        def scalars(f, pos):
            # pos: frame f's positions, read once by the caller (only displacement uses them)
            if color == "displacement":
                return np.linalg.norm(pos - r_ref, axis=1)
            return np.linalg.norm(np.asarray(vel[f], dtype=float), axis=1)

        scale = vmax
        if color != "species" and scale is None:
            # One scale for the whole sequence, so colours compare between frames.
            scale = max(float(np.percentile(scalars(f, positions(f) if color == "displacement" else None), 99))
                        if run.n else 0.0 for f in idx)
            if not scale > 0:
                scale = 1.0

        tracer_src = _tracer_source(run, tracers, idx[0]) if tracers is not None else None

        width = max(6, len(str(int(run.step.max()))))

        def image_path(f):
            return os.path.join(out_dir, f"frame_{int(run.step[f]):0{width}d}.{fmt}")

        video_path = None
        if video is not None:
            stem = os.path.splitext(run.name)[0]
            video_path = os.path.join(out_dir, f"{stem}_{color}.{video}")
        # every name first, before anything is drawn: a refusal leaves the folder as it was
        names = ([image_path(f) for f in idx] if fmt is not None else []) + ([video_path] if video_path else [])
        for name in names:
            check_output(name, [path], overwrite=overwrite, option="--out", error=RenderError)
        os.makedirs(out_dir, exist_ok=True)
        written: list[str] = []
        writer = None
        video_tmp = None
        if video is not None:
            video_tmp = os.path.join(out_dir, f".{stem}_{color}.tmp-{os.getpid()}.{video}")
            if video == "mp4":
                writer = iio2.get_writer(
                    video_tmp, format="FFMPEG", mode="I", fps=fps, codec="libx264",
                    pixelformat="yuv420p", macro_block_size=1,
                )
            else:
                writer = iio.imopen(video_tmp, "w", plugin="pillow", extension=".gif")
        try:
            for f in idx:
                pos = positions(f)  # the one read of this frame's positions
                if color == "species":
                    colors = cidx
                else:
                    colors = scalar_colors(scalars(f, pos), 0.0, scale, cmap)
                paths = tracer_src(f, pos) if tracer_src is not None else None
                img = render_frame(
                    pos, run.radius, colors, run.box, size=size, palette=pal, background=background,
                    tracer_paths=paths, tracer_color=tracer_color,
                )
                if fmt is not None:
                    out = image_path(f)
                    with atomic_output(out) as tmp:
                        iio.imwrite(tmp, img)
                    written.append(out)
                    if progress:
                        log.info("wrote %s", out)
                if video == "mp4":
                    writer.append_data(_pad_even(img, background))
                elif video == "gif":
                    writer.write(img, duration=1000.0 / fps, loop=0)
        except BaseException:
            if writer is not None:
                writer.close()
                writer = None
            if video_tmp is not None and os.path.exists(video_tmp):
                os.unlink(video_tmp)
            raise
        if writer is not None:
            writer.close()
            os.replace(video_tmp, video_path)
        if video_path is not None:
            written.append(video_path)
        return written
    finally:
        run.close()


def _tracer_source(run: RunFile, tracers: Iterable[int],
                   first_frame: int) -> Callable[..., list[np.ndarray]] | None:
    """The tracer paths of a frame, ``source(f, pos)`` (``pos``: frame f's positions, if read already), or None."""
    ids = np.asarray(list(tracers), dtype=np.int64).reshape(-1)
    if ids.size == 0:
        return None
    bad = ids[(ids < 0) | (ids >= run.n)]
    if bad.size:
        raise RenderError(f"tracer id {int(bad[0])} out of range: {run.name} has {run.n} particles (0..{run.n - 1})")
    frame_steps = run.step
    # /particles/tracers, or /observables/tracers in older files: the recorded samples from the first frame's step on
    tr = run.tracers(first_step=int(frame_steps[first_frame]), velocity=False)
    if tr is not None:
        tid = np.asarray(tr["id"], dtype=np.int64)
        where = {int(t): k for k, t in enumerate(tid)}
        if all(int(i) in where for i in ids):
            cols = [where[int(i)] for i in ids]
            tsteps = np.asarray(tr["step"], dtype=np.int64)
            tpos = np.asarray(tr["position"], dtype=float)[:, cols, :]

            def from_observable(f, pos=None):
                m = tsteps <= frame_steps[f]
                # End each path exactly at the frame's own position (the drawn disk).
                now = (np.asarray(run.positions[f], dtype=float) if pos is None else pos)[ids]
                return [np.vstack([tpos[m, k], now[k]]) for k in range(len(ids))]

            return from_observable

    # Fall back to the stored frames (h5py wants increasing, unique indices).
    uniq, inv = np.unique(ids, return_inverse=True)
    fpos = np.asarray(run.positions[: run.n_frames, uniq, :], dtype=float)[:, inv, :]

    def from_frames(f, pos=None):
        lo, hi = (first_frame, f) if f >= first_frame else (f, first_frame)
        seg = fpos[lo : hi + 1]
        if f < first_frame:
            seg = seg[::-1]
        return [seg[:, k] for k in range(len(ids))]

    return from_frames


def _pad_even(img: np.ndarray, background: ColorLike) -> np.ndarray:
    # libx264 with yuv420p needs even width and height.
    h, w = img.shape[:2]
    if h % 2 == 0 and w % 2 == 0:
        return img
    out = np.empty((h + h % 2, w + w % 2, 3), dtype=np.uint8)
    out[...] = np.round(np.array(to_rgb(background)) * 255).astype(np.uint8)
    out[:h, :w] = img
    return out


def _require_ffmpeg() -> None:
    try:
        importlib.import_module("imageio_ffmpeg")
    except ImportError:
        raise MissingDependencyError(
            "video='mp4' needs the optional package imageio-ffmpeg "
            "(pip install imageio-ffmpeg, or pip install 'taichi_gran[video]'); "
            "use video='gif' or write PNGs only"
        ) from None
