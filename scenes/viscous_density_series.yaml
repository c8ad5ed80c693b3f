# The paper's Fig. 5: the viscous frictional system (μ = 1, γ_v = 50, F0 = 50 → free amplitude 0.159 d)
# for several φ. This file is the φ = 0.80 point; the series is a sweep:
#   taichi-gran sweep scenes/viscous_density_series.yaml --set system.phi=0.76,0.77,0.78,0.79,0.80,0.82 --out runs/fig5
#   taichi-gran plot fig5 runs/fig5/*.h5 --out fig5.png
name: viscous_density_series
system: {n: 2500, phi: 0.80, seed: 1}
species:
  - {name: small, radius: 0.5, fraction: 0.5, driven: true, drag: 50.0}
  - {name: large, radius: 0.7, fraction: 0.5, driven: false, drag: 50.0}
contact: {kn: 1000.0, gamma_n: 0.5, gamma_t: 0.0, mu: 1.0}
drive: {F0: 50.0}
output: {cycles: 3000}
