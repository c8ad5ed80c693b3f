# Fig. 4 (surface system, φ = 0.825; as surface_fig4_phi0825.yaml) with the passive (large) disks' Stokes drag
# γ_v = 20 instead of 5: the value that matches the paper's description of Fig. 4b-c best, chosen by the scan
# `taichi-gran reproduce fig4-long` (renders/fig4-long/, "rest"; γ_v = 5, 20, 50 at F0 = 2 and 8 μ_s m_s g,
# 300 cycles, three large tracers each, seed 1): at low F0 a passive disk comes to rest between kicks (its decay
# time m_l/γ_v = 0.07 T; speed below 10 % of its peak 67 % of the time, below 1 % 19 %), at high F0 it keeps
# moving (below 1 % of its peak 0.2 % of the time). γ_v = 5 decays over 0.29 T; γ_v = 50 keeps the high-F0 disk
# below 10 % of its peak 39 % of the time (REPRODUCTION.md claim 3). The paper gives no γ_v for this system.
name: surface_fig4_gamma20
system: {n: 2500, phi: 0.825, seed: 1}
species:
  - {name: small, radius: 0.5, fraction: 0.5, driven: true, drag: 0.0, plate: true}
  - {name: large, radius: 0.7, fraction: 0.5, driven: false, drag: 20.0, plate: false}
contact: {kn: 1000.0, gamma_n: 0.5, gamma_t: 0.0, mu: 0.0}
plate: {kn: 1000.0, gamma_n: 100.0, gamma_t: 5.0, mu: 1.0, g: 1.0}
drive: {F0: 1.047198}
output: {cycles: 2500, tracers: [0, 1, 1250, 1251, 1252]}
