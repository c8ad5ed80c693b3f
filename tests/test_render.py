"""Tests of taichi_gran.render on synthetic run files (docs/file-layout.md), written by the engine's
writer with prescribed positions (the ``run_file_factory`` fixture of conftest.py)."""
import sys

import h5py
import imageio.v3 as iio
import numpy as np
import pytest

from taichi_gran.render import (
    MissingDependencyError,
    RenderError,
    parse_frames,
    render_frame,
    render_run,
    scalar_colors,
    to_rgb,
)


def jittered_lattice(rng, nx, ny, spacing, jitter):
    """Lattice sites with uniform jitter in [-jitter, jitter] per coordinate."""
    xs, ys = np.meshgrid(np.arange(nx), np.arange(ny), indexing="ij")
    pos = (np.stack([xs.ravel(), ys.ravel()], axis=1) + 0.5) * spacing
    return pos + rng.uniform(-jitter, jitter, pos.shape)


def test_ink_fraction_equals_packing_fraction(rng):
    # 16 x 12 lattice, spacing 2, radii 0.6 / 0.8, jitter 0.15: the closest centres are
    # 2 - 2*0.15 = 1.7 > 0.8 + 0.8 apart, so no disks overlap. A random shift by a fraction
    # of the box plus whole periods puts disks across every edge and far outside the box.
    lx, ly = 32.0, 24.0
    pos = jittered_lattice(rng, 16, 12, 2.0, 0.15)
    pos += rng.uniform(0, 1, 2) * (lx, ly) + rng.integers(-50, 50, pos.shape) * (lx, ly)
    radius = np.where(np.arange(len(pos)) % 2 == 0, 0.6, 0.8)
    phi = np.pi * np.sum(radius**2) / (lx * ly)

    img = render_frame(pos, radius, np.zeros(len(pos), int), (lx, ly), size=1000)
    assert img.shape == (750, 1000, 3)  # aspect follows the box, longer side = size
    h, w = img.shape[:2]
    ink = 1.0 - img.astype(float).mean(axis=2) / 255.0  # black on white: ink = coverage
    measured = ink.sum() / (h * w)
    measured_thresholded = np.count_nonzero(ink > 0.5) / (h * w)

    # Tolerance from the edge pixels. Interior pixels are exact (coverage 1 or 0); only the
    # ~1-px ramp along each rim can be wrong. Per boundary pixel, the linear ramp differs
    # from the exact covered area by at most ~0.05 px^2 (45-degree edge), sampling the ramp
    # on the pixel grid adds at most ~0.125 px^2 per rim pixel, the threshold count at most
    # 0.5 px^2 per rim pixel but with random sign, uint8 rounding 0.002. The signed errors
    # average out along a rim, so a bound of 0.25 px^2 per pixel of perimeter is generous:
    # tol = 0.25 * sum(2 pi R_px) / (W H) (~0.009 here). The measured error is ~1e-4, most
    # of it the ramp's curvature bias of pi/12 px^2 per disk (6.7e-5 here).
    px_per_unit = w / lx
    perimeter_px = np.sum(2 * np.pi * radius * px_per_unit)
    tol = 0.25 * perimeter_px / (h * w)
    assert tol < 0.01
    assert abs(measured - phi) < tol, (measured, phi, tol)
    assert abs(measured_thresholded - phi) < tol, (measured_thresholded, phi, tol)


def test_disk_across_boundary_drawn_on_both_sides():
    lx, ly = 20.0, 10.0
    size = 400  # 20 px per unit; image 200 x 400
    black = np.zeros(1, int)

    # Centre 0.3 left of x = 0 (given far outside, unwrapped): 14 px on the right edge,
    # 6 px on the left edge, at mid height.
    for x in (-0.3, -0.3 + 7 * lx, -0.3 - 1000 * lx):
        img = render_frame([[x, 5.0]], 1.0, black, (lx, ly), size=size)
        assert img.shape == (200, 400, 3)
        row = 100
        assert img[row, 0].max() < 30 and img[row, 3].max() < 30, x  # left edge, dark
        assert img[row, 399].max() < 30 and img[row, 390].max() < 30, x  # right edge, dark
        assert img[row, 200].min() == 255 and img[row, 20].min() == 255, x  # between: white
        assert img[0, 0].min() == 255 and img[199, 399].min() == 255, x

    ref = render_frame([[lx - 0.3, 5.0]], 1.0, black, (lx, ly), size=size)
    far = render_frame([[lx - 0.3 - 1000 * lx, 5.0]], 1.0, black, (lx, ly), size=size)
    assert np.abs(ref.astype(int) - far.astype(int)).max() <= 1  # unwrapping is invisible

    # Across y = Ly (y axis up: near Ly is the top row 0; its wrapped part is at the bottom).
    img = render_frame([[10.0, ly - 0.2 + 3 * ly]], 1.0, black, (lx, ly), size=size)
    col = 200
    assert img[0, col].max() < 30 and img[199, col].max() < 30
    assert img[100, col].min() == 255
    # Only the y-wrapped part near the bottom: 0.8 units = 16 px high.
    assert img[199 - 12, col].max() < 30 and img[199 - 20, col].min() == 255

    # y up, also for a disk well inside: lower-left quadrant.
    img = render_frame([[5.0, 2.5]], 1.0, black, (lx, ly), size=size)
    assert img[150, 100].max() < 30 and img[50, 100].min() == 255
    # A tall box: the longer side (y) gets `size` pixels.
    assert render_frame([[1.0, 1.0]], 0.5, black, (5.0, 10.0), size=100).shape == (100, 50, 3)


def test_same_frame_twice_gives_identical_bytes(tmp_path, rng, run_file_factory):
    # Random positions overlap heavily: the composition order of overlapping edges matters.
    lx = ly = 12.0
    frames = rng.uniform(0, lx, (3, 150, 2)) + rng.integers(-3, 3, (3, 150, 2)) * lx
    radius = rng.uniform(0.3, 0.7, 150)
    run = run_file_factory(tmp_path / "run.h5", frames, radius=radius, box=(lx, ly), species=np.arange(150) % 2)
    a = render_run(run, frames="0,2", out_dir=tmp_path / "a", size=300)
    b = render_run(run, frames="0,2", out_dir=tmp_path / "b", size=300)
    assert [p.split("/")[-1] for p in a] == ["frame_000000.png", "frame_000200.png"]  # named by step
    for pa, pb in zip(a, b):
        with open(pa, "rb") as fa, open(pb, "rb") as fb:
            assert fa.read() == fb.read()
    # The PNG holds exactly what render_frame returns (species 0 driven: palette index 0).
    direct = render_frame(frames[2], radius, np.arange(150) % 2, (lx, ly), size=300)
    assert np.array_equal(iio.imread(a[1]), direct)
    assert np.array_equal(direct, render_frame(frames[2], radius, np.arange(150) % 2, (lx, ly), size=300))


def test_species_colours_follow_paper_palette(tmp_path, run_file_factory):
    lx = ly = 10.0
    pos = np.array([[[2.5, 5.0], [7.5, 5.0]]])
    run = run_file_factory(tmp_path / "run.h5", pos, radius=1.0, box=(lx, ly), species=[0, 1], driven=(1, 0))
    (png,) = render_run(run, frames="-1", out_dir=tmp_path, size=100)
    img = iio.imread(png)
    assert tuple(img[50, 25]) == (0, 0, 0)  # driven: black
    assert tuple(img[50, 75]) == tuple(round(255 * c) for c in to_rgb("#E69F00"))  # passive: orange
    assert tuple(img[5, 5]) == (255, 255, 255)


def test_parse_frames_forms():
    assert parse_frames("all", 5) == [0, 1, 2, 3, 4]
    assert parse_frames("-1", 40) == [39]
    assert parse_frames("0,10,20", 40) == [0, 10, 20]
    assert parse_frames("0:100:10", 40) == [0, 10, 20, 30]  # stop clipped, as in Python
    assert parse_frames("::-2", 5) == [4, 2, 0]
    assert parse_frames(3, 5) == [3]
    assert parse_frames([1, 1, 2], 5) == [1, 2]


def test_errors_are_clear(tmp_path, rng, monkeypatch, run_file_factory):
    frames = rng.uniform(0, 10, (40, 4, 2))
    run = run_file_factory(tmp_path / "run.h5", frames, radius=0.5, box=(10.0, 10.0))

    with pytest.raises(RenderError, match=r"frame 57 out of range: run\.h5 has 40 frames \(0\.\.39\)"):
        render_run(run, frames="57", out_dir=tmp_path)
    with pytest.raises(RenderError, match=r"frame -41 out of range: run\.h5 has 40 frames"):
        render_run(run, frames="0,-41", out_dir=tmp_path)
    with pytest.raises(RenderError, match=r"ref_frame 40 out of range"):
        render_run(run, frames="0", out_dir=tmp_path, color="displacement", ref_frame=40)
    for bad in ("1:2:3:4", "abc", "1.5", "", "0,,1", "0:10:0"):
        with pytest.raises(RenderError, match=r"frame spec") as e:
            render_run(run, frames=bad, out_dir=tmp_path)
        assert repr(bad) in str(e.value)
    with pytest.raises(RenderError, match=r"bad frame spec.*'all'.*'0:100:10'"):
        parse_frames("every", 40)
    with pytest.raises(RenderError, match=r"unknown color 'rainbow'.*species, displacement, speed"):
        render_run(run, out_dir=tmp_path, color="rainbow")
    assert isinstance(RenderError("x"), ValueError)

    text = tmp_path / "notes.h5"
    text.write_text("not hdf5")
    with pytest.raises(RenderError, match=r"notes\.h5 is not a taichi_gran run: not a readable HDF5 file"):
        render_run(text, out_dir=tmp_path)
    other = tmp_path / "other.h5"
    with h5py.File(other, "w") as f:
        f.create_dataset("data", data=np.zeros(3))
    with pytest.raises(RenderError, match=r"other\.h5 is not a taichi_gran run: missing /particles/all/box/edges"):
        render_run(other, out_dir=tmp_path)
    with pytest.raises(RenderError, match=r"missing\.h5: no such file"):
        render_run(tmp_path / "missing.h5", out_dir=tmp_path)

    # MP4 needs the optional imageio-ffmpeg: pretend it is not installed.
    monkeypatch.setitem(sys.modules, "imageio_ffmpeg", None)
    with pytest.raises(MissingDependencyError, match=r"imageio-ffmpeg"):
        render_run(run, frames="0", out_dir=tmp_path, video="mp4")
    assert not list(tmp_path.glob("*.png"))  # nothing written before the error


def test_displacement_and_speed_colour_moving_vs_resting(tmp_path, run_file_factory):
    # Particle 0 moves by 1.5 between frames (v = 1), particles 1..3 rest (v = 0).
    lx = ly = 10.0
    p0 = np.array([[2.0, 2.0], [7.0, 2.0], [2.0, 7.0], [7.0, 7.0]])
    p1 = p0.copy()
    p1[0] += (1.5, 0.0)
    v = np.zeros((2, 4, 2))
    v[:, 0] = (1.0, 0.0)
    run = run_file_factory(tmp_path / "run.h5", np.stack([p0, p1]), radius=0.8, box=(lx, ly), velocities=v)

    def pixel(img, xy):  # pixel at a world position (20 px per unit, y up)
        return img[int(200 - xy[1] * 20), int(xy[0] * 20)].astype(int)

    for color in ("displacement", "speed"):
        (png,) = render_run(run, frames="1", out_dir=tmp_path / color, size=200, color=color)
        img = iio.imread(png)
        moving, resting = pixel(img, p1[0]), [pixel(img, p) for p in p1[1:]]
        assert all(np.array_equal(r, resting[0]) for r in resting)  # all resting alike
        assert np.abs(moving - resting[0]).max() > 100, color  # clearly different
        lo, hi = (np.round(255 * c).astype(int) for c in scalar_colors([0.0, 1.0], 0.0, 1.0))
        assert np.abs(resting[0] - lo).max() <= 1 and np.abs(moving - hi).max() <= 1, color

    # Displacement relative to frame 1 itself: nobody moved, all particles alike.
    (png,) = render_run(run, frames="1", out_dir=tmp_path / "ref1", size=200, color="displacement", ref_frame=-1)
    img = iio.imread(png)
    assert np.array_equal(pixel(img, p1[0]), pixel(img, p1[1]))


def test_gif_and_tracer_paths(tmp_path, run_file_factory):
    lx = ly = 10.0
    n_frames = 5
    pos = np.zeros((n_frames, 2, 2))
    pos[:, 0] = np.stack([np.linspace(1.0, 9.0, n_frames) + lx, np.full(n_frames, 5.05)], axis=1)  # unwrapped
    pos[:, 1] = (5.0, 1.0)
    run = run_file_factory(tmp_path / "run.h5", pos, radius=0.3, box=(lx, ly))
    out = render_run(run, frames="all", out_dir=tmp_path, size=100, video="gif", fps=5, tracers=[0])
    assert len(out) == n_frames + 1 and out[-1].endswith("run_species.gif")
    gif = iio.imread(out[-1], index=None)
    assert gif.shape[:3] == (n_frames, 100, 100)
    last = iio.imread(out[-2])
    # The path from x = 1 to x = 9 at y = 5.05 (a pixel-row centre: row 49) passes x = 3 and
    # x = 6, where no disk is now.
    tracer = np.round(255 * np.array(to_rgb("#0072B2"))).astype(int)
    for x in (3.0, 6.0):
        assert np.abs(last[49, int(x * 10)].astype(int) - tracer).max() <= 1
    assert last[20, 30].min() == 255  # away from the path: background


def test_speed_colour_of_a_positions_only_run_names_the_missing_field(tmp_path):
    """A run with output.fields: [position] renders by species or displacement; color='speed'
    needs the velocities it did not store and says so."""
    from taichi_gran import Scene, Simulation

    run = tmp_path / "slim.h5"
    scene = {"name": "slim", "system": {"n": 60, "phi": 0.8, "seed": 2},
             "output": {"cycles": 1, "fields": ["position"]}}
    Simulation(Scene.from_dict(scene)).run(out=run)
    assert len(render_run(run, frames="-1", out_dir=tmp_path, size=60, color="displacement")) == 1
    with pytest.raises(RenderError, match=r"slim\.h5: stores no velocity frames \(it was run with output\.fields = "
                                          r"\[position\]\), needed for color='speed'"):
        render_run(run, frames="-1", out_dir=tmp_path, size=60, color="speed")
