# Fig. 6/7 of the paper: the viscous frictional system (μ = 1) at φ = 0.775, where the driven (small)
# particles segregate into stripes perpendicular to the drive after a few thousand cycles.
# Same parameters as viscous_phi082_mu1.yaml (F0 = 50: free amplitude 0.159 d). 5000 cycles = 5e6 steps.
name: viscous_phi0775_mu1_stripes
system: {n: 2500, phi: 0.775, seed: 1}
species:
  - {name: small, radius: 0.5, fraction: 0.5, driven: true, drag: 50.0}
  - {name: large, radius: 0.7, fraction: 0.5, driven: false, drag: 50.0}
contact: {kn: 1000.0, gamma_n: 0.5, gamma_t: 0.0, mu: 1.0}
drive: {F0: 50.0}
output: {cycles: 5000}
