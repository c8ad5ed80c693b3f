# Quickstart: a small version of the paper's viscous frictional system (Möbius & Heussinger §3.2.1).
# N = 400 bidisperse disks (R = 0.5 driven, R = 0.7 passive), φ = 0.82, μ = 1, Stokes drag γ_v = 50.
# F0 = 50: a free small disk would oscillate with amplitude F0 / (ω sqrt(γ_v² + m² ω²)) = 0.159 d.
# Runs 50 driving cycles (50,000 steps) in a few seconds.
name: quickstart
system: {n: 400, phi: 0.82, seed: 1}
species:
  - {name: small, radius: 0.5, fraction: 0.5, driven: true, drag: 50.0}
  - {name: large, radius: 0.7, fraction: 0.5, driven: false, drag: 50.0}
contact: {kn: 1000.0, gamma_n: 0.5, gamma_t: 0.0, mu: 1.0}
drive: {F0: 50.0}
output: {cycles: 50, tracers: [0, 1, 200]}
