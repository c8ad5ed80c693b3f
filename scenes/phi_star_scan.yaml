# The φ* scan (REPRODUCTION.md claim 6, `taichi-gran reproduce phi-star`): the surface system of Figs. 8-10
# (plate friction on both species, no drag, μ = 0; as surface_density_series.yaml) swept over F0 (in units of
# μ_s m_s g = 0.5236) and φ to find the drive at which the absorbing transition sits at the paper's φ* ≈ 0.80.
# Δt = 0.004: the Δt check of docs/dt-frontier.md found OP and A(n) unchanged within the seed spread between
# Δt = 0.001 and 0.004 at φ = 0.77. Positions only are stored.
name: phi_star_scan
system: {n: 2500, phi: 0.80, seed: 1}
species:
  - {name: small, radius: 0.5, fraction: 0.5, driven: true, drag: 0.0, plate: true}
  - {name: large, radius: 0.7, fraction: 0.5, driven: false, drag: 0.0, plate: true}
contact: {kn: 1000.0, gamma_n: 0.5, gamma_t: 0.0, mu: 0.0}
plate: {kn: 1000.0, gamma_n: 100.0, gamma_t: 5.0, mu: 1.0, g: 1.0}
drive: {F0: 1.047198}
integration: {dt: 0.004}
output: {cycles: 1000, fields: [position]}
