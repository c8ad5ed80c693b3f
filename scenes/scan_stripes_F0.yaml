# Exploratory drive for the stripes of Figs. 6/7 (viscous system, μ = 1, φ = 0.775): does a larger amplitude
# than the F0 = 100 of viscous_phi0775_mu1_stripes.yaml (free amplitude 0.32 d) make stripes? F0 = 200 (0.64 d)
# is the largest drive the contact model holds: at F0 = 300 a driven disk pressed by the drive alone overlaps
# F0/k_n = 0.3 d > max_overlap (0.5 R_s), and the run stops at step ~60. Δt = 0.004 (4 × the paper's) for this
# scan only, as scan_viscous_F0.yaml. Run: taichi-gran reproduce fig6 (or taichi-gran run this file).
name: scan_stripes_F0
system: {n: 2500, phi: 0.775, seed: 1}
species:
  - {name: small, radius: 0.5, fraction: 0.5, driven: true, drag: 50.0}
  - {name: large, radius: 0.7, fraction: 0.5, driven: false, drag: 50.0}
contact: {kn: 1000.0, gamma_n: 0.5, gamma_t: 0.0, mu: 1.0}
drive: {F0: 200.0}
integration: {dt: 0.004}
output: {cycles: 1500}
