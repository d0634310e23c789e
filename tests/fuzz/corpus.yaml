# file -> words its one-line refusal must contain (written by make_corpus.py)
args/analog_on_deformation.args: analog
args/bench_unknown.args: nosuch
args/cycle_on_analog_chip.args: ace16k
args/dt_negative.args: --dt
args/dt_text.args: --dt
args/export_analog_chip.args: ace16k
args/export_format_unknown.args: vhdl
args/haptics_image_scene.args: deformation scene
args/haptics_rate_zero.args: --rate
args/haptics_ticks_negative.args: --ticks
args/input_without_template.args: --template
args/model_unknown.args: --model
args/out_holds_foreign_files.args: did not write
args/out_is_a_file.args: is a file
args/report_not_a_study.args: plan.json
args/scene_unknown.args: no-such-scene
args/study_workers_zero.args: --workers
args/template_and_scene.args: --template
args/template_without_input.args: --input
args/templates_build_bad_generator.args: torus
args/vcd_without_cycle.args: --vcd
args/verify_rtl_steps_zero.args: --steps
chips/acc_bits_narrow.yaml: acc_bits
chips/acc_bits_wide.yaml: acc_bits
chips/alias_bomb.yaml: alias
chips/analog_without_section.yaml: analog
chips/arithmetic_unknown_key.yaml: guard_bits
chips/coef_cannot_hold_one.yaml: coef
chips/duplicate_key.yaml: given twice
chips/empty.yaml: mapping
chips/kind_bogus.yaml: kind
chips/memory_unknown_key.yaml: state_words
chips/memory_without_microarch.yaml: microarch
chips/memory_words_zero.yaml: state_words_per_pe
chips/microarch_clock_negative.yaml: clock_hz
chips/microarch_pes_zero.yaml: pes
chips/microarch_unknown_key.yaml: cores
chips/missing_arithmetic.yaml: arithmetic
chips/not_yaml.yaml: not valid YAML
chips/rounding_unknown.yaml: rounding
chips/state_format_text.yaml: state
chips/state_frac_above_word.yaml: state
devices/alias_bomb.yaml: alias
devices/max_force_negative.yaml: max_force_N
devices/missing_force.yaml: max_force_N
devices/radius_zero.yaml: workspace_radius_m
devices/stiffness_text.yaml: max_stiffness_N_per_m
devices/unknown_key.yaml: colour
grids/alias_bomb.yaml: alias
grids/axis_unknown.yaml: stat_bits
grids/duplicate_sweep_names.yaml: sweeps
grids/h_negative.yaml: h
grids/rounding_unknown.yaml: rounding
grids/sweeps_empty.yaml: sweeps
grids/tolerances_empty.yaml: tolerances
grids/width_one.yaml: state_bits
grids/word_and_state_bits.yaml: word_bits
images/empty.png: empty.png
images/huge.png: --yes
images/one_pixel.png: image
images/text.png: text.png
images/truncated.png: truncated.png
images/two_rows.png: image
meshes/degenerate_triangle.obj: degenerate
meshes/duplicate_vertex.obj: duplicate
meshes/empty.obj: empty
meshes/flipped_triangle.ply: orientation
meshes/garbage.obj: garbage.obj
meshes/nan_coordinate.obj: non-finite
meshes/non_manifold_edge.obj: non-manifold
meshes/out_of_range_index.obj: out of range
meshes/quads.obj: triangle
meshes/two_vertices.obj: two_vertices.obj
meshes/unknown_extension.xyz: unknown_extension.xyz
meshes/unused_vertex.off: no triangle
meshes/zero_area.off: zero area
programs/coef_float_inf.h5: coef_float
programs/coef_out_of_range.h5: coef
programs/format_template.h5: format
programs/h_negative.h5: h
programs/integrator_mismatch.h5: integrator
programs/kind_bogus.h5: kind
programs/missing_report.h5: report
programs/nbr_out_of_range.h5: nbr
programs/schema_future.h5: schema_version
programs/u_scale_nan.h5: u_scale
scenes/alias_bomb.yaml: alias
scenes/binary_garbage.yaml: UTF-8
scenes/chip_path_missing.yaml: chip
scenes/chip_unknown.yaml: falcon-gpu
scenes/deep_nesting.yaml: nested deeper
scenes/description_not_text.yaml: description
scenes/dt_inf.yaml: dt
scenes/dt_list.yaml: dt
scenes/dt_missing.yaml: dt
scenes/dt_nan.yaml: dt
scenes/dt_negative.yaml: dt
scenes/dt_text.yaml: dt
scenes/dt_unstable.yaml: unstable
scenes/dt_zero.yaml: dt
scenes/duplicate_dt.yaml: given twice
scenes/duration_absurd.yaml: --yes
scenes/duration_missing.yaml: duration
scenes/duration_negative.yaml: duration
scenes/empty.yaml: mapping
scenes/fixed_everything.yaml: fixed
scenes/fixed_ids_not_list.yaml: ids
scenes/fixed_ids_out_of_range.yaml: ids
scenes/fixed_none_singular.yaml: fixed
scenes/fixed_region_axis.yaml: axis
scenes/fixed_region_empty.yaml: region
scenes/fixed_rows_out_of_range.yaml: rows
scenes/fixed_unknown_key.yaml: columns
scenes/image_huge.yaml: --yes
scenes/image_input_file_missing.yaml: no_such.png
scenes/image_input_missing.yaml: input
scenes/image_input_not_image.yaml: empty.yaml
scenes/image_input_unknown_key.yaml: colour
scenes/image_integrator_second_order.yaml: integrator
scenes/image_output_u.yaml: outputs
scenes/image_pattern_unknown.yaml: pattern
scenes/image_size_not_list.yaml: size
scenes/image_size_small.yaml: size
scenes/image_size_text.yaml: size
scenes/image_template_unknown.yaml: EDGES
scenes/image_with_loads.yaml: loads
scenes/integrator_first_order.yaml: integrator
scenes/integrator_unknown.yaml: integrator
scenes/load_force_nan.yaml: force
scenes/load_force_short.yaml: force
scenes/load_force_text.yaml: force
scenes/load_not_mapping.yaml: loads[0]
scenes/load_on_fixed_vertex.yaml: fixed
scenes/load_profile_unknown.yaml: kind
scenes/load_ramp_negative_time.yaml: t_ramp
scenes/load_ramp_without_time.yaml: t_ramp
scenes/load_sine_zero_freq.yaml: freq
scenes/load_unknown_key.yaml: cell
scenes/load_vertex_negative.yaml: vertex
scenes/load_vertex_out_of_range.yaml: vertex
scenes/load_vertex_text.yaml: vertex
scenes/loads_not_list.yaml: loads
scenes/material_E_negative.yaml: E
scenes/material_E_text.yaml: E
scenes/material_damping_huge.yaml: damping
scenes/material_damping_negative.yaml: damping
scenes/material_density_negative.yaml: areal_density
scenes/material_missing.yaml: material
scenes/material_nu_above_half.yaml: nu
scenes/material_nu_half.yaml: nu
scenes/material_nu_negative.yaml: nu
scenes/material_thickness_zero.yaml: thickness
scenes/material_unknown_key.yaml: colour
scenes/max_duration_negative.yaml: max_duration
scenes/max_duration_without_until.yaml: max_duration
scenes/mesh_bad_param.yaml: mesh
scenes/mesh_file_and_generator.yaml: mesh
scenes/mesh_file_missing.yaml: no_such_mesh.obj
scenes/mesh_generator_unknown.yaml: generator
scenes/mesh_missing.yaml: mesh
scenes/mesh_not_mapping.yaml: mesh
scenes/mesh_rows_huge.yaml: vertices
scenes/mesh_rows_one.yaml: mesh
scenes/mesh_rows_text.yaml: mesh
scenes/model_unknown.yaml: model
scenes/name_not_text.yaml: name
scenes/not_utf8.yaml: UTF-8
scenes/not_yaml.yaml: not valid YAML
scenes/one_triangle_all_fixed.yaml: fixed
scenes/only_comment.yaml: mapping
scenes/operator_unknown.yaml: operator
scenes/output_y_on_deformation.yaml: outputs
scenes/outputs_not_list.yaml: outputs
scenes/recursive_alias.yaml: recursive alias
scenes/steady_and_duration.yaml: duration
scenes/steady_without_tol.yaml: tol
scenes/tab_indented.yaml: not valid YAML
scenes/tol_negative.yaml: tol
scenes/tol_without_until.yaml: tol
scenes/top_level_list.yaml: mapping
scenes/unknown_field.yaml: modle
scenes/unknown_output.yaml: outputs
scenes/until_bogus.yaml: until
suites/empty.yaml: mapping
suites/not_yaml.yaml: not valid YAML
templates/damping_huge.h5: damping
templates/dtype_faces_int32.h5: '/faces: dtype int32, expected int64'
templates/dtype_fixed_float64.h5: '/fixed: dtype float64, expected uint8 or bool'
templates/dtype_mass_float32.h5: '/mass: dtype float32, expected float64'
templates/dtype_nbr_float64.h5: '/nbr: dtype float64, expected int64'
templates/dtype_weights_text.h5: S7, expected float64
templates/empty.h5: 'h5: is not an HDF5 file'
templates/faces_empty.h5: faces
templates/faces_negative.h5: '/faces: 1 vertex ids outside'
templates/faces_out_of_range.h5: '/faces: 1 vertex ids outside'
templates/fixed_not_boolean.h5: '/fixed: 1 values other than 0/1'
templates/future_schema.h5: 2 was written by a newer cnnchip
templates/grid_mismatch.h5: 'root attributes rows, cols: grid 5x4 does not match n=16'
templates/inf_damping.h5: '/damping: 1 non-finite values'
templates/inf_mass.h5: '/mass: 1 non-finite values'
templates/mass_1e-300.h5: mass
templates/missing_damping.h5: ': /damping: missing dataset; the file is corrupt, rebuild it with `cnnchip templates build`'
templates/missing_faces.h5: ': /faces: missing dataset; the file is corrupt, rebuild it with `cnnchip templates build`'
templates/missing_fixed.h5: ': /fixed: missing dataset; the file is corrupt, rebuild it with `cnnchip templates build`'
templates/missing_mass.h5: ': /mass: missing dataset; the file is corrupt, rebuild it with `cnnchip templates build`'
templates/missing_nbr.h5: ': /nbr: missing dataset; the file is corrupt, rebuild it with `cnnchip templates build`'
templates/missing_provenance.h5: ': /provenance: missing group'
templates/missing_rest.h5: ': /rest: missing dataset; the file is corrupt, rebuild it with `cnnchip templates build`'
templates/missing_rows_attr.h5: 'root attribute ''rows'': missing'
templates/missing_weights.h5: ': /weights: missing dataset; the file is corrupt, rebuild it with `cnnchip templates build`'
templates/nan_rest.h5: '/rest: 1 non-finite values'
templates/nan_weights.h5: '/weights: 1 non-finite values'
templates/nbr_all_absent.h5: nbr
templates/nbr_below_minus_one.h5: '/nbr: 1 values outside'
templates/nbr_too_large.h5: '/nbr: 1 values outside'
templates/negative_damping.h5: '/damping: 1 negative damping values'
templates/negative_mass.h5: '/mass: 1 non-positive masses'
templates/no_format.h5: 'root attribute ''format'': missing'
templates/not_hdf5.h5: 'h5: is not an HDF5 file'
templates/program_not_template.h5: formats
templates/provenance_not_json.h5: 'variant: not JSON text'
templates/schema_as_text.h5: 'root attribute ''schema_version'': expected int'
templates/shape_damping.h5: does not match n=16 from /nbr
templates/shape_faces.h5: '/faces: shape'
templates/shape_mass.h5: does not match n=16 from /nbr
templates/shape_rest.h5: axis 1 must be 3
templates/shape_weights_layers.h5: does not match L=2 from /weights
templates/shape_weights_ndim.h5: ', expected 4 dimensions'
templates/shape_weights_slots.h5: does not match S=9 from /nbr
templates/truncated_half.h5: rebuild it with `cnnchip templates build`
templates/truncated_superblock.h5: 'h5: is damaged or truncated'
templates/weights_1e301.h5: weights
templates/wrap_without_grid.h5: 'root attribute ''wrap_cols'': is 1 but the net has no grid'
templates/wrong_format.h5: 'root attribute ''format'': is ''cnnchip-scene'', expected ''cnnchip-template'''
templates/zero_mass.h5: '/mass: 1 non-positive masses'
trajectories/columns.csv: columns.csv
trajectories/direction_zero.yaml: direction
trajectories/duplicate_key.yaml: given twice
trajectories/duration_negative.yaml: duration
trajectories/empty.csv: empty.csv
trajectories/kind_unknown.yaml: kind
trajectories/nan.csv: nan.csv
trajectories/origin_short.yaml: origin
trajectories/segment_type_unknown.yaml: type
