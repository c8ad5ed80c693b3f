# REPRODUCTION.md claim 3 (issue: the fluid's terminal diffusion): the low-F0 point of Fig. 4 (surface system,
# φ = 0.825, F0 = 2 μ_s m_s g = 1.0472; as surface_fig4_phi0825.yaml) continued to 10⁴ cycles, at Δt = 0.004 —
# `taichi-gran reproduce fig4-long` first checks at F0 = 2 and 8 μ_s m_s g (2500 cycles, 2 seeds) that Δ_s²(m) at
# Δt = 0.004 matches the Δt = 0.001 curves of renders/fig4/. Positions only (no tracers): 10⁴ cycles of tracers
# at every step would be 0.4 GB.
name: surface_fig4_long
system: {n: 2500, phi: 0.825, seed: 1}
species:
  - {name: small, radius: 0.5, fraction: 0.5, driven: true, drag: 0.0, plate: true}
  - {name: large, radius: 0.7, fraction: 0.5, driven: false, drag: 5.0, plate: false}
contact: {kn: 1000.0, gamma_n: 0.5, gamma_t: 0.0, mu: 0.0}
plate: {kn: 1000.0, gamma_n: 100.0, gamma_t: 5.0, mu: 1.0, g: 1.0}
drive: {F0: 1.047198}
integration: {dt: 0.004}
output: {cycles: 10000, fields: [position]}
