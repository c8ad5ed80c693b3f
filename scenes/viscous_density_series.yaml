# The paper's Fig. 5: the viscous frictional system (μ = 1, γ_v = 50) for several φ, at F0 = 100
# (free amplitude 0.32 d; chosen by the scan scenes/scan_viscous_F0.yaml so that φ = 0.775 is active).
# This file is the φ = 0.80 point; the series is a sweep (φ = 0.775 is the 10^4-cycle run
# viscous_phi0775_mu1_stripes.yaml):
#   taichi-gran sweep scenes/viscous_density_series.yaml --set system.phi=0.74,0.76,0.79,0.81 --out runs/reproduce/fig5
#   (or: taichi-gran reproduce fig5)
name: viscous_density_series
system: {n: 2500, phi: 0.80, seed: 1}
species:
  - {name: small, radius: 0.5, fraction: 0.5, driven: true, drag: 50.0}
  - {name: large, radius: 0.7, fraction: 0.5, driven: false, drag: 50.0}
contact: {kn: 1000.0, gamma_n: 0.5, gamma_t: 0.0, mu: 1.0}
drive: {F0: 100.0}
output: {cycles: 1000}
