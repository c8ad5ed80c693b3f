# The paper's Figs. 9/10: the surface system (plate friction on both species, no drag, μ = 0; as Fig. 8)
# for a series of packing fractions around the absorbing transition φ* ≈ 0.80. This file is the φ = 0.80
# point; the series is a sweep:
#   taichi-gran sweep scenes/surface_density_series.yaml \
#       --set system.phi=0.77,0.795,0.80,0.805,0.83 --out runs/reproduce/fig9
#   (lower phi: --set system.phi=0.70,0.74,0.755 --out runs/reproduce/fig9_low; a second seed at the paper's
#    phi*: --set system.phi=0.795,0.80,0.805 --set system.seed=2 --out runs/reproduce/fig9_seed2, and at ours:
#    --set system.phi=0.74,0.755,0.77 --set system.seed=2 --out runs/reproduce/fig9_phistar)
#   or: taichi-gran reproduce fig9 (also fig8 and fig10)
# F0 = 4 μ_s m_s g = 2.0944 (see surface_fig8_phi0795.yaml).
name: surface_density_series
system: {n: 2500, phi: 0.80, seed: 1}
species:
  - {name: small, radius: 0.5, fraction: 0.5, driven: true, drag: 0.0, plate: true}
  - {name: large, radius: 0.7, fraction: 0.5, driven: false, drag: 0.0, plate: true}
contact: {kn: 1000.0, gamma_n: 0.5, gamma_t: 0.0, mu: 0.0}
plate: {kn: 1000.0, gamma_n: 100.0, gamma_t: 5.0, mu: 1.0, g: 1.0}
drive: {F0: 2.094395}
output: {cycles: 1000}
