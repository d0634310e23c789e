"""Write the corpus of bad inputs in tests/fuzz/ (run to regenerate; the files are committed).

    .venv/bin/python -m tests.fuzz.make_corpus

Every file is one bad input: a scene, chip, mesh, image, template or program file, trajectory,
device, study grid or suite, or a command line (``args/*.args``, one argument per line). Most
start from a small good input in ``tests/fuzz/base/`` and break exactly one thing. ``corpus.yaml``
maps every file to the words its one-line refusal must contain (the field, or what is wrong);
``tests/test_fuzz.py`` runs them all through the CLI.
"""
from __future__ import annotations

import shutil
import struct
import sys
import zlib
from pathlib import Path

import h5py
import numpy as np
import yaml

HERE = Path(__file__).resolve().parent
ROOT = HERE.parents[1]
SCENE = """\
name: fuzz-tiny
description: 4 x 4 x 3 plane, first row clamped, pulled at the far corner (the fuzz corpus base)
mesh: {generator: plane, rows: 4, cols: 4, size: [0.04, 0.04], dim: 3}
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
"""
IMAGE = """\
name: fuzz-edge
description: EDGE on an 8 x 8 pattern (the fuzz corpus base)
template: EDGE
input: {pattern: shapes, size: [8, 8]}
chip: falcon-fpga
integrator: chua_yang
model: fixed
outputs: [y]
"""
CHIP = (ROOT / "cnn_array" / "chips" / "falcon-fpga.yaml").read_text()
DEVICE = (ROOT / "haptics" / "devices" / "omni.yaml").read_text()
TRAJ = (ROOT / "haptics" / "trajectories" / "pull.yaml").read_text()
GRID = """\
scene: tests/fuzz/base/tiny.yaml
duration: 0.002
tolerances: [1.0e-2]
timing_chip: falcon-fpga
sweeps:
  - name: state width
    chip: falcon-fpga
    state_bits: [16, 18]
"""
SUITE = (ROOT / "cnn_array" / "studies" / "grids" / "stability.yaml").read_text()

CASES: dict[str, str] = {}          # file (relative to tests/fuzz) -> words its refusal must contain


def put(rel: str, data: str | bytes, expect: str) -> None:
    p = HERE / rel
    p.parent.mkdir(parents=True, exist_ok=True)
    if isinstance(data, str):
        p.write_text(data)
    else:
        p.write_bytes(data)
    CASES[rel] = expect


def swap(text: str, old: str, new: str) -> str:
    assert old in text, old
    return text.replace(old, new, 1)


def bomb(levels: int = 7) -> str:
    lines = ["a0: &a0 [x, x, x, x, x, x, x, x, x]"]
    for k in range(1, levels):
        lines.append(f"a{k}: &a{k} [" + ", ".join([f"*a{k - 1}"] * 9) + "]")
    return "\n".join(lines) + "\n"


# ---------------------------------------------------------------------------------------- scenes

def scenes() -> None:
    s = SCENE
    edits = {
        "not_yaml": ("outputs: [u, v]\n", "outputs: [u, v\n", "not valid YAML"),
        "duplicate_dt": ("duration: 0.002\n", "duration: 0.002\ndt: 1.0e-4\n", "given twice"),
        "unknown_field": ("model: fixed\n", "model: fixed\nmodle: fixed\n", "modle"),
        "unknown_output": ("outputs: [u, v]", "outputs: [u, v, w]", "outputs"),
        "outputs_not_list": ("outputs: [u, v]", "outputs: u", "outputs"),
        "output_y_on_deformation": ("outputs: [u, v]", "outputs: [y]", "outputs"),
        "steady_and_duration": ("duration: 0.002\n", "duration: 0.002\nuntil: steady\ntol: 1.0e-6\n", "duration"),
        "steady_without_tol": ("duration: 0.002\n", "until: steady\nmax_duration: 0.01\n", "tol"),
        "until_bogus": ("duration: 0.002\n", "until: settled\ntol: 1.0e-6\n", "until"),
        "tol_without_until": ("duration: 0.002\n", "duration: 0.002\ntol: 1.0e-6\n", "tol"),
        "max_duration_without_until": ("duration: 0.002\n", "duration: 0.002\nmax_duration: 1.0\n", "max_duration"),
        "dt_negative": ("dt: 2.0e-4", "dt: -2.0e-4", "dt"),
        "dt_zero": ("dt: 2.0e-4", "dt: 0", "dt"),
        "dt_text": ("dt: 2.0e-4", "dt: fast", "dt"),
        "dt_nan": ("dt: 2.0e-4", "dt: .nan", "dt"),
        "dt_inf": ("dt: 2.0e-4", "dt: .inf", "dt"),
        "dt_list": ("dt: 2.0e-4", "dt: [2.0e-4]", "dt"),
        "dt_missing": ("dt: 2.0e-4\n", "", "dt"),
        "dt_unstable": ("dt: 2.0e-4", "dt: 2.0e-2", "unstable"),
        "duration_negative": ("duration: 0.002", "duration: -0.002", "duration"),
        "duration_absurd": ("duration: 0.002", "duration: 1.0e+8", "--yes"),
        "duration_missing": ("duration: 0.002\n", "", "duration"),
        "max_duration_negative": ("duration: 0.002\n", "until: steady\ntol: 1.0e-6\nmax_duration: -1\n", "max_duration"),
        "tol_negative": ("duration: 0.002\n", "until: steady\ntol: -1.0e-6\n", "tol"),
        "mesh_missing": ("mesh: {generator: plane, rows: 4, cols: 4, size: [0.04, 0.04], dim: 3}\n", "", "mesh"),
        "mesh_generator_unknown": ("generator: plane", "generator: torus", "generator"),
        "mesh_rows_one": ("rows: 4, cols: 4", "rows: 1, cols: 4", "mesh"),
        "mesh_rows_text": ("rows: 4, cols: 4", "rows: four, cols: 4", "mesh"),
        "mesh_rows_huge": ("rows: 4, cols: 4", "rows: 26919406.0, cols: 4", "vertices"),
        "mesh_bad_param": ("dim: 3}", "dim: 3, colour: red}", "mesh"),
        "mesh_file_missing": ("mesh: {generator: plane, rows: 4, cols: 4, size: [0.04, 0.04], dim: 3}",
                              "mesh: {file: no_such_mesh.obj}", "no_such_mesh.obj"),
        "mesh_file_and_generator": ("mesh: {generator: plane,", "mesh: {file: x.obj, generator: plane,", "mesh"),
        "mesh_not_mapping": ("mesh: {generator: plane, rows: 4, cols: 4, size: [0.04, 0.04], dim: 3}", "mesh: plane",
                             "mesh"),
        "material_missing": ("material: {E: 1.0e4, nu: 0.3, thickness: 2.0e-3, areal_density: 2.0, damping: 40.0}\n", "",
                             "material"),
        "material_E_negative": ("E: 1.0e4", "E: -1.0e4", "E"),
        "material_E_text": ("E: 1.0e4", "E: soft", "E"),
        "material_nu_half": ("nu: 0.3", "nu: 0.5", "nu"),
        "material_nu_above_half": ("nu: 0.3", "nu: 0.7", "nu"),
        "material_nu_negative": ("nu: 0.3", "nu: -1.5", "nu"),
        "material_thickness_zero": ("thickness: 2.0e-3", "thickness: 0", "thickness"),
        "material_density_negative": ("areal_density: 2.0", "areal_density: -2.0", "areal_density"),
        "material_damping_negative": ("damping: 40.0", "damping: -40.0", "damping"),
        "material_unknown_key": ("damping: 40.0}", "damping: 40.0, colour: pink}", "colour"),
        "material_damping_huge": ("damping: 40.0", "damping: 1.0e+300", "damping"),
        "operator_unknown": ("operator: navier", "operator: hooke", "operator"),
        "fixed_ids_out_of_range": ("fixed: {rows: [0]}", "fixed: {ids: [0, 99]}", "ids"),
        "fixed_ids_not_list": ("fixed: {rows: [0]}", "fixed: {ids: 3}", "ids"),
        "fixed_rows_out_of_range": ("fixed: {rows: [0]}", "fixed: {rows: [7]}", "rows"),
        "fixed_region_empty": ("fixed: {rows: [0]}", "fixed: {region: {axis: x, below: -1.0}}", "region"),
        "fixed_region_axis": ("fixed: {rows: [0]}", "fixed: {region: {axis: w, below: 0.0}}", "axis"),
        "fixed_unknown_key": ("fixed: {rows: [0]}", "fixed: {columns: [0]}", "columns"),
        "fixed_everything": ("fixed: {rows: [0]}", "fixed: {rows: [0, 1, 2, 3]}", "fixed"),
        "fixed_none_singular": ("fixed: {rows: [0]}\n", "", "fixed"),
        "loads_not_list": ("loads:\n  - {vertex: 15, force: [0.0, 0.1, 0.02], profile: {kind: ramp, t_ramp: 0.001}}",
                           "loads: {vertex: 15}", "loads"),
        "load_vertex_out_of_range": ("vertex: 15", "vertex: 16", "vertex"),
        "load_vertex_negative": ("vertex: 15", "vertex: -1", "vertex"),
        "load_vertex_text": ("vertex: 15", "vertex: corner", "vertex"),
        "load_on_fixed_vertex": ("vertex: 15", "vertex: 2", "fixed"),
        "load_force_short": ("force: [0.0, 0.1, 0.02]", "force: [0.0, 0.1]", "force"),
        "load_force_nan": ("force: [0.0, 0.1, 0.02]", "force: [0.0, .nan, 0.02]", "force"),
        "load_force_text": ("force: [0.0, 0.1, 0.02]", "force: [0.0, up, 0.02]", "force"),
        "load_profile_unknown": ("profile: {kind: ramp, t_ramp: 0.001}", "profile: {kind: square}", "kind"),
        "load_ramp_without_time": ("profile: {kind: ramp, t_ramp: 0.001}", "profile: {kind: ramp}", "t_ramp"),
        "load_ramp_negative_time": ("t_ramp: 0.001", "t_ramp: -0.001", "t_ramp"),
        "load_sine_zero_freq": ("profile: {kind: ramp, t_ramp: 0.001}", "profile: {kind: sine, freq: 0}", "freq"),
        "load_unknown_key": ("vertex: 15,", "vertex: 15, cell: 3,", "cell"),
        "load_not_mapping": ("  - {vertex: 15, force: [0.0, 0.1, 0.02], profile: {kind: ramp, t_ramp: 0.001}}",
                             "  - 15", "loads[0]"),
        "chip_unknown": ("chip: falcon-fpga", "chip: falcon-gpu", "falcon-gpu"),
        "chip_path_missing": ("chip: falcon-fpga", "chip: no/such/chip.yaml", "chip"),
        "integrator_unknown": ("integrator: symplectic_euler", "integrator: leapfrog", "integrator"),
        "integrator_first_order": ("integrator: symplectic_euler", "integrator: chua_yang", "integrator"),
        "model_unknown": ("model: fixed", "model: quantum", "model"),
        "name_not_text": ("name: fuzz-tiny", "name: [fuzz]", "name"),
        "description_not_text": ("description: 4 x 4", "description: {a: 4}\nx: 4", "description"),
    }
    for name, (old, new, expect) in edits.items():
        put(f"scenes/{name}.yaml", swap(s, old, new), expect)
    put("scenes/alias_bomb.yaml", bomb() + s, "alias")
    put("scenes/recursive_alias.yaml", "loop: &x [1, *x]\n" + s, "recursive alias")
    put("scenes/deep_nesting.yaml", "deep: " + "[" * 100 + "]" * 100 + "\n" + s, "nested deeper")
    put("scenes/top_level_list.yaml", "- " + s.replace("\n", "\n  "), "mapping")
    put("scenes/empty.yaml", "", "mapping")
    put("scenes/only_comment.yaml", "# nothing here\n", "mapping")
    put("scenes/not_utf8.yaml", b"name: fuzz\n\xff\xfe\xfa description\n", "UTF-8")
    put("scenes/binary_garbage.yaml", bytes(range(256)) * 4, "UTF-8")
    put("scenes/tab_indented.yaml", s.replace("  - {vertex", "\t- {vertex"), "not valid YAML")
    put("scenes/one_triangle_all_fixed.yaml", swap(swap(s, "mesh: {generator: plane, rows: 4, cols: 4, size: [0.04, 0.04], dim: 3}",
                                                         "mesh: {file: ../meshes_ok/one_triangle.obj}"),
                                                    "fixed: {rows: [0]}", "fixed: {ids: [0, 1, 2]}")
        .replace("vertex: 15", "vertex: 0"), "fixed")
    img = IMAGE
    image_edits = {
        "image_template_unknown": ("template: EDGE", "template: EDGES", "EDGES"),
        "image_input_missing": ("input: {pattern: shapes, size: [8, 8]}\n", "", "input"),
        "image_input_file_missing": ("input: {pattern: shapes, size: [8, 8]}", "input: {image: no_such.png}", "no_such.png"),
        "image_input_not_image": ("input: {pattern: shapes, size: [8, 8]}", "input: {image: ../scenes/empty.yaml}",
                                  "empty.yaml"),
        "image_pattern_unknown": ("pattern: shapes", "pattern: clouds", "pattern"),
        "image_size_small": ("size: [8, 8]", "size: [2, 8]", "size"),
        "image_size_not_list": ("size: [8, 8]", "size: 8", "size"),
        "image_size_text": ("size: [8, 8]", "size: [eight, 8]", "size"),
        "image_integrator_second_order": ("integrator: chua_yang", "integrator: symplectic_euler", "integrator"),
        "image_with_loads": ("outputs: [y]\n", "outputs: [y]\nloads: []\n", "loads"),
        "image_output_u": ("outputs: [y]", "outputs: [u]", "outputs"),
        "image_input_unknown_key": ("input: {pattern: shapes,", "input: {pattern: shapes, colour: 3,", "colour"),
        "image_huge": ("size: [8, 8]", "size: [4000, 4000]", "--yes"),
    }
    for name, (old, new, expect) in image_edits.items():
        put(f"scenes/{name}.yaml", swap(img, old, new), expect)
    one = "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n"
    (HERE / "meshes_ok").mkdir(exist_ok=True)
    (HERE / "meshes_ok" / "one_triangle.obj").write_text(one)


# ---------------------------------------------------------------------------------------- chips

def chips() -> None:
    c = CHIP
    edits = {
        "kind_bogus": ("kind: digital", "kind: quantum", "kind"),
        "state_format_text": ("state: s18.14", "state: eighteen", "state"),
        "state_frac_above_word": ("state: s18.14", "state: s16.20", "state"),
        "coef_cannot_hold_one": ("coef: s18.16", "coef: s8.8", "coef"),
        "acc_bits_narrow": ("acc_bits: 48", "acc_bits: 20", "acc_bits"),
        "acc_bits_wide": ("acc_bits: 48", "acc_bits: 80", "acc_bits"),
        "rounding_unknown": ("rounding: half_even", "rounding: banker", "rounding"),
        "arithmetic_unknown_key": ("acc_bits: 48", "acc_bits: 48\n  guard_bits: 4", "guard_bits"),
        "microarch_pes_zero": ("pes: 4", "pes: 0", "pes"),
        "microarch_clock_negative": ("clock_hz: 2.0e+8", "clock_hz: -2.0e+8", "clock_hz"),
        "microarch_unknown_key": ("pes: 4", "pes: 4\n  cores: 4", "cores"),
        "memory_unknown_key": ("state_words_per_pe: 10240", "state_words: 10240", "state_words"),
        "memory_words_zero": ("state_words_per_pe: 10240", "state_words_per_pe: 0", "state_words_per_pe"),
        "duplicate_key": ("kind: digital", "kind: digital\nkind: digital", "given twice"),
        "not_yaml": ("kind: digital", "kind: [digital", "not valid YAML"),
    }
    for name, (old, new, expect) in edits.items():
        put(f"chips/{name}.yaml", swap(c, old, new), expect)
    put("chips/alias_bomb.yaml", bomb() + c, "alias")
    put("chips/empty.yaml", "", "mapping")
    put("chips/analog_without_section.yaml", "name: bare\nkind: analog\ndescription: no analog section\n", "analog")
    put("chips/missing_arithmetic.yaml", "name: bare\nkind: digital\ndescription: no arithmetic\n", "arithmetic")
    put("chips/memory_without_microarch.yaml", (ROOT / "cnn_array" / "chips" / "ideal-s28.yaml").read_text()
        + "memory: {state_words_per_pe: 64, template_words_per_pe: 64, line_buffer_words_per_pe: 64}\n", "microarch")


# ---------------------------------------------------------------------------------------- meshes

def meshes() -> None:
    for p in sorted((ROOT / "tests" / "data" / "bad_meshes").iterdir()):
        expect = {"degenerate_triangle.obj": "degenerate", "zero_area.off": "zero area",
                  "non_manifold_edge.obj": "non-manifold", "flipped_triangle.ply": "orientation",
                  "duplicate_vertex.obj": "duplicate", "unused_vertex.off": "no triangle",
                  "nan_coordinate.obj": "non-finite", "empty.obj": "empty", "quads.obj": "triangle",
                  "out_of_range_index.obj": "out of range"}[p.name]
        put(f"meshes/{p.name}", p.read_bytes(), expect)
    put("meshes/garbage.obj", b"\x89PNG\r\n\x1a\n" + bytes(range(200)), "garbage.obj")
    put("meshes/unknown_extension.xyz", "v 0 0 0\n", "unknown_extension.xyz")
    put("meshes/two_vertices.obj", "v 0 0 0\nv 1 0 0\n", "two_vertices.obj")


# ---------------------------------------------------------------------------------------- images

def _png(rows: int, cols: int) -> bytes:
    raw = b"".join(b"\x00" + bytes([128] * cols) for _ in range(rows))
    def chunk(kind: bytes, data: bytes) -> bytes:
        return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data))
    return (b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", struct.pack(">IIBBBBB", cols, rows, 8, 0, 0, 0, 0))
            + chunk(b"IDAT", zlib.compress(raw)) + chunk(b"IEND", b""))


def images() -> None:
    put("images/empty.png", b"", "empty.png")
    put("images/text.png", "not a picture\n", "text.png")
    put("images/truncated.png", _png(16, 16)[:60], "truncated.png")
    put("images/one_pixel.png", _png(1, 1), "image")
    put("images/two_rows.png", _png(2, 40), "image")
    put("images/huge.png", _png(4000, 4000), "--yes")


# ---------------------------------------------------------------------------------------- HDF5 files

def hdf5() -> None:
    sys.path.insert(0, str(ROOT))
    from tests.make_bad_templates import CASES as BAD
    src = ROOT / "tests" / "data" / "bad_templates"
    for name, (_, pattern) in BAD.items():
        if name == "good.h5":
            continue
        # a program file given to `templates show` is read as the program it says it is
        expect = "formats" if name == "program_not_template.h5" else _words(pattern)
        put(f"templates/{name}", (src / name).read_bytes(), expect)
    good = src / "good.h5"

    def edit(name: str, fn, expect: str) -> None:
        dst = HERE / "templates" / name
        shutil.copyfile(good, dst)
        with h5py.File(dst, "r+") as f:
            fn(f)
        CASES[f"templates/{name}"] = expect

    def replace(dataset: str, fn):
        def apply(f):
            data = fn(f[dataset][()])
            del f[dataset]
            f.create_dataset(dataset, data=data)
        return apply
    edit("weights_1e301.h5", replace("weights", lambda w: np.where(w != 0, 1e301, 0.0)), "weights")
    edit("mass_1e-300.h5", replace("mass", lambda m: np.full_like(m, 1e-300)), "mass")
    edit("faces_empty.h5", replace("faces", lambda F: np.zeros((0, 3), F.dtype)), "faces")
    edit("nbr_all_absent.h5", replace("nbr", lambda n: np.full_like(n, -1)), "nbr")
    edit("damping_huge.h5", replace("damping", lambda d: np.full_like(d, 1e300)), "damping")
    # programs: a good program of the same net, then one thing broken
    from cnn_array.chips import load_chip
    from templates.files import load, save_program
    from templates.program import program
    prog = program(load(good), load_chip("falcon-fpga").formats, 1e-4, "symplectic_euler")
    base = HERE / "programs" / "good_program.h5"
    base.parent.mkdir(exist_ok=True)
    save_program(base, prog)

    def pedit(name: str, fn, expect: str) -> None:
        dst = HERE / "programs" / name
        shutil.copyfile(base, dst)
        with h5py.File(dst, "r+") as f:
            fn(f)
        CASES[f"programs/{name}"] = expect

    def attr(key, value):
        def apply(f):
            f.attrs[key] = value
        return apply
    pedit("kind_bogus.h5", attr("kind", "third_order"), "kind")
    pedit("integrator_mismatch.h5", attr("integrator", "chua_yang"), "integrator")
    pedit("h_negative.h5", attr("h", -1e-4), "h")
    pedit("u_scale_nan.h5", attr("u_scale", float("nan")), "u_scale")
    pedit("coef_out_of_range.h5", replace("coef", lambda c: np.where(c != 0, 1 << 40, 0)), "coef")
    pedit("coef_float_inf.h5", replace("coef_float", lambda c: np.where(c != 0, np.inf, 0.0)), "coef_float")
    pedit("nbr_out_of_range.h5", replace("nbr", lambda n: n + 1000), "nbr")
    pedit("missing_report.h5", lambda f: f.__delitem__("report"), "report")
    pedit("schema_future.h5", attr("schema_version", 99), "schema_version")
    pedit("format_template.h5", attr("format", "cnnchip-template"), "format")
    base.unlink()


def _words(pattern: str) -> str:
    """A plain substring of a regex pattern of tests/make_bad_templates.py (its longest literal run)."""
    import re
    runs = re.split(r"[\\\[\]().*+?{}|^$]", pattern)
    return max(runs, key=len).strip()


# ---------------------------------------------------------------------------------------- haptics, studies

def haptics_files() -> None:
    t = TRAJ
    edits = {
        "kind_unknown": ("kind: pull", "kind: yank", "kind"),
        "duration_negative": ("duration: 0.25, to", "duration: -0.25, to", "duration"),
        "segment_type_unknown": ("type: hold", "type: wiggle", "type"),
        "direction_zero": ("direction: [0.0, 0.0, 1.0]", "direction: [0.0, 0.0, 0.0]", "direction"),
        "origin_short": ("origin: [0.05, 0.05, 0.0]", "origin: [0.05, 0.05]", "origin"),
        "duplicate_key": ("kind: pull", "kind: pull\nkind: push", "given twice"),
    }
    for name, (old, new, expect) in edits.items():
        put(f"trajectories/{name}.yaml", swap(t, old, new), expect)
    put("trajectories/nan.csv", "t,x,y,z\n0,0,0,0\n0.001,nan,0,0\n", "nan.csv")
    put("trajectories/columns.csv", "t,x\n0,0\n0.001,0.001\n", "columns.csv")
    put("trajectories/empty.csv", "", "empty.csv")
    d = DEVICE
    edits = {
        "max_force_negative": ("max_force_N: 3.3", "max_force_N: -3.3", "max_force_N"),
        "stiffness_text": ("max_stiffness_N_per_m: 700.0", "max_stiffness_N_per_m: stiff", "max_stiffness_N_per_m"),
        "unknown_key": ("dac_bits: 12", "dac_bits: 12\ncolour: grey", "colour"),
        "missing_force": ("max_force_N: 3.3\n", "", "max_force_N"),
        "radius_zero": ("workspace_radius_m: 0.10", "workspace_radius_m: 0", "workspace_radius_m"),
    }
    for name, (old, new, expect) in edits.items():
        put(f"devices/{name}.yaml", swap(d, old, new), expect)
    put("devices/alias_bomb.yaml", bomb() + d, "alias")
    g = GRID
    edits = {
        "axis_unknown": ("state_bits: [16, 18]", "stat_bits: [16, 18]", "stat_bits"),
        "width_one": ("state_bits: [16, 18]", "state_bits: [1, 18]", "state_bits"),
        "sweeps_empty": ("sweeps:\n  - name: state width\n    chip: falcon-fpga\n    state_bits: [16, 18]\n", "sweeps: []\n",
                         "sweeps"),
        "tolerances_empty": ("tolerances: [1.0e-2]", "tolerances: []", "tolerances"),
        "h_negative": ("state_bits: [16, 18]", "h: [-1.0e-4]", "h"),
        "word_and_state_bits": ("state_bits: [16, 18]", "state_bits: [16]\n    word_bits: [16]", "word_bits"),
        "duplicate_sweep_names": ("    state_bits: [16, 18]\n", "    state_bits: [16, 18]\n  - name: state width\n"
                                  "    chip: falcon-fpga\n    state_bits: [20]\n", "sweeps"),
        "rounding_unknown": ("state_bits: [16, 18]", "rounding: [banker]", "rounding"),
    }
    for name, (old, new, expect) in edits.items():
        put(f"grids/{name}.yaml", swap(g, old, new), expect)
    put("grids/alias_bomb.yaml", bomb() + g, "alias")
    put("suites/not_yaml.yaml", "cases: [\n" + SUITE, "not valid YAML")
    put("suites/empty.yaml", "", "mapping")


# ---------------------------------------------------------------------------------------- command lines

ARGS = {
    "dt_negative": (["export", "{TEMPLATE}", "--chip", "falcon-fpga", "--dt", "-1e-4", "-o", "{OUT}"], "--dt"),
    "dt_text": (["export", "{TEMPLATE}", "--chip", "falcon-fpga", "--dt", "fast", "-o", "{OUT}"], "--dt"),
    "input_without_template": (["run", "--input", "{BASE}/pattern.png", "--out", "{OUT}"], "--template"),
    "template_without_input": (["run", "--template", "EDGE", "--out", "{OUT}"], "--input"),
    "template_and_scene": (["run", "{BASE}/tiny.yaml", "--template", "EDGE", "--input", "{BASE}/pattern.png",
                            "--out", "{OUT}"], "--template"),
    "model_unknown": (["run", "{BASE}/tiny.yaml", "--model", "quantum", "--out", "{OUT}"], "--model"),
    "vcd_without_cycle": (["run", "{BASE}/tiny.yaml", "--vcd", "{OUT}/w.vcd", "--out", "{OUT}"], "--vcd"),
    "cycle_on_analog_chip": (["run", "image-edge", "--chip", "ace16k", "--model", "cycle", "--out", "{OUT}"], "ace16k"),
    "analog_on_deformation": (["run", "{BASE}/tiny.yaml", "--chip", "ace16k", "--model", "analog", "--out", "{OUT}"],
                              "analog"),
    "scene_unknown": (["run", "no-such-scene", "--out", "{OUT}"], "no-such-scene"),
    "bench_unknown": (["bench", "nosuch"], "nosuch"),
    "verify_rtl_steps_zero": (["verify-rtl", "--steps", "0"], "--steps"),
    "haptics_ticks_negative": (["haptics", "{BASE}/tiny.yaml", "--ticks", "-5", "--out", "{OUT}"], "--ticks"),
    "haptics_image_scene": (["haptics", "image-edge", "--out", "{OUT}"], "deformation scene"),
    "haptics_rate_zero": (["haptics", "{BASE}/tiny.yaml", "--rate", "0", "--out", "{OUT}"], "--rate"),
    "export_analog_chip": (["export", "{TEMPLATE}", "--chip", "ace16k", "--dt", "1e-4", "-o", "{OUT}"], "ace16k"),
    "export_format_unknown": (["export", "{TEMPLATE}", "--chip", "falcon-fpga", "--dt", "1e-4", "--format", "vhdl",
                               "-o", "{OUT}"], "vhdl"),
    "report_not_a_study": (["report", "{BASE}"], "plan.json"),
    "study_workers_zero": (["study", "quantization", "{BASE}/tiny.yaml", "--grid", "{BASE}/grid.yaml", "--workers", "0",
                            "--out", "{OUT}"], "--workers"),
    "templates_build_bad_generator": (["templates", "build", "torus:4x4", "-o", "{OUT}/t.h5"], "torus"),
    "out_is_a_file": (["run", "{BASE}/tiny.yaml", "--out", "{BASE}/tiny.yaml"], "is a file"),
    "out_holds_foreign_files": (["run", "{BASE}/tiny.yaml", "--out", "{BASE}"], "did not write"),
}


def args() -> None:
    for name, (argv, expect) in ARGS.items():
        put(f"args/{name}.args", "\n".join(argv) + "\n", expect)


def base() -> None:
    b = HERE / "base"
    b.mkdir(exist_ok=True)
    (b / "tiny.yaml").write_text(SCENE)
    (b / "image.yaml").write_text(IMAGE)
    (b / "grid.yaml").write_text(GRID)
    (b / "pattern.png").write_bytes(_png(8, 8))
    shutil.copyfile(ROOT / "tests" / "data" / "bad_templates" / "good.h5", b / "template.h5")


def main() -> None:
    for sub in ("scenes", "chips", "meshes", "images", "templates", "programs", "trajectories", "devices", "grids",
                "suites", "args"):
        shutil.rmtree(HERE / sub, ignore_errors=True)
    base()
    scenes()
    chips()
    meshes()
    images()
    hdf5()
    haptics_files()
    args()
    (HERE / "corpus.yaml").write_text("# file -> words its one-line refusal must contain (written by make_corpus.py)\n"
                                      + yaml.safe_dump(dict(sorted(CASES.items())), width=120))
    print(f"{len(CASES)} bad inputs in {HERE}")


if __name__ == "__main__":
    main()
