name: fuzz-tiny
description: 4 x 4 x 3 plane, first row clamped, pulled at the far corner (the fuzz corpus base)
mesh: {generator: plane, rows: 26919406.0, cols: 4, size: [0.04, 0.04], dim: 3}
material: {E: 1.0e4, nu: 0.3, thickness: 2.0e-3, areal_density: 2.0, damping: 40.0}
operator: navier
fixed: {rows: [0]}
loads:
  - {vertex: 15, force: [0.0, 0.1, 0.02], profile: {kind: ramp, t_ramp: 0.001}}
chip: falcon-fpga
integrator: symplectic_euler
dt: 2.0e-4
duration: 0.002
model: fixed
outputs: [u, v]
