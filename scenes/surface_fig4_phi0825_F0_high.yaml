# The paper's surface system, Fig. 4 (driving-amplitude series at φ = 0.825), high F0.
# Particles rest on a frictional plate (Table 1, particle–surface: k_t = 2/7 k_n, γ_t = 5, μ_s = 1) under the
# normal load m g with g = 1 (d/T²; the paper gives no value — only F0/(μ_s m_s g) matters for sliding).
# §3.2.2: plate friction on the small (driven) particles only; Stokes drag only on the large ones, with
# γ_v = 5 (Table 1 says γ_v plays the role of the plate's γ_t; the paper gives no value for this system);
# no inter-particle friction (μ = 0). F0 = 8 μ_s m_s g = 4.18879: the paper gives no F0 values, so the series spans
# 2, 4, 8 × the sliding threshold μ_s m_s g = 0.5236; a free small disk then oscillates with slip amplitude
# 0.03, 0.10, 0.27 d (rigid-plastic estimate, tests/test_plate.py), small against d as the paper describes. Expect diffusion at low F0 and caging (glass) at high F0.
name: surface_fig4_phi0825_F0_high
system: {n: 2500, phi: 0.825, seed: 1}
species:
  - {name: small, radius: 0.5, fraction: 0.5, driven: true, drag: 0.0, plate: true}
  - {name: large, radius: 0.7, fraction: 0.5, driven: false, drag: 5.0, plate: false}
contact: {kn: 1000.0, gamma_n: 0.5, gamma_t: 0.0, mu: 0.0}
plate: {kn: 1000.0, gamma_n: 100.0, gamma_t: 5.0, mu: 1.0, g: 1.0}
drive: {F0: 4.18879}
output: {cycles: 2000, tracers: [0, 1, 1250, 1251, 1252]}
