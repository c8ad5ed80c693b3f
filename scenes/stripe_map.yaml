# The stripe map (REPRODUCTION.md claim 5, `taichi-gran reproduce stripe-map`): the base point of the search for
# the stripes of Figs. 6/7. Viscous frictional system (μ = 1) as viscous_phi0775_mu1_stripes.yaml; the map sweeps
# F0, ω, φ and the drag reading (γ_v on every disk, or m γ_v) from here. Δt = 0.004 (4 × the paper's): the Δt
# check of docs/dt-frontier.md (two points × two seeds) found the stripe measures and A(n) unchanged within the
# seed spread between Δt = 0.001 and 0.004. Positions only are stored (all the stroboscopic analysis needs).
name: stripe_map
system: {n: 2500, phi: 0.775, seed: 1}
species:
  - {name: small, radius: 0.5, fraction: 0.5, driven: true, drag: 50.0}
  - {name: large, radius: 0.7, fraction: 0.5, driven: false, drag: 50.0}
contact: {kn: 1000.0, gamma_n: 0.5, gamma_t: 0.0, mu: 1.0}
drive: {F0: 100.0}
integration: {dt: 0.004}
output: {cycles: 5000, fields: [position]}
