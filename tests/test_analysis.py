"""Known-answer tests of taichi_gran.analysis and taichi_gran.plots on synthetic run files.

The run files are written by the engine's own writer (the ``run_file_factory`` fixture of
conftest.py, on ``taichi_gran.runfile.RunWriter``) with prescribed unwrapped positions (id order,
one frame per period, frame 0 = step 0), so these tests know the answers and do not run the engine.
"""
import math

import h5py
import numpy as np
import pytest

from taichi_gran import plots
from taichi_gran.analysis import (
    Activity,
    AnalysisError,
    OrderParameter,
    OrderParameterScan,
    RelaxationTime,
    StroboscopicMSD,
    StructureFactor,
    analyze_file,
    compute_analysis,
    load_analysis,
    packing_fraction,
    read_run,
    resolve_window,
)

# --------------------------------------------------------------------------------------------
# synthetic run files
# --------------------------------------------------------------------------------------------

DT, PERIOD = 0.01, 1.0  # 100 steps per driving period (run_file_factory's defaults)


def random_walk(rng, nf, n, sigma, x0=None):
    steps = rng.normal(0.0, sigma, size=(nf - 1, n, 2))
    start = rng.uniform(0, 20, size=(1, n, 2)) if x0 is None else x0
    return np.concatenate([start, start + np.cumsum(steps, axis=0)], axis=0)


def make_tracers(rng, ids, cycles=12, samples=50, drift=0.01):
    """Loops x = x0 + a sin(2πt), y = y0 + b(1 − cos 2πt) plus a slow drift, with velocities.

    Sampled at whole steps (50 a period: every 2nd step), as the writer stores time = step·Δt."""
    t = np.arange(cycles * samples + 1) / samples * PERIOD
    k = len(ids)
    x0, y0 = rng.uniform(0, 20, k), rng.uniform(0, 20, k)
    w = 2 * np.pi / PERIOD
    x = x0 + 0.05 * np.sin(w * t)[:, None] + drift * t[:, None]
    y = y0 + 0.2 * (1 - np.cos(w * t))[:, None]
    vx = 0.05 * w * np.cos(w * t)[:, None] + drift + 0 * x0
    vy = 0.2 * w * np.sin(w * t)[:, None] + 0 * y0
    return {"id": np.asarray(ids, np.int64), "step": np.round(t / DT).astype(np.int64),
            "position": np.stack([x, y], axis=-1), "velocity": np.stack([vx, vy], axis=-1)}


def naive_windowed_msd(x, n_min, n_max):
    """Oracle: Δ_s²(m) = mean over origins n in [n_min, n_max − m] and particles of (x_{n+m} − x_n)²."""
    seg = x[n_min : n_max + 1]
    L = seg.shape[0]
    out = np.zeros(L)
    for m in range(1, L):
        out[m] = np.mean(np.sum((seg[m:] - seg[:-m]) ** 2, axis=-1))
    return out


# --------------------------------------------------------------------------------------------
# MSD
# --------------------------------------------------------------------------------------------


def test_random_walk_msd_linear(rng):
    """Δ_s²(m) = σ² m for a random walk with Gaussian steps of variance σ² per cycle."""
    n, nf, sigma = 400, 1001, 0.3
    x = random_walk(rng, nf, n, sigma)
    msd = StroboscopicMSD("x").compute(x)
    m = np.arange(1, 101)
    est = msd.msd[m]
    # Tolerance: the estimator averages (x_{n+m} − x_n)² over K = L − m overlapping origins and
    # N independent particles. For Gaussian increments Cov[X², Y²] = 2 Cov[X, Y]², and two
    # windows d cycles apart share max(0, m − |d|) steps, so exactly
    #   Var = 2 σ⁴ / (N K²) Σ_{|d|<m} (K − |d|) (m − |d|)².
    # We allow 5 standard deviations at every lag (≈ 6e-7 false-alarm rate per lag).
    L = nf
    var = np.empty(m.size)
    for j, mm in enumerate(m):
        K = L - mm
        d = np.arange(-(mm - 1), mm)
        var[j] = 2 * sigma**4 / (n * K**2) * np.sum((K - np.abs(d)) * (mm - np.abs(d)) ** 2)
    assert np.all(np.abs(est - sigma**2 * m) < 5 * np.sqrt(var))
    assert msd.msd[0] == 0.0
    np.testing.assert_array_equal(msd.n_origins[:3], [L, L - 1, L - 2])
    # Aging MSD at a fixed origin: (1/N) Σ_i of N independent σ² m χ²_1 -> relative std sqrt(2/N).
    for n0, mm in [(0, 1), (100, 10), (500, 50), (900, 100)]:
        val = float(msd.delta2(n0, mm))
        assert abs(val / (sigma**2 * mm) - 1) < 5 * math.sqrt(2 / n)
    # aging() and aging_matrix() agree with delta2() (same quantity, three code paths)
    D = msd.aging_matrix(lags=[1, 7])
    np.testing.assert_allclose(D[:-1, 0], msd.aging(1), rtol=1e-12)
    np.testing.assert_allclose(D[: nf - 7, 1], msd.delta2(np.arange(nf - 7), 7), rtol=1e-12)
    assert np.all(np.isnan(D[nf - 7 :, 1]))


def test_ballistic_msd_exact(rng):
    """x_i(n) = x_i(0) + v_i n gives Δ²(n, m) = <v²> m² at every origin, and Δ_s² likewise."""
    n, nf = 30, 60
    v = rng.normal(0, 0.7, size=(n, 2))
    x0 = rng.uniform(0, 20, size=(n, 2))
    x = x0[None] + v[None] * np.arange(nf)[:, None, None]
    for comp, v2 in (("x", np.mean(v[:, 0] ** 2)), ("y", np.mean(v[:, 1] ** 2)),
                     ("xy", np.mean(np.sum(v**2, axis=1)))):
        msd = StroboscopicMSD(comp).compute(x, n_min=10, n_max=50)
        m = msd.lags
        np.testing.assert_allclose(msd.msd, v2 * m**2, rtol=1e-10, atol=1e-12)
        D = msd.aging_matrix()  # full (F, F): entry [n, m] defined for n + m < F
        nn, mm = np.meshgrid(np.arange(nf), np.arange(nf), indexing="ij")
        ok = nn + mm < nf
        np.testing.assert_allclose(D[ok], (v2 * mm**2)[ok], rtol=1e-10, atol=1e-12)
        assert np.all(np.isnan(D[~ok]))


def test_fft_equals_naive_oracle(rng):
    """FFT Δ_s² equals the naive double sum to 1e-10 (relative to the MSD scale), for several
    windows, components and species; also the library's own 'direct' method."""
    n, nf = 40, 300
    x = random_walk(rng, nf, n, 0.5) + 1000.0  # large offsets: the FFT path must centre the data
    species = rng.integers(0, 2, n)
    for n_min, n_max in ((0, nf - 1), (37, 250), (200, 203), (5, 6)):
        for comp, cols in (("x", [0]), ("xy", [0, 1])):
            ref = naive_windowed_msd(x[..., cols], n_min, n_max)
            fft = StroboscopicMSD(comp, method="fft").compute(x, species=species, n_min=n_min, n_max=n_max)
            direct = StroboscopicMSD(comp, method="direct").compute(x, n_min=n_min, n_max=n_max)
            scale = max(1.0, ref.max())
            assert np.max(np.abs(fft.msd - ref)) <= 1e-10 * scale
            assert np.max(np.abs(direct.msd - ref)) <= 1e-10 * scale
            for s in (0, 1):
                ref_s = naive_windowed_msd(x[:, species == s][..., cols], n_min, n_max)
                assert np.max(np.abs(fft.species_msd[s] - ref_s)) <= 1e-10 * scale


def test_chunked_and_hdf5_input_match(rng, tmp_path, run_file_factory):
    """Reading in many small particle chunks, from an open h5py dataset, gives the same result."""
    x = random_walk(rng, 120, 50, 0.2)
    ref = StroboscopicMSD("x").compute(x, n_min=20)
    path = run_file_factory(tmp_path / "c.h5", x)
    with h5py.File(path, "r") as f:
        dset = f["/particles/all/position/value"]
        # load_bytes=1: slab reads straight from the file; default: one in-memory copy
        for kw in ({"chunk_bytes": 1, "load_bytes": 1}, {"chunk_bytes": 1}, {}):
            msd = StroboscopicMSD("x", **kw).compute(dset, n_min=20)
            np.testing.assert_allclose(msd.msd, ref.msd, rtol=1e-12, atol=1e-14)
            np.testing.assert_allclose(msd.aging(3), ref.aging(3), rtol=1e-12)
            np.testing.assert_allclose(msd.delta2([0, 5], [7, 9]), ref.delta2([0, 5], [7, 9]), rtol=1e-12)
    only = np.arange(50) < 10
    sub = StroboscopicMSD("x").compute(x, mask=only, n_min=20)
    np.testing.assert_allclose(sub.msd, naive_windowed_msd(x[:, :10, :1], 20, 119), rtol=1e-10, atol=1e-14)


def test_unwrapped_coordinates_across_boundary(rng, tmp_path, run_file_factory):
    """Wrapped positions + image counts * L reproduce the true trajectory; the MSD of the
    unwrapped data (what the engine stores) is the true MSD, the wrapped one is not."""
    box = np.array([10.0, 10.0])
    true = random_walk(rng, 200, 50, 2.0)  # steps of 2 in a box of 10: many crossings
    wrapped = np.mod(true, box)
    images = np.floor(true / box)
    assert np.abs(images).max() >= 2
    unwrapped = wrapped + images * box
    m_true = StroboscopicMSD("xy").compute(true).msd
    m_unw = StroboscopicMSD("xy").compute(unwrapped).msd
    m_wrp = StroboscopicMSD("xy").compute(wrapped).msd
    np.testing.assert_allclose(m_unw, m_true, rtol=1e-9, atol=1e-9)
    assert m_wrp[100] < 0.5 * m_true[100]  # the wrapped MSD saturates at ~L²/6 per component
    # end to end through a run file
    path = run_file_factory(tmp_path / "u.h5", unwrapped, box=box)
    analyze_file(path, transient=0)
    np.testing.assert_allclose(load_analysis(path)["msd"]["all"], StroboscopicMSD("x").compute(true).msd,
                               rtol=1e-9, atol=1e-9)
    # S(q) uses reciprocal vectors 2πk/L_y: the same for wrapped and unwrapped positions
    s1 = StructureFactor(10).compute(unwrapped[-1], box).S
    s2 = StructureFactor(10).compute(wrapped[-1], box).S
    np.testing.assert_allclose(s1, s2, rtol=1e-9, atol=1e-9)


# --------------------------------------------------------------------------------------------
# activity, relaxation time, order parameter
# --------------------------------------------------------------------------------------------


def test_activity_goes_to_zero_when_motion_stops(rng, tmp_path, run_file_factory):
    """A(0) = 1; after the particles stop (no inter-cycle steps from cycle 60 on) A(n) = 0."""
    n, nf = 100, 200
    amp = np.where(np.arange(nf - 1) < 60, 0.5 * np.exp(-np.arange(nf - 1) / 10.0), 0.0)
    steps = rng.normal(size=(nf - 1, n, 2)) * amp[:, None, None]
    x = np.concatenate([np.zeros((1, n, 2)), np.cumsum(steps, axis=0)]) + 5.0
    act = Activity().compute(x)
    assert act.defined
    assert act.activity[0] == 1.0
    assert np.all(act.activity[60:] == 0.0)
    # expected A(n) ≈ e^{−2n/10}: 0.018 at n = 20 (ratio of two χ²_100/100 is within 0.5..2)
    assert np.all(act.activity[20:60] < 0.1)
    np.testing.assert_allclose(act.delta2, StroboscopicMSD().compute(x).aging(1), rtol=1e-12)
    path = run_file_factory(tmp_path / "a.h5", x)
    assert analyze_file(path)["final_activity"] == 0.0
    # no motion at all: A is undefined (0/0) and flagged
    still = Activity().compute(np.ones((10, 5, 2)))
    assert not still.defined and np.all(np.isnan(still.activity))


def test_relaxation_time_exact_on_exponential():
    """Δ²(n, 1) = c e^{−n/τ0}: log-interpolation gives τ = τ0 ln(c/threshold) exactly."""
    c, tau0 = 3.0, 7.3
    n = np.arange(200)
    rt = RelaxationTime(0.1).compute(c * np.exp(-n / tau0))
    assert rt.crossed and rt.status == "crossed"
    assert rt.tau == pytest.approx(tau0 * math.log(c / 0.1), rel=1e-12)
    assert rt.bracket == (24.0, 25.0)
    rt2 = RelaxationTime(1e-3).compute(c * np.exp(-n[::3] / tau0), n[::3])  # uneven sampling
    assert rt2.tau == pytest.approx(tau0 * math.log(c / 1e-3), rel=1e-12)
    # never crossed: NaN with a flag and the lower bound
    rt3 = RelaxationTime(0.1).compute(np.full(50, 0.5))
    assert not rt3.crossed and rt3.status == "not_crossed" and math.isnan(rt3.tau) and rt3.lower_bound == 49
    rt4 = RelaxationTime(0.1).compute(np.full(50, 0.01))
    assert rt4.status == "never_above" and math.isnan(rt4.tau)
    with pytest.raises(ValueError):
        RelaxationTime(0.0)


def test_order_parameter_end_to_end(rng, tmp_path, run_file_factory):
    """Frames whose steps are ±sqrt(v(n)) for every particle have Δ²(n, 1) = v(n) exactly:
    τ from frames equals the analytic value and OP is the window mean of v(n)."""
    n, nf, c, tau0 = 20, 120, 2.0, 9.0
    v = c * np.exp(-np.arange(nf - 1) / tau0) + 1e-3
    signs = rng.choice([-1.0, 1.0], size=(nf - 1, n))
    x = np.zeros((nf, n, 2))
    x[1:, :, 0] = np.cumsum(signs * np.sqrt(v)[:, None], axis=0)
    op = OrderParameter(transient=60, window=40).compute(x)
    tau_exact = -tau0 * math.log((0.1 - 1e-3) / c)  # solve c e^{−τ/τ0} + 1e-3 = 0.1
    np.testing.assert_allclose(op.delta2, v, rtol=1e-10)
    # log-interpolation is exact only for a pure exponential; the 1e-3 offset bends log Δ²
    # by < 1e-3 relative over one cycle, so τ is within 1e-3 cycles.
    assert abs(op.tau - tau_exact) < 1e-3
    assert op.op == pytest.approx(v[60:100].mean(), rel=1e-10)
    assert op.window == (60, 100)
    # the same numbers through analyze_file
    path = run_file_factory(tmp_path / "op.h5", x)
    s = analyze_file(path, transient=60, window=40)
    assert s["op"] == pytest.approx(op.op, rel=1e-12)
    assert s["tau"] == pytest.approx(op.tau, rel=1e-12) and s["tau_status"] == "crossed"


def test_order_parameter_scan_reads_phi(rng, tmp_path, run_file_factory):
    """OP(φ), τ(φ) over runs, φ = Σ πR²/(L_x L_y) from each file, sorted by φ."""
    paths, phis = [], []
    for i, r in enumerate((0.6, 0.4, 0.5)):
        x = random_walk(rng, 40, 30, 0.1 * (i + 1))
        radius = np.full(30, r)
        paths.append(run_file_factory(tmp_path / f"s{i}.h5", x, radius=radius))
        phis.append(30 * math.pi * r**2 / 400.0)
    analyze_file(paths[0])  # one stored, two computed on the fly
    scan = OrderParameterScan().compute(paths)
    np.testing.assert_allclose(scan.phi, sorted(phis), rtol=1e-12)
    assert scan.paths == (paths[1], paths[2], paths[0])
    for p, op in zip(scan.paths, scan.op):
        ref = OrderParameter().compute(read_run(p).frames).op
        assert op == pytest.approx(ref, rel=1e-12)
    assert packing_fraction([0.5, 0.5], [2.0, 3.0]) == pytest.approx(2 * math.pi * 0.25 / 6)


# --------------------------------------------------------------------------------------------
# structure factor
# --------------------------------------------------------------------------------------------


def test_structure_factor_stripes_peak(rng):
    """Species 0 in stripes y mod λ ∈ [0, λ/4): S(0, q_y) of species 0 peaks at q_y = 2π/λ
    (≈ 0.81 N there, vs O(1) elsewhere and 0.41 N at the 2nd harmonic)."""
    box = np.array([30.0, 40.0])
    lam = 8.0
    n = 2000
    y_band = rng.integers(0, int(box[1] / lam), n) * lam + rng.uniform(0, lam / 4, n)
    pos0 = np.column_stack([rng.uniform(0, box[0], n), y_band])
    pos1 = np.column_stack([rng.uniform(0, box[0], n), rng.uniform(0, box[1], n)])
    pos = np.vstack([pos0, pos1])
    species = np.r_[np.zeros(n, int), np.ones(n, int)]
    sf = StructureFactor(k_max=20).compute(pos, box, mask=species == 0)
    assert sf.n_particles == n
    assert sf.peak_q == pytest.approx(2 * np.pi / lam)
    assert sf.S[4] > 0.7 * n  # k = L_y/λ = 5
    np.testing.assert_allclose(sf.q, 2 * np.pi * np.arange(1, 21) / box[1])


def test_structure_factor_uniform_is_one(rng):
    """Uniform random positions: E[S] = 1 at every k ≠ 0; S(k) ≈ Exp(1) distributed, nearly
    independent over k and frames, so the mean over K·F = 1000 values has std ≈ 1/√1000 =
    0.032; we allow 5σ."""
    box = np.array([25.0, 30.0])
    n, nf, k_max = 1000, 10, 100
    frames = rng.uniform(0, 1, size=(nf, n, 2)) * box
    sf = StructureFactor(k_max).compute(frames, box)
    assert sf.S.shape == (nf, k_max)
    assert abs(sf.S.mean() - 1.0) < 5 / math.sqrt(nf * k_max)


# --------------------------------------------------------------------------------------------
# run files: read_run, analyze_file, errors
# --------------------------------------------------------------------------------------------


def _attr_bytes(v):
    a = np.asarray(v)
    return repr(a.tolist()).encode() if a.dtype.kind == "O" else a.tobytes()  # object arrays: values, not pointers


def _snapshot(path):
    """Every dataset's bytes and every attribute outside /analysis."""
    snap = {}
    with h5py.File(path, "r") as f:
        snap["/"] = {k: _attr_bytes(v) for k, v in f.attrs.items()}

        def visit(name, obj):
            if name == "analysis" or name.startswith("analysis/"):
                return
            attrs = {k: _attr_bytes(v) for k, v in obj.attrs.items()}
            if isinstance(obj, h5py.Dataset):
                snap[name] = (obj.dtype.str, obj.shape, np.asarray(obj[()]).tobytes(), attrs)
            else:
                snap[name] = attrs

        f.visititems(visit)
    return snap


def test_analyze_file_writes_analysis_and_nothing_else(rng, tmp_path, run_file_factory):
    n = 40
    x = random_walk(rng, 80, n, 0.2)
    species = np.r_[np.zeros(n // 2, int), np.ones(n // 2, int)]
    path = run_file_factory(tmp_path / "r.h5", x, species=species, tracers=make_tracers(rng, [0, 30]))
    before = _snapshot(path)
    s = analyze_file(path, transient=20, k_max=12)
    assert _snapshot(path) == before
    for key in ("op", "tau", "tau_status", "final_activity", "sq_peak_q", "phi"):
        assert key in s
    res = load_analysis(path)
    assert set(res) >= {"attrs", "msd", "activity", "structure_factor"}
    ref = StroboscopicMSD("x").compute(x, species=species, n_min=20)
    np.testing.assert_allclose(res["msd"]["all"], ref.msd, rtol=1e-12)
    np.testing.assert_allclose(res["msd"]["species"]["big"], ref.species_msd[1], rtol=1e-12)
    assert s["op"] == pytest.approx(ref.msd[1], rel=1e-12)  # OP = Δ_s²(1)
    assert res["structure_factor"]["all"].shape[1] == 12
    assert res["attrs"]["phi"] == pytest.approx(n * math.pi * 0.25 / 400)
    # a second analysis replaces the group and still leaves the rest alone
    analyze_file(path, transient=10, k_max=5)
    assert _snapshot(path) == before
    res2 = load_analysis(path)
    assert res2["attrs"]["n_min"] == 10 and res2["structure_factor"]["q"].shape == (5,)
    run = read_run(path)
    assert run.frames.shape == (80, n, 2) and run.species_names == ["small", "big"]
    assert run.tracers is not None and list(run.tracers["id"]) == [0, 30]
    assert run.period == PERIOD and run.dt == DT and list(run.driven) == [1, 0]


def test_analyze_picks_integer_cycles(rng, tmp_path, run_file_factory):
    """With 4 frames per cycle the stroboscopic analysis uses every 4th frame (t = nT)."""
    x = random_walk(rng, 81, 20, 0.1)
    path = run_file_factory(tmp_path / "f4.h5", x, frames_per_cycle=4)
    analyze_file(path, transient=0)
    res = load_analysis(path)
    strobe = x[::4]
    np.testing.assert_allclose(res["activity"]["delta2"], StroboscopicMSD().compute(strobe).aging(1), rtol=1e-12)
    np.testing.assert_array_equal(res["activity"]["n"], np.arange(20))
    small = compute_analysis(path, transient=0, load_bytes=1, chunk_bytes=1)  # slab reads, frame subset
    np.testing.assert_allclose(small["msd"]["all"], res["msd"]["all"], rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(small["activity"]["delta2"], res["activity"]["delta2"], rtol=1e-12)


def test_error_paths(tmp_path, rng, run_file_factory):
    assert issubclass(AnalysisError, ValueError)
    missing = tmp_path / "nope.h5"
    with pytest.raises(AnalysisError, match="nope.h5"):
        read_run(missing)
    text = tmp_path / "text.h5"
    text.write_text("not hdf5")
    with pytest.raises(AnalysisError, match="text.h5"):
        read_run(text)
    other = tmp_path / "other.h5"
    with h5py.File(other, "w") as f:
        f.create_group("h5md")
    with pytest.raises(AnalysisError, match=r"other\.h5.*/particles/all/position"):
        read_run(other)
    empty = run_file_factory(tmp_path / "empty.h5", np.zeros((0, 3, 2)))
    with pytest.raises(AnalysisError, match="no frames"):
        read_run(empty)
    nodt = run_file_factory(tmp_path / "nodt.h5", np.zeros((3, 3, 2)))
    with h5py.File(nodt, "a") as f:  # by hand: the writer always stores dt (a damaged or foreign file)
        del f["parameters/taichi_gran"].attrs["dt"]
    with pytest.raises(AnalysisError, match="'dt'"):
        read_run(nodt)
    good = run_file_factory(tmp_path / "good.h5", random_walk(rng, 10, 4, 0.1))
    with pytest.raises(AnalysisError, match="no /analysis"):
        load_analysis(good)
    with pytest.raises(ValueError, match="component"):
        StroboscopicMSD("z")
    with pytest.raises(AnalysisError, match="compute"):
        StroboscopicMSD().msd
    with pytest.raises(AnalysisError, match="window"):
        resolve_window(10, transient=9)
    with pytest.raises(ValueError, match="fig2.*fig10"):
        plots.plot("fig99", [good], str(tmp_path / "x.png"))
    with pytest.raises(AnalysisError, match="output.tracers"):
        plots.plot("fig2", [good], str(tmp_path / "x.png"))
    with pytest.raises(AnalysisError, match="output.tracers"):
        plots.plot("fig4bc", [good], str(tmp_path / "x.png"))


# --------------------------------------------------------------------------------------------
# plots
# --------------------------------------------------------------------------------------------


@pytest.mark.slow
def test_every_plot_kind_writes_png(rng, tmp_path, run_file_factory):
    paths = []
    n = 60
    species = np.r_[np.zeros(n // 2, int), np.ones(n // 2, int)]
    for i, r in enumerate((0.45, 0.5, 0.55)):
        amp = 0.3 * np.exp(-np.arange(59) / (5.0 * (i + 1)))
        steps = rng.normal(size=(59, n, 2)) * amp[:, None, None]
        x = rng.uniform(0, 20, (1, n, 2)) + np.concatenate([np.zeros((1, n, 2)), np.cumsum(steps, 0)])
        p = run_file_factory(tmp_path / f"p{i}.h5", x, species=species, radius=np.full(n, r), f0=10.0 * (i + 1),
                             tracers=make_tracers(rng, [1, 40], drift=0.01 * i))
        paths.append(p)
    analyze_file(paths[0])  # mix of stored and on-the-fly analyses
    for kind in plots.KINDS:
        use = paths[:2] if kind == "fig4bc" else paths
        out = plots.plot(kind, use, str(tmp_path / "png" / f"{kind}.png"))
        with open(out, "rb") as fh:
            data = fh.read()
        assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 2000, kind
