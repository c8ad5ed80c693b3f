"""taichi_gran.export: run files to GSD, LAMMPS data, LAMMPS dump and XYZ, read back."""
import shutil
import sys

import h5py
import numpy as np
import pytest
import yaml

from taichi_gran import Scene, Simulation
from taichi_gran.cli import main
from taichi_gran.analysis.loops import contact_pairs
from taichi_gran.export import ExportError, export_run, wrap
from taichi_gran.lammps_io import read_data

SMALL = {"name": "export_small", "system": {"n": 60, "phi": 0.80, "seed": 5},
         "contact": {"mu": 1.0}, "output": {"cycles": 3}}
# images added to the unwrapped positions of the "wandered" copy, so that exports need image flags
SHIFTS = np.array([-2, -1, 0, 1, 2, 3])


@pytest.fixture(scope="module")
def run_file(tmp_path_factory):
    """A 60-disk, 3-cycle run written by the real writer, and a copy whose disks wandered
    several box lengths (the same wrapped state, non-zero images)."""
    d = tmp_path_factory.mktemp("export")
    path = d / "small.h5"
    Simulation(Scene.from_dict(SMALL)).run(out=path)
    wandered = d / "wandered.h5"
    shutil.copy(path, wandered)
    with h5py.File(wandered, "r+") as h:
        box = h["particles/all/box/edges"][...]
        pos = h["particles/all/position/value"]
        n = pos.shape[1]
        images = np.stack([SHIFTS[np.arange(n) % 6], SHIFTS[(np.arange(n) // 6) % 6]], axis=1)
        pos[...] = pos[...] + images * box
    return path, wandered


def stored(path):
    """Frames and constants of a run file, straight from HDF5."""
    with h5py.File(path) as h:
        part = h["particles/all"]
        scene = yaml.safe_load(h["parameters/taichi_gran"].attrs["scene_yaml"])
        return {"position": part["position/value"][...], "velocity": part["velocity/value"][...],
                "omega": part["angular_velocity/value"][...], "step": part["position/step"][...],
                "time": part["position/time"][...], "box": part["box/edges"][...],
                "species": part["species"][...], "radius": part["radius"][...],
                "density": np.array([sp["density"] for sp in scene["species"]])[part["species"][...]],
                "names": [sp["name"] for sp in scene["species"]]}


def test_wrap_gives_box_coordinates_and_images(rng):
    box = np.array([7.5, 3.25])
    x = rng.uniform(-30, 30, (500, 2))
    x[0] = (0.0, 3.25)  # on the edges
    x[1] = (-7.5, -1e-17)  # just below an edge: round-off must not give L
    wrapped, image = wrap(x, box)
    assert image.dtype == np.int64
    assert np.all(wrapped >= 0) and np.all(wrapped < box)
    np.testing.assert_allclose(wrapped + image * box, x, rtol=0, atol=1e-13)
    assert list(image[0]) == [0, 1] and list(wrapped[0]) == [0.0, 0.0]


def test_gsd_round_trip(run_file, tmp_path):
    gsd_hoomd = pytest.importorskip("gsd.hoomd")
    src = run_file[1]
    ref = stored(src)
    out, count = export_run(src, "gsd", tmp_path / "t.gsd")
    assert count == len(ref["step"]) == 4
    with gsd_hoomd.open(out, "r") as traj:
        assert len(traj) == 4
        for f, frame in enumerate(traj):
            c, p = frame.configuration, frame.particles
            assert c.dimensions == 2 and c.step == ref["step"][f]
            np.testing.assert_allclose(c.box, [*ref["box"], 0, 0, 0, 0], rtol=1e-7)
            assert p.N == 60 and p.types == ref["names"]
            np.testing.assert_array_equal(p.typeid, ref["species"])
            np.testing.assert_allclose(p.diameter, 2 * ref["radius"], rtol=1e-7)
            assert np.all(p.position[:, 2] == 0) and np.all(p.image[:, 2] == 0)
            half = ref["box"] / 2
            assert np.all(np.abs(p.position[:, :2]) <= half)
            unwrapped = p.position[:, :2].astype(float) + half + p.image[:, :2] * ref["box"]
            np.testing.assert_allclose(unwrapped, ref["position"][f], rtol=0, atol=1e-5)
            assert np.any(p.image[:, :2] != 0)
            np.testing.assert_allclose(p.velocity[:, :2], ref["velocity"][f], rtol=1e-6, atol=1e-6)
            np.testing.assert_array_equal(frame.log["particles/taichi_gran/angular_velocity"], ref["omega"][f])
            mass = 4 * np.pi / 3 * ref["density"] * ref["radius"] ** 3
            np.testing.assert_allclose(p.mass, mass, rtol=1e-6)
            np.testing.assert_allclose(p.moment_inertia[:, 2], 0.4 * mass * ref["radius"] ** 2, rtol=1e-6)


def test_lammps_data_round_trip_through_our_reader(run_file, tmp_path):
    src = run_file[1]
    ref = stored(src)
    out, count = export_run(src, "lammps-data", tmp_path / "last.data")  # default: the last frame
    assert count == 1
    d = read_data(out)
    assert d.n == 60 and d.n_types == 2 and d.has_velocities
    np.testing.assert_array_equal(d.ids, np.arange(1, 61))
    np.testing.assert_array_equal(d.types, ref["species"] + 1)
    np.testing.assert_array_equal(d.radius, ref["radius"])
    np.testing.assert_array_equal(d.density, ref["density"])
    np.testing.assert_array_equal(d.box_length, ref["box"])
    np.testing.assert_allclose(d.x_unwrapped, ref["position"][-1], rtol=0, atol=1e-12)
    assert np.any(d.image != 0)
    np.testing.assert_array_equal(d.v, ref["velocity"][-1])
    np.testing.assert_array_equal(d.omega, ref["omega"][-1])
    export_run(src, "lammps-data", tmp_path / "first.data", frames="0")
    np.testing.assert_allclose(read_data(tmp_path / "first.data").x_unwrapped, ref["position"][0], rtol=0, atol=1e-12)


def read_dump(path):
    """Blocks of a LAMMPS text dump: (timestep, box bounds, {column: values})."""
    lines = open(path).read().splitlines()
    blocks, i = [], 0
    while i < len(lines):
        assert lines[i] == "ITEM: TIMESTEP"
        step = int(lines[i + 1])
        assert lines[i + 2] == "ITEM: NUMBER OF ATOMS"
        n = int(lines[i + 3])
        assert lines[i + 4] == "ITEM: BOX BOUNDS pp pp pp"
        bounds = np.array([[float(v) for v in lines[i + 5 + k].split()] for k in range(3)])
        header = lines[i + 8].split()
        assert header[:2] == ["ITEM:", "ATOMS"]
        rows = np.array([[float(v) for v in line.split()] for line in lines[i + 9: i + 9 + n]])
        blocks.append((step, bounds, dict(zip(header[2:], rows.T))))
        i += 9 + n
    return blocks


def test_lammps_dump_round_trip(run_file, tmp_path):
    src = run_file[1]
    ref = stored(src)
    out, count = export_run(src, "lammps-dump", tmp_path / "t.dump", frames="1:")
    assert count == 3
    blocks = read_dump(out)
    assert [b[0] for b in blocks] == list(ref["step"][1:])
    for f, (step, bounds, cols) in zip(range(1, 4), blocks):
        assert list(cols)[:8] == ["id", "type", "x", "y", "z", "vx", "vy", "vz"]
        assert {"radius", "ix", "iy", "iz", "mass", "omegaz"} <= set(cols)
        np.testing.assert_array_equal(bounds[:2, 1], ref["box"])
        np.testing.assert_array_equal(cols["id"], np.arange(1, 61))
        np.testing.assert_array_equal(cols["type"], ref["species"] + 1)
        x = np.column_stack([cols["x"], cols["y"]])
        image = np.column_stack([cols["ix"], cols["iy"]])
        assert np.all(x >= 0) and np.all(x < ref["box"])
        np.testing.assert_allclose(x + image * ref["box"], ref["position"][f], rtol=0, atol=1e-12)
        np.testing.assert_array_equal(np.column_stack([cols["vx"], cols["vy"]]), ref["velocity"][f])
        np.testing.assert_array_equal(cols["omegaz"], ref["omega"][f])
        np.testing.assert_array_equal(cols["radius"], ref["radius"])
        # m = (4π/3) ρ R³ (LAMMPS atom_style sphere), written with repr: the float64 value to round-off
        np.testing.assert_allclose(cols["mass"], 4 * np.pi / 3 * ref["density"] * ref["radius"] ** 3, rtol=1e-15)
        assert np.all(cols["z"] == 0) and np.all(cols["vz"] == 0) and np.all(cols["iz"] == 0)


def test_xyz_round_trip(run_file, tmp_path):
    src = run_file[0]
    ref = stored(src)
    out, count = export_run(src, "xyz", tmp_path / "t.xyz", frames="0,-1")
    assert count == 2
    lines = open(out).read().splitlines()
    assert len(lines) == 2 * (60 + 2)
    for block, f in ((lines[:62], 0), (lines[62:], 3)):
        assert int(block[0]) == 60
        assert f'Lattice="{float(ref["box"][0])!r} 0.0 0.0 0.0 {float(ref["box"][1])!r} 0.0' in block[1]
        assert "Properties=species:S:1:pos:R:3:radius:R:1" in block[1] and f"Step={ref['step'][f]}" in block[1]
        rows = [line.split() for line in block[2:]]
        assert [r[0] for r in rows] == [ref["names"][s] for s in ref["species"]]
        x = np.array([[float(r[1]), float(r[2])] for r in rows])
        wrapped, _ = wrap(ref["position"][f], ref["box"])
        np.testing.assert_array_equal(x, wrapped)
        np.testing.assert_array_equal([float(r[4]) for r in rows], ref["radius"])


def test_export_errors_are_clear(run_file, tmp_path):
    src = run_file[0]
    with pytest.raises(ExportError, match="selects 4 frames, but lammps-data holds one"):
        export_run(src, "lammps-data", tmp_path / "x.data", frames="all")
    with pytest.raises(ExportError, match="unknown format; allowed: gsd, lammps-data, lammps-dump, xyz"):
        export_run(src, "pdb", tmp_path / "x.pdb")
    with pytest.raises(ExportError, match="--frames '9'.*out of range"):
        export_run(src, "xyz", tmp_path / "x.xyz", frames="9")
    with pytest.raises(ExportError, match="no such file"):
        export_run(tmp_path / "missing.h5", "xyz", tmp_path / "x.xyz")


def test_cli_export(run_file, tmp_path, capsys):
    src = str(run_file[0])
    assert main(["export", src, "--format", "lammps-dump", "--frames", "-1", "--out", str(tmp_path / "a.dump")]) == 0
    assert "wrote 1 frame" in capsys.readouterr().err
    assert len(read_dump(tmp_path / "a.dump")) == 1
    assert main(["export", src, "--format", "lammps-data", "--out", str(tmp_path / "a.data")]) == 0
    assert read_data(tmp_path / "a.data").n == 60
    assert main(["export", src, "--format", "lammps-data", "--frames", "0:2", "--out", str(tmp_path / "b.data")]) == 2
    assert "holds one" in capsys.readouterr().err
    with pytest.raises(SystemExit) as e:
        main(["export", src, "--format", "pdb", "--out", str(tmp_path / "a.pdb")])
    assert e.value.code == 2
    assert "invalid choice: 'pdb'" in capsys.readouterr().err


def test_gsd_opens_in_freud(run_file, tmp_path):
    """freud builds a 2D box from the GSD frame and finds each disk's contacts in it."""
    freud = pytest.importorskip("freud")
    gsd_hoomd = pytest.importorskip("gsd.hoomd")
    out, _ = export_run(run_file[1], "gsd", tmp_path / "t.gsd", frames="-1")
    with gsd_hoomd.open(out, "r") as traj:
        frame = traj[0]
    box = freud.box.Box.from_box(frame.configuration.box, dimensions=frame.configuration.dimensions)
    assert box.is2D
    np.testing.assert_allclose(box.unwrap(frame.particles.position, frame.particles.image)[:, :2]
                               + [box.Lx / 2, box.Ly / 2], stored(run_file[1])["position"][-1], atol=1e-4)
    # the contacts |r_ij| < R_i + R_j, found by freud in the exported box, are ours (an independent pair search)
    radius = frame.particles.diameter.astype(float) / 2
    nlist = freud.locality.AABBQuery(box, frame.particles.position).query(
        frame.particles.position, {"r_max": 2 * radius.max(), "exclude_ii": True}).toNeighborList()
    i, j = nlist.query_point_indices, nlist.point_indices
    touch = (nlist.distances < radius[i] + radius[j]) & (i < j)
    ref = stored(run_file[1])
    ours = contact_pairs(ref["position"][-1], ref["radius"], ref["box"])
    assert len(ours) > 10 and set(zip(i[touch].tolist(), j[touch].tolist())) == ours


def test_gsd_opens_in_mdanalysis(run_file, tmp_path):
    mda = pytest.importorskip("MDAnalysis")
    out, _ = export_run(run_file[0], "gsd", tmp_path / "t.gsd")
    u = mda.Universe(str(out))
    assert u.atoms.n_atoms == 60 and len(u.trajectory) == 4


def lammps_or_skip():
    """A LAMMPS instance from the optional lammps module, or a skip that says why there is none: not
    installed, or installed but broken (its import raises something else than ImportError, e.g. a
    missing libmpi, or ``lammps.lammps()`` fails) -- a broken optional install is not a failure of ours."""
    try:
        import lammps
    except ImportError as e:
        pytest.skip(f"the optional lammps module is not installed ({e})")
    except Exception as e:
        pytest.skip(f"the lammps module is installed but broken: importing it raises {type(e).__name__}: {e}")
    try:
        return lammps.lammps(cmdargs=["-log", "none", "-screen", "none"])
    except (Exception, SystemExit) as e:
        pytest.skip(f"the lammps module is installed but broken: lammps.lammps() raises {type(e).__name__}: {e}")


@pytest.mark.lammps
def test_lammps_read_data_accepts_the_export(run_file, tmp_path):
    """LAMMPS itself reads the data file, type labels included (where the lammps module works)."""
    out, _ = export_run(run_file[1], "lammps-data", tmp_path / "t.data")
    lmp = lammps_or_skip()
    try:
        for cmd in ("dimension 2", "atom_style sphere", "boundary p p p", f"read_data {out}"):
            lmp.command(cmd)
        assert lmp.get_natoms() == 60
    finally:
        lmp.close()


@pytest.mark.parametrize("module_text, words", [
    ("raise RuntimeError('liblammps.so: undefined symbol')", "importing it raises RuntimeError"),
    ("def lammps(**kw):\n    raise OSError('libmpi.so.12: cannot open shared object file')",
     "lammps.lammps() raises OSError"),
])
def test_a_broken_lammps_install_skips_with_a_reason(tmp_path, monkeypatch, module_text, words):
    (tmp_path / "lammps.py").write_text(module_text + "\n")
    monkeypatch.delitem(sys.modules, "lammps", raising=False)
    monkeypatch.syspath_prepend(str(tmp_path))
    with pytest.raises(pytest.skip.Exception) as exc:
        lammps_or_skip()
    assert "installed but broken" in str(exc.value) and words in str(exc.value)


def test_lammps_exports_carry_type_labels_and_per_atom_masses(run_file, tmp_path):
    """The data file has LAMMPS's ``Atom Type Labels`` section (after the header: the section
    keyword, a blank line, one ``type label`` line per type) and no ``Masses`` section (atom_style
    sphere has per-atom masses: LAMMPS refuses per-type ones), its diameter and density columns give
    each disk's mass; the dump has each disk's mass in its ``mass`` column."""
    ref = stored(run_file[0])
    mass = 4 * np.pi / 3 * ref["radius"] ** 3 * ref["density"]
    out, _ = export_run(run_file[0], "lammps-data", tmp_path / "t.data")
    text = out.read_text()
    assert "zlo zhi\n\nAtom Type Labels\n\n1 small\n2 large\n\nAtoms # sphere\n" in text
    assert "Masses" not in text
    atoms = text.split("Atoms # sphere\n\n")[1].split("\n\n")[0].splitlines()
    cols = np.array([[float(v) for v in line.split()[:4]] for line in atoms])
    np.testing.assert_array_equal(cols[:, 1], ref["species"] + 1)
    np.testing.assert_allclose(np.pi / 6 * cols[:, 2] ** 3 * cols[:, 3], mass, rtol=1e-15)
    assert read_data(out).n == 60  # our reader takes the labels section too
    dump, _ = export_run(run_file[0], "lammps-dump", tmp_path / "t.dump")
    lines = dump.read_text().splitlines()
    columns = lines[8].split()[2:]
    rows = np.array([line.split() for line in lines[9:69]], dtype=float)
    np.testing.assert_allclose(rows[:, columns.index("mass")], mass, rtol=1e-15)


def test_mdanalysis_reads_the_exports_types_and_masses(run_file, tmp_path):
    """MDAnalysis: the GSD gives species names and per-disk masses, the dump per-disk masses (its types
    are the numbers 1..S), the data file the disks (MDAnalysis reads no type labels from a data file)."""
    try:
        import MDAnalysis as mda
    except ImportError:
        pytest.skip("MDAnalysis is not installed (pip install MDAnalysis to run this check)")
    ref = stored(run_file[0])
    mass = 4 * np.pi / 3 * ref["radius"] ** 3 * ref["density"]
    names = np.array(ref["names"])[ref["species"]]
    u = mda.Universe(str(export_run(run_file[0], "gsd", tmp_path / "t.gsd")[0]))
    assert list(u.atoms.types) == list(names)
    np.testing.assert_allclose(u.atoms.masses, mass, rtol=1e-6)  # (GSD stores float32)
    with pytest.warns(UserWarning):  # "Guessed all ..." of fields a dump has not
        u = mda.Universe(str(export_run(run_file[0], "lammps-dump", tmp_path / "t.dump")[0]), format="LAMMPSDUMP")
    np.testing.assert_allclose(u.atoms.masses, mass, rtol=1e-15)
    assert list(u.atoms.types) == [str(t) for t in ref["species"] + 1]
    data = export_run(run_file[0], "lammps-data", tmp_path / "t.data")[0]
    u = mda.Universe(str(data), atom_style="id type diameter density x y z")
    assert u.atoms.n_atoms == 60 and list(u.atoms.types) == [str(t) for t in ref["species"] + 1]


def test_mdanalysis_rdf_of_the_2d_gsd_needs_the_2d_normalisation(run_file, tmp_path):
    """docs/other-tools.md: with the GSD's L_z = 0, InterRDF counts the pairs but its g(r) is 0 in every
    bin; its counts normalised by the 2D shells are the g(r)."""
    try:
        import MDAnalysis as mda
        from MDAnalysis.analysis.rdf import InterRDF
    except ImportError:
        pytest.skip("MDAnalysis is not installed (pip install MDAnalysis to run this check)")
    u = mda.Universe(str(export_run(run_file[0], "gsd", tmp_path / "t.gsd")[0]))
    n, (lx, ly, lz) = u.atoms.n_atoms, u.dimensions[:3]
    assert lz == 0
    r = InterRDF(u.atoms, u.atoms, nbins=30, range=(0.5, 0.45 * min(lx, ly)), exclusion_block=(1, 1)).run()
    assert r.results.count.sum() > 0 and not np.any(r.results.rdf)
    e = r.results.edges
    g = r.results.count / len(u.trajectory) / (n * (n - 1) / (lx * ly) * np.pi * (e[1:] ** 2 - e[:-1] ** 2))
    assert 0.8 < g[-10:].mean() < 1.2  # -> 1 at large r, as a 2D g(r) does


def test_positions_only_runs_export_without_velocities(tmp_path, caplog):
    """A run with output.fields: [position] has no velocities to export: every format leaves them
    out (GSD without particles/velocity, the dump without vx/omegaz, the data file without its
    Velocities section) and a warning names what is missing."""
    import gsd.hoomd

    path = tmp_path / "slim.h5"
    Simulation(Scene.from_dict(dict(SMALL, output={"cycles": 1, "fields": ["position"]}))).run(out=path)
    with caplog.at_level("WARNING", logger="taichi_gran.export"):
        export_run(path, "gsd", tmp_path / "slim.gsd")
    assert "stores no velocity or angular_velocity frames (output.fields = [position])" in caplog.text
    with gsd.hoomd.open(tmp_path / "slim.gsd") as traj:
        assert len(traj) == 2 and not np.any(traj[-1].particles.velocity)  # GSD's default: zeros
        assert "particles/taichi_gran/angular_velocity" not in traj[-1].log
        np.testing.assert_allclose(traj[-1].particles.position[:, :2] + traj[-1].particles.image[:, :2]
                                   * stored_box(path) + stored_box(path) / 2,
                                   read_positions(path)[-1], rtol=0, atol=1e-4)
    export_run(path, "lammps-data", tmp_path / "slim.data")
    assert not read_data(tmp_path / "slim.data").has_velocities
    export_run(path, "lammps-dump", tmp_path / "slim.dump")
    assert "ITEM: ATOMS id type x y z radius ix iy iz mass\n" in (tmp_path / "slim.dump").read_text()


def stored_box(path):
    with h5py.File(path) as h:
        return h["particles/all/box/edges"][...]


def read_positions(path):
    with h5py.File(path) as h:
        return h["particles/all/position/value"][...]


def test_gsd_is_installed_by_the_plain_install_and_mp4_names_its_install_command(monkeypatch):
    """The README advertises export --format gsd after 'pip install -e .': gsd is a core dependency;
    MP4 stays an extra, and its error says how to install it."""
    import tomllib
    from pathlib import Path

    project = tomllib.loads((Path(__file__).parents[1] / "pyproject.toml").read_text())["project"]
    assert any(d.replace(" ", "").startswith("gsd") for d in project["dependencies"])
    assert not any(d.startswith("imageio-ffmpeg") for d in project["dependencies"])
    import importlib

    from taichi_gran import render

    real = importlib.import_module

    def no_ffmpeg(name, *a, **k):
        if name == "imageio_ffmpeg":
            raise ImportError(name)
        return real(name, *a, **k)

    monkeypatch.setattr(importlib, "import_module", no_ffmpeg)
    with pytest.raises(render.MissingDependencyError, match=r"pip install 'taichi_gran\[video\]'"):
        render._require_ffmpeg()
