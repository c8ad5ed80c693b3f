# Figs. 6/7 of the paper: the viscous frictional system (μ = 1) at φ = 0.775, where the paper's driven (small)
# particles segregate into stripes perpendicular to the drive after a few thousand cycles.
# Same contact and drag parameters as viscous_phi082_mu1.yaml; the paper gives no F0. F0 = 100 (free amplitude
# F0/(ω sqrt(γ_v² + m_s² ω²)) = 0.32 d) is chosen by the measured scan scenes/scan_viscous_F0.yaml: at F0 = 50
# φ = 0.775 falls into an absorbing state (OP ≈ 1e-6 after 500 cycles), at F0 = 100 it stays active
# (A ≈ 0.01 at n = 500), as in the paper's Fig. 5. 10,000 cycles = 1e7 steps (also the φ = 0.775 curve of Fig. 5).
name: viscous_phi0775_mu1_stripes
system: {n: 2500, phi: 0.775, seed: 1}
species:
  - {name: small, radius: 0.5, fraction: 0.5, driven: true, drag: 50.0}
  - {name: large, radius: 0.7, fraction: 0.5, driven: false, drag: 50.0}
contact: {kn: 1000.0, gamma_n: 0.5, gamma_t: 0.0, mu: 1.0}
drive: {F0: 100.0}
output: {cycles: 10000}
