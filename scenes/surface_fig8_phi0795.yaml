# The paper's surface system, Fig. 8 snapshots at φ = 0.795: plate friction on BOTH species and no Stokes
# drag at all (the paper's footnote to Fig. 8), μ = 0 between particles. Plate as in Table 1 (k_t = 2/7 k_n,
# γ_t = 5, μ_s = 1), load m g with g = 1. F0 = 4 μ_s m_s g = 2.0944 (the middle of our Fig. 4 series; the
# paper gives no value). Expect no stripe formation, unlike the viscous system.
name: surface_fig8_phi0795
system: {n: 2500, phi: 0.795, seed: 1}
species:
  - {name: small, radius: 0.5, fraction: 0.5, driven: true, drag: 0.0, plate: true}
  - {name: large, radius: 0.7, fraction: 0.5, driven: false, drag: 0.0, plate: true}
contact: {kn: 1000.0, gamma_n: 0.5, gamma_t: 0.0, mu: 0.0}
plate: {kn: 1000.0, gamma_n: 100.0, gamma_t: 5.0, mu: 1.0, g: 1.0}
drive: {F0: 2.094395}
output: {cycles: 2000}
