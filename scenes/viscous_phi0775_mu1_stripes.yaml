# Fig. 6/7 of the paper: the viscous frictional system (μ = 1) at φ = 0.775, where the paper's driven (small)
# particles segregate into stripes perpendicular to the drive after a few thousand cycles.
# Same contact and drag parameters as viscous_phi082_mu1.yaml, but F0 = 200 (free amplitude
# F0/(ω sqrt(γ_v² + m_s² ω²)) = 0.64 d): the paper gives no F0, and with F0 = 50 (0.16 d) our system at
# φ = 0.775 falls into an absorbing state (activity A ≈ 2e-4 after 5000 cycles, no stripes; renders/README.md),
# while F0 = 200 stays active (A ≈ 0.04 after 400 cycles). 4000 cycles = 4e6 steps.
name: viscous_phi0775_mu1_stripes
system: {n: 2500, phi: 0.775, seed: 1}
species:
  - {name: small, radius: 0.5, fraction: 0.5, driven: true, drag: 50.0}
  - {name: large, radius: 0.7, fraction: 0.5, driven: false, drag: 50.0}
contact: {kn: 1000.0, gamma_n: 0.5, gamma_t: 0.0, mu: 1.0}
drive: {F0: 200.0}
output: {cycles: 4000}
