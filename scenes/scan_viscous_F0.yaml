# Exploratory F0 scan for Figs. 5-7 (viscous system, μ = 1): which drive keeps φ = 0.775 active?
# The paper gives no F0. Δt = 0.004 (4 × the paper's) is allowed for this scan only: the
# stroboscopic OP at φ = 0.82, μ = 1, F0 = 50 does not move beyond the seed spread (REPRODUCTION.md).
# Series: taichi-gran sweep scenes/scan_viscous_F0.yaml --set drive.F0=50,100,150,200 \
#         --set system.phi=0.76,0.775,0.79 --out runs/reproduce/scan
name: scan_viscous_F0
system: {n: 2500, phi: 0.775, seed: 1}
species:
  - {name: small, radius: 0.5, fraction: 0.5, driven: true, drag: 50.0}
  - {name: large, radius: 0.7, fraction: 0.5, driven: false, drag: 50.0}
contact: {kn: 1000.0, gamma_n: 0.5, gamma_t: 0.0, mu: 1.0}
drive: {F0: 100.0}
integration: {dt: 0.004}
output: {cycles: 500}
