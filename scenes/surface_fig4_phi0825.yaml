# The paper's surface system, Fig. 4 (driving-amplitude series at φ = 0.825).
# Particles rest on a frictional plate (Table 1, particle–surface: k_t = 2/7 k_n, γ_t = 5, μ_s = 1) under the
# normal load m g with g = 1 (d/T²; the paper gives no value — only F0/(μ_s m_s g) matters for sliding).
# §3.2.2: plate friction on the small (driven) particles only; Stokes drag only on the large ones, with
# γ_v = 5 (Table 1 says γ_v plays the role of the plate's γ_t; the paper gives no value for this system);
# no inter-particle friction (μ = 0). The paper gives no F0 values: the series spans 2, 4, 8 × the sliding
# threshold μ_s m_s g = 0.5236 (free slip amplitudes 0.03, 0.10, 0.27 d; tests/test_plate.py).
# This file is the F0 = 4 μ_s m_s g point; the series is a sweep:
#   taichi-gran sweep scenes/surface_fig4_phi0825.yaml --set drive.F0=1.047198,2.094395,4.18879 \
#       --out runs/reproduce/fig4      (or: taichi-gran reproduce fig4)
# Expect diffusion at low F0 and caging (glass) at high F0.
name: surface_fig4_phi0825
system: {n: 2500, phi: 0.825, seed: 1}
species:
  - {name: small, radius: 0.5, fraction: 0.5, driven: true, drag: 0.0, plate: true}
  - {name: large, radius: 0.7, fraction: 0.5, driven: false, drag: 5.0, plate: false}
contact: {kn: 1000.0, gamma_n: 0.5, gamma_t: 0.0, mu: 0.0}
plate: {kn: 1000.0, gamma_n: 100.0, gamma_t: 5.0, mu: 1.0, g: 1.0}
drive: {F0: 2.094395}
output: {cycles: 2500, tracers: [0, 1, 1250, 1251, 1252]}
