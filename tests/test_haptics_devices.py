"""Device files: CHAI3D's per-device rendering limits, sources, one-line load errors, and clamping in every case."""
from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from haptics.devices import available_devices, load_device

# CHAI3D 3.2.0's per-device rendering limits (src/devices/CPhantomDevices.cpp: m_maxLinearForce,
# m_maxLinearStiffness, m_maxLinearDamping, m_workspaceRadius): max force N, stiffness N/m, damping N s/m, radius m
PUBLISHED_FIGURES = {
    "omni": (3.3, 700.0, 5.0, 0.10),
    "touch": (3.3, 400.0, 4.0, 0.075),
    "desktop": (7.9, 1000.0, 5.0, 0.10),
    "premium_1_5": (8.5, 800.0, 5.0, 0.12),
}
DEVICES = {name: load_device(name) for name in PUBLISHED_FIGURES}


def test_shipped_devices_are_the_four_phantom_models():
    assert sorted(available_devices()) == sorted(PUBLISHED_FIGURES)


@pytest.mark.parametrize("name", sorted(PUBLISHED_FIGURES))
def test_figures_match_chai3d_limits(name):
    d = DEVICES[name]
    assert (d.max_force_N, d.max_stiffness_N_per_m, d.max_damping_Ns_per_m,
            d.workspace_radius_m) == PUBLISHED_FIGURES[name]
    for fld in ("max_force_N", "max_stiffness_N_per_m", "max_damping_Ns_per_m", "workspace_radius_m"):
        assert d.sources[fld]["basis"] == "library" and "CHAI3D" in d.sources[fld]["ref"]
    # estimates and assumptions are marked as such
    for fld in ("transport_latency_s", "physical_damping_Ns_per_m", "read_s", "write_s", "dac_bits"):
        assert d.sources[fld]["basis"] == "assumption"
    assert d.sources["encoder_resolution_m"]["basis"] == "datasheet-estimate"


def test_omni_encoder_is_about_450_dpi():
    # 450 dots per inch -> 25.4 mm / 450 = 0.0564 mm; the spec sheet's figure is usually quoted as about 0.055 mm
    assert DEVICES["omni"].encoder_resolution_m == pytest.approx(25.4e-3 / 450, rel=0.03)


def test_dac_bits_give_the_force_lsb():
    d = DEVICES["omni"]
    assert d.force_resolution_N == pytest.approx(2 * 3.3 / 4096, rel=1e-15)


def test_name_lookup_is_forgiving():
    assert load_device("PHANTOM Omni") == DEVICES["omni"]
    assert load_device("Premium 1.5") == DEVICES["premium_1_5"]


GOOD = """name: Test
max_force_N: 3.0
max_stiffness_N_per_m: 500
max_damping_Ns_per_m: 2
workspace_radius_m: 0.1
encoder_resolution_m: 1.0e-5
dac_bits: 12
transport_latency_s: 1.0e-4
read_s: 1.0e-5
write_s: 1.0e-5
physical_damping_Ns_per_m: 0.3
apparent_mass_kg: 0.05
sources:
""" + "".join(f"  {f}: {{basis: assumption, ref: test}}\n" for f in (
    "max_force_N", "max_stiffness_N_per_m", "max_damping_Ns_per_m", "workspace_radius_m", "encoder_resolution_m",
    "dac_bits", "transport_latency_s", "read_s", "write_s", "physical_damping_Ns_per_m", "apparent_mass_kg"))


@pytest.mark.parametrize("edit, field", [
    (("max_force_N: 3.0", "max_force_N: -3.0"), "max_force_N"),
    (("max_force_N: 3.0", "max_force_N: .nan"), "max_force_N"),
    (("read_s: 1.0e-5\n", ""), "read_s"),
    (("dac_bits: 12", "dac_bits: 12\nforce_resolution_N: 0.01"), "dac_bits"),
    (("dac_bits: 12", "dac_bits: 40"), "dac_bits"),
    (("name: Test", "name: Test\ncolour: red"), "colour"),
    (("  read_s: {basis: assumption, ref: test}", "  read_s: {basis: guess, ref: test}"), "sources.read_s"),
])
def test_bad_device_file_gives_one_line_error(tmp_path, edit, field):
    p = tmp_path / "bad.yaml"
    assert GOOD.count(edit[0]) == 1
    p.write_text(GOOD.replace(*edit))
    with pytest.raises(ValueError) as exc:
        load_device(p)
    msg = str(exc.value)
    assert "\n" not in msg and str(p) in msg and f"'{field}'" in msg and "expected" in msg


def test_good_file_loads_and_unknown_name_is_one_line(tmp_path):
    p = tmp_path / "good.yaml"
    p.write_text(GOOD)
    assert load_device(p).max_force_N == 3.0
    with pytest.raises(ValueError, match="unknown device") as exc:
        load_device("falcon")
    assert "\n" not in str(exc.value)


finite = st.floats(min_value=-1e12, max_value=1e12, allow_nan=False, allow_infinity=False)


@settings(max_examples=300, deadline=None)
@given(f=arrays(np.float64, 3, elements=finite), name=st.sampled_from(sorted(DEVICES)))
def test_clamp_single_vector(f, name):
    d = DEVICES[name]
    q, was = d.clamp(f)
    norm = math.sqrt(float(f @ f))
    # independent reference: scale to the limit, then per-axis quantization error below 2 LSB
    ref = f * min(1.0, d.max_force_N / norm) if norm > 0 else f
    assert float(np.linalg.norm(q)) <= d.max_force_N
    assert np.all(np.abs(q - ref) <= 2 * d.force_resolution_N + 1e-12)
    assert np.allclose(q / d.force_resolution_N, np.round(q / d.force_resolution_N), atol=1e-6)
    assert was == (norm > d.max_force_N)
    assert np.all(np.sign(q) * np.sign(f) >= 0)  # never flips a component


@settings(max_examples=100, deadline=None)
@given(f=arrays(np.float64, (7, 3), elements=finite), name=st.sampled_from(sorted(DEVICES)))
def test_clamp_batch_matches_single(f, name):
    d = DEVICES[name]
    q, was = d.clamp(f)
    assert np.all(np.linalg.norm(q, axis=1) <= d.max_force_N)
    for i in range(len(f)):
        qi, wi = d.clamp(f[i])
        assert np.array_equal(qi, q[i]) and wi == was[i]
        qr, wr = d.reaction(-f[i])                  # the loop's path: clamp of the negated coupling force
        assert np.array_equal(qr, q[i]) and wr == was[i]


def test_clamp_non_finite_gives_zero_and_flags():
    d = DEVICES["omni"]
    for bad in ([np.nan, 0, 0], [np.inf, 1, 1], [0, -np.inf, 0]):
        q, was = d.clamp(np.array(bad, dtype=float))
        assert np.array_equal(q, np.zeros(3)) and was
        q, was = d.reaction(np.array(bad, dtype=float))
        assert np.array_equal(q, np.zeros(3)) and was
    q, was = d.clamp(np.array([[np.nan, 0, 0], [1e9, 0, 0], [0.1, 0, 0]]))
    assert list(was) == [True, True, False] and q[1, 0] <= 3.3 and q[1, 0] > 3.3 - 2 * d.force_resolution_N


@settings(max_examples=100, deadline=None)
@given(p=arrays(np.float64, 3, elements=st.floats(-0.2, 0.2)))
def test_encoder_quantization_error_is_half_an_lsb(p):
    d = DEVICES["omni"]
    q = d.quantize_position(p)
    assert np.all(np.abs(q - p) <= d.encoder_resolution_m / 2 * (1 + 1e-9))


def test_workspace_check_uses_the_radius():
    d = DEVICES["touch"]  # 0.075 m
    pts = np.array([[0.0, 0.0, 0.074], [0.06, 0.05, 0.0], [0.0, 0.0, 0.0]])
    assert d.outside_workspace(pts, np.zeros(3)).tolist() == [False, True, False]
    assert d.outside_workspace(np.array([1.0, 1.0, 1.0]), np.ones(3)) == np.False_
