# Precision family (cnnchip study precision): generated nets nobody tuned, run as a user would
# (docs/precision.md). Every case is the cartesian product of one net, nu, E, dt factor and chip:
# the net written to an OBJ file, its left edge (x = 0) clamped, a static in-plane pull of `force`
# newtons at the far corner (largest x + y), operator `operator`, until: steady on the fixed-point
# level of the chip with dt = dt_factor x the largest stable step of the true step. A case is
# steady once it moves by less than `settle` of its static displacement per second and its
# residual displaces by at most `tol` of it; it gets `max_duration` seconds.
nets:
  - {name: delaunay-140-s1, kind: delaunay, vertices: 140, seed: 1}
  - {name: delaunay-140-s2, kind: delaunay, vertices: 140, seed: 2}
  - {name: jittered-12x12-s3, kind: jittered, rows: 12, cols: 12, jitter: 0.24, seed: 3}
size: 0.1                 # m, the square's side
material: {thickness: 2.0e-3, areal_density: 2.0, damping: 40.0}
operator: elastic
nu: [0.3, 0.45, 0.49]
E: [5.0e+2, 5.0e+3, 5.0e+4]          # Pa: three decades
dt_factor: [0.05, 0.5, 0.9]
chips:
  - falcon-fpga
  - {chip: falcon-fpga, tap_scaling: auto}
  - {chip: falcon-fpga, tap_scaling: auto, noise_shaping: error_feedback}
  - {chip: falcon-fpga, tap_scaling: auto, noise_shaping: dither}
  - castle-asic
  - ideal-s28
force: 0.02               # N
tol: 1.0e-2               # static error tolerance, relative to the largest static displacement
settle: 1.0e-3            # 1/s
max_duration: 30.0        # s
