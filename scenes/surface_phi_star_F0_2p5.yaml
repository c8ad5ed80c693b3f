# The surface system of Figs. 8-10 at the drive where our transition sits at the paper's φ* ≈ 0.80:
# F0 = 2.5 μ_s m_s g = 1.308997 (μ_s m_s g = 0.5236). Chosen by the scan `taichi-gran reproduce phi-star`
# (renders/phi-star/: φ* = 0.805 ± 0.005 here, 3 seeds absorbing at φ = 0.80 and 3 active at 0.81; φ* = 0.76 at
# the F0 = 4 μ_s m_s g of surface_density_series.yaml; φ* = 0.80 is crossed at F0 ≈ 2.75). Plate friction on both
# species, no drag, μ = 0, as surface_density_series.yaml; the paper's Δt = 0.001 (the scan ran at 0.004, which
# docs/dt-frontier.md validates for OP and A(n) of this system). A φ series is a sweep:
#   taichi-gran sweep surface_phi_star_F0_2p5 --set system.phi=0.78,0.79,0.80,0.81,0.82 --seeds 3
name: surface_phi_star_F0_2p5
system: {n: 2500, phi: 0.805, seed: 1}
species:
  - {name: small, radius: 0.5, fraction: 0.5, driven: true, drag: 0.0, plate: true}
  - {name: large, radius: 0.7, fraction: 0.5, driven: false, drag: 0.0, plate: true}
contact: {kn: 1000.0, gamma_n: 0.5, gamma_t: 0.0, mu: 0.0}
plate: {kn: 1000.0, gamma_n: 100.0, gamma_t: 5.0, mu: 1.0, g: 1.0}
drive: {F0: 1.308997}
output: {cycles: 1000}
