"""LAMMPS data-file I/O and the LAMMPS reference trajectories (no LAMMPS needed)."""
import importlib.util
import json
import math
import sys
from pathlib import Path

import numpy as np
import pytest

from taichi_gran.lammps_io import LammpsData, LammpsDataError, read_data, write_data

REF = Path(__file__).parent / "data" / "lammps"
# every test here reads LAMMPS files or compares with the LAMMPS reference trajectories
pytestmark = pytest.mark.lammps
CASES = ("mu1", "mu1_gt", "mu0")


def _oracle():
    spec = importlib.util.spec_from_file_location("numpy_oracle", REF / "numpy_oracle.py")
    mod = importlib.util.module_from_spec(spec)
    sys.modules.setdefault("numpy_oracle", mod)
    spec.loader.exec_module(mod)
    return mod


# ----------------------------------------------------------------------------- round trip

def _random_state(rng, n=37):
    L = np.array([7.3, 5.1])
    return dict(
        x=rng.uniform(0.0, 1.0, (n, 2)) * L + np.array([-1.0, 2.0]),
        radius=rng.choice([0.5, 0.7, 1 / 3], n),
        box_lo=np.array([-1.0, 2.0]), box_hi=np.array([-1.0, 2.0]) + L,
        types=rng.integers(1, 4, n), density=rng.uniform(0.5, 2.0, n),
        image=rng.integers(-3, 4, (n, 2)), v=rng.normal(0.0, 1.0, (n, 2)) * 1e-7,
        omega=rng.normal(0.0, 1.0, n) * 1e5, ids=rng.permutation(np.arange(1, n + 1) * 3),
    )


def test_round_trip_exact(tmp_path):
    rng = np.random.default_rng(2024)
    s = _random_state(rng)
    path = tmp_path / "rt.data"
    write_data(path, s["x"], s["radius"], s["box_lo"], s["box_hi"], types=s["types"],
               density=s["density"], image=s["image"], v=s["v"], omega=s["omega"], ids=s["ids"],
               n_types=3)
    d = read_data(path)
    order = np.argsort(s["ids"])
    assert d.n == 37 and d.n_types == 3 and d.has_velocities
    assert np.array_equal(d.ids, s["ids"][order])
    for key in ("types", "radius", "density", "x", "image", "v", "omega"):
        ref = np.broadcast_to(s[key], getattr(d, key).shape)[order]
        assert np.array_equal(getattr(d, key), ref), key
    assert np.array_equal(d.box_lo, s["box_lo"]) and np.array_equal(d.box_hi, s["box_hi"])
    # writing the LammpsData again gives the same file
    path2, path3 = tmp_path / "rt2.data", tmp_path / "rt3.data"
    write_data(path2, d)
    d2 = read_data(path2)
    for key in ("ids", "types", "radius", "density", "x", "image", "v", "omega"):
        assert np.array_equal(getattr(d2, key), getattr(d, key)), key
    write_data(path3, d2)
    assert path3.read_text() == path2.read_text()


def test_no_velocities_and_wrapping(tmp_path):
    path = tmp_path / "wrap.data"
    x = np.array([[0.5, 0.5], [10.5, -0.25], [-9.5, 3.0]])
    write_data(path, x, 0.5, (0.0, 0.0), (10.0, 4.0))
    d = read_data(path)
    assert not d.has_velocities and not d.v.any() and not d.omega.any()
    assert np.all(d.x >= d.box_lo) and np.all(d.x < d.box_hi)
    assert np.array_equal(d.image, [[0, 0], [1, -1], [-1, 0]])
    assert np.allclose(d.x_unwrapped, x, rtol=0, atol=1e-14)


def test_write_rejects_bad_input(tmp_path):
    with pytest.raises(ValueError):
        write_data(tmp_path / "a.data", np.zeros((2, 3)), 0.5, (0, 0), (1, 1))
    with pytest.raises(ValueError):
        write_data(tmp_path / "a.data", np.zeros((2, 2)), 0.5, (0, 0), (1, 1), ids=[1, 1])
    with pytest.raises(ValueError):
        write_data(tmp_path / "a.data", np.full((2, 2), np.nan), 0.5, (0, 0), (1, 1))


# ----------------------------------------------------------------------------- reference files

def test_initial_state():
    d = read_data(REF / "initial_n200.data")
    assert isinstance(d, LammpsData)
    assert d.n == 200 and d.n_types == 2 and d.has_velocities
    assert np.array_equal(d.ids, np.arange(1, 201))
    assert abs(d.packing_fraction - 0.80) <= 1e-12
    assert d.box_length[0] == d.box_length[1]
    small, large = d.types == 1, d.types == 2
    assert small.sum() == 100 and large.sum() == 100
    assert np.all(d.radius[small] == 0.5) and np.all(d.radius[large] == 0.7)
    assert np.all(d.mass[small] == 0.52359877559829882)
    assert np.all(d.mass[large] == 1.4367550402417317)
    assert np.all(d.image == 0)


def test_lammps_written_file_matches_dump():
    """final_mu1.data was written by LAMMPS write_data at the last dumped step of ref_mu1."""
    d = read_data(REF / "final_mu1.data")
    ref = np.load(REF / "ref_mu1.npz")
    assert d.n == 200 and d.has_velocities and "write_data" in d.title
    assert np.array_equal(d.x_unwrapped, ref["x_unwrapped"][-1])
    assert np.array_equal(d.v, ref["v"][-1])
    assert np.array_equal(d.omega, ref["omega"][-1])


@pytest.mark.parametrize("case", CASES)
def test_reference_files(case):
    ref = np.load(REF / f"ref_{case}.npz")
    meta = json.loads((REF / f"ref_{case}.json").read_text())
    S = meta["steps"] // meta["dump_every"] + 1
    assert np.array_equal(ref["step"], np.arange(S) * meta["dump_every"])
    assert ref["x_unwrapped"].shape == (S, 200, 2) and ref["f"].shape == (S, 200, 2)
    assert ref["v"].shape == (S, 200, 2) and ref["omega"].shape == (S, 200)
    for key in ("kn", "kt_value", "gamma_n", "gamma_t", "mu", "gamma_v", "f0", "omega_drive",
                "dt", "skin", "lammps_version"):
        assert key in meta, key
    assert meta["omega_drive"] == 2 * math.pi


@pytest.mark.parametrize("case", CASES)
def test_numpy_oracle_reproduces_lammps(case):
    """Independent NumPy oracle of force-law.md vs LAMMPS over the first 1000 steps."""
    no = _oracle()
    meta = json.loads((REF / f"ref_{case}.json").read_text())
    ref = np.load(REF / f"ref_{case}.npz")
    state = read_data(REF / "initial_n200.data")
    params = no.Params(kn=meta["kn"], gamma_n=meta["gamma_n"], gamma_t=meta["gamma_t"],
                       mu=meta["mu"], gamma_v=meta["gamma_v"], f0=meta["f0"], dt=meta["dt"],
                       skin=meta["skin"])
    out = no.run(state, params, steps=1000, every=meta["dump_every"])
    S = out["step"].size
    assert np.array_equal(out["step"], ref["step"][:S])
    assert np.abs(out["x_unwrapped"] - ref["x_unwrapped"][:S]).max() <= 1e-10
    for key in ("v", "omega", "f"):
        scale = np.abs(ref[key][:S]).max()
        assert np.abs(out[key] - ref[key][:S]).max() <= 1e-9 * scale, key
    if case == "mu0":
        assert out["n_capped"] == out["n_contacts"]   # mu = 0: every contact on the cap
    else:
        assert 0 < out["n_capped"] < out["n_contacts"]


# ----------------------------------------------------------------------------- malformed input

VALID = """\
test file
3 atoms
2 atom types

0.0 10.0 xlo xhi
0.0 10.0 ylo yhi
-0.5 0.5 zlo zhi

Atoms # sphere

1 1 1.0 1.0 1.0 1.0 0.0 0 0 0
2 2 1.4 1.0 3.0 1.0 0.0 0 0 0
3 1 1.0 1.0 5.0 5.0 0.0 1 -1 0

Velocities

1 0.1 0.2 0 0 0 0.3
2 0.1 0.2 0 0 0 0.3
3 0.1 0.2 0 0 0 0.3
"""


def _edit(lineno, new):
    """VALID with 1-based line ``lineno`` replaced by ``new`` (None deletes it)."""
    lines = VALID.splitlines()
    if new is None:
        del lines[lineno - 1]
    else:
        lines[lineno - 1] = new
    return "\n".join(lines) + "\n"


def _insert(lineno, new):
    lines = VALID.splitlines()
    lines.insert(lineno - 1, new)
    return "\n".join(lines) + "\n"


MALFORMED = {
    # name: (text, line named in the message, fragment of the message)
    "too_few_columns": (_edit(12, "2 2 1.4 1.0 3.0 1.0 0 0 0"), 12, "7 or 10 columns"),
    "non_numeric_x": (_edit(11, "1 1 1.0 1.0 abc 1.0 0.0 0 0 0"), 11, "number for x"),
    "non_integer_id": (_edit(11, "1.5 1 1.0 1.0 1.0 1.0 0.0 0 0 0"), 11, "integer for atom id"),
    "non_integer_image": (_edit(13, "3 1 1.0 1.0 5.0 5.0 0.0 1.0 -1 0"), 13, "image flag ix"),
    "duplicate_id": (_edit(13, "2 1 1.0 1.0 5.0 5.0 0.0 1 -1 0"), 13, "duplicate atom id 2"),
    "z_nonzero": (_edit(12, "2 2 1.4 1.0 3.0 1.0 0.1 0 0 0"), 12, "z = 0"),
    "iz_nonzero": (_edit(12, "2 2 1.4 1.0 3.0 1.0 0.0 0 0 1"), 12, "iz = 0"),
    "nan_value": (_edit(12, "2 2 nan 1.0 3.0 1.0 0.0 0 0 0"), 12, "finite number for diameter"),
    "zero_diameter": (_edit(12, "2 2 0 1.0 3.0 1.0 0.0 0 0 0"), 12, "diameter > 0"),
    "type_out_of_range": (_edit(12, "2 3 1.4 1.0 3.0 1.0 0.0 0 0 0"), 12, "atom type in 1..2"),
    "tilt": (_insert(8, "0.0 0.0 0.0 xy xz yz"), 8, "triclinic"),
    "atom_count": (_edit(2, "4 atoms"), 9, "declares 4 atoms"),
    "bad_count": (_edit(2, "three atoms"), 2, "integer for 'atoms'"),
    "unknown_header": (_insert(4, "7 widgets"), 4, "unrecognised header line"),
    "missing_xlo": (_edit(5, None), 8, "xlo xhi"),
    "inverted_box": (_edit(5, "1.0 0.0 xlo xhi"), 5, "xlo < xhi"),
    "atom_style_hint": (_edit(9, "Atoms # atomic"), 9, "Atoms # sphere"),
    "unknown_section": (_edit(15, "Forces"), 15, "section keyword"),
    "unsupported_section": (_edit(15, "Bonds"), 15, "not supported"),
    "missing_atoms_section": ("\n".join(VALID.splitlines()[:8] + VALID.splitlines()[14:]) + "\n",
                              None, "missing 'Atoms # sphere' section"),
    "vel_columns": (_edit(18, "2 0.1 0.2 0 0 0"), 18, "7 columns"),
    "vel_unknown_id": (_edit(19, "9 0.1 0.2 0 0 0 0.3"), 19, "not in 'Atoms'"),
    "vel_duplicate": (_edit(19, "2 0.1 0.2 0 0 0 0.3"), 19, "duplicate atom id 2"),
    "vel_vz": (_edit(17, "1 0.1 0.2 0.5 0 0 0.3"), 17, "vz = 0"),
    "vel_non_numeric": (_edit(17, "1 0.1 fast 0 0 0 0.3"), 17, "number for vy"),
    "empty": ("", None, "empty file"),
}


def test_valid_snippet_reads(tmp_path):
    path = tmp_path / "ok.data"
    path.write_text(VALID)
    d = read_data(path)
    assert d.n == 3 and np.array_equal(d.image[2], [1, -1]) and d.v[0, 1] == 0.2


@pytest.mark.parametrize("name", sorted(MALFORMED))
def test_malformed_raises(tmp_path, name):
    text, lineno, fragment = MALFORMED[name]
    path = tmp_path / f"{name}.data"
    path.write_text(text)
    with pytest.raises(LammpsDataError) as info:
        read_data(path)
    msg = str(info.value)
    assert isinstance(info.value, ValueError)
    assert msg.startswith(str(path)), msg
    assert fragment in msg, msg
    if name == "missing_atoms_section":
        assert "line" in msg and info.value.lineno is not None
    elif lineno is not None:
        assert info.value.lineno == lineno and f"line {lineno}:" in msg, msg
