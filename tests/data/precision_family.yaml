# A small precision family for the tests (cnnchip study precision --family): one generated net,
# two Poisson ratios, the three dt factors and six chips: 36 cases, about 30 s.
nets:
  - {name: delaunay-60-s5, kind: delaunay, vertices: 60, seed: 5}
size: 0.1
material: {thickness: 2.0e-3, areal_density: 2.0, damping: 40.0}
operator: elastic
nu: [0.3, 0.49]
E: [5.0e+3]
dt_factor: [0.05, 0.5, 0.9]
chips: [falcon-fpga, {chip: falcon-fpga, tap_scaling: auto}, {chip: falcon-fpga, tap_scaling: auto, noise_shaping: error_feedback},
        {chip: falcon-fpga, tap_scaling: auto, noise_shaping: dither}, castle-asic, ideal-s28]
force: 0.02
tol: 1.0e-2
settle: 1.0e-3
max_duration: 30.0
