# The paper's viscous system (Möbius & Heussinger, Table 1 and §3.1/§3.2.1) at φ = 0.82, μ = 1.
# N = 2500 (1250 small R = 0.5 driven along y, 1250 large R = 0.7), Hookean contacts k_n = 1000,
# k_t = 2/7 k_n, γ_n = 0.5 (LAMMPS convention: damping m_eff γ_n v_n), γ_t = 0, Stokes drag γ_v = 50 on all.
# F0 = 50: the free oscillation amplitude of a small disk is F0 / (ω sqrt(γ_v² + m_s² ω²)) = 3.18e-3 F0
# = 0.159 d (large: 0.156 d), inside the 0.1–0.2 d the paper's "small amplitudes" suggest.
# μ = 1: friction destroys loop reversibility; particles diffuse (Fig. 3).
name: viscous_phi082_mu1
system: {n: 2500, phi: 0.82, seed: 1}
species:
  - {name: small, radius: 0.5, fraction: 0.5, driven: true, drag: 50.0}
  - {name: large, radius: 0.7, fraction: 0.5, driven: false, drag: 50.0}
contact: {kn: 1000.0, gamma_n: 0.5, gamma_t: 0.0, mu: 1.0}
drive: {F0: 50.0}
integration: {dt: 0.001, skin: 0.3}
output: {cycles: 2000, tracers: [0, 1, 2, 1250, 1251]}
