# Claim 7 (the paper, §3.2.2): "by decreasing the frequency ... the stripes quickly form" in the surface system.
# As surface_fig8_phi0795.yaml (plate friction on both species, no drag, μ = 0, φ = 0.795, F0 = 4 μ_s m_s g)
# but with ω = π/2 (period T = 4, 4000 steps per cycle): the slip amplitude of a free small disk grows
# roughly as F0/(m ω²), 16 × the ω = 2π value. Run: taichi-gran reproduce claim7.
name: surface_low_omega_stripes
system: {n: 2500, phi: 0.795, seed: 1}
species:
  - {name: small, radius: 0.5, fraction: 0.5, driven: true, drag: 0.0, plate: true}
  - {name: large, radius: 0.7, fraction: 0.5, driven: false, drag: 0.0, plate: true}
contact: {kn: 1000.0, gamma_n: 0.5, gamma_t: 0.0, mu: 0.0}
plate: {kn: 1000.0, gamma_n: 100.0, gamma_t: 5.0, mu: 1.0, g: 1.0}
drive: {F0: 2.094395, omega: 1.5707963267948966}
output: {cycles: 500}
