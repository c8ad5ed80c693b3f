# Claim 7 (the paper, §3.2.1): stripes without bidispersity. One Gaussian radius distribution for everybody
# (mean R = 0.6, the bidisperse mixture's mean; sigma = 0.06, i.e. 10 % polydispersity, cut at 2 sigma:
# R in [0.48, 0.72]), half of the disks driven. Otherwise as viscous_phi0775_mu1_stripes.yaml (φ = 0.775,
# μ = 1, γ_v = 50, F0 = 100). Run: taichi-gran reproduce claim7 (or taichi-gran run this file).
name: viscous_gaussian_stripes
system: {n: 2500, phi: 0.775, seed: 1}
species:
  - {name: driven, radius: 0.6, radius_sd: 0.06, radius_cut: 2.0, fraction: 0.5, driven: true, drag: 50.0}
  - {name: passive, radius: 0.6, radius_sd: 0.06, radius_cut: 2.0, fraction: 0.5, driven: false, drag: 50.0}
contact: {kn: 1000.0, gamma_n: 0.5, gamma_t: 0.0, mu: 1.0}
drive: {F0: 100.0}
output: {cycles: 2000}
