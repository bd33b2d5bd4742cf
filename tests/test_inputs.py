"""Bad input is refused with an error that names the parameter and its allowed range."""

import math

import numpy as np
import pytest

import fullcar_mj as fc
from fullcar_mj import ParameterError
from fullcar_mj.model import build_model, max_frequency


@pytest.mark.parametrize("field, value, allowed", [
    ("m_s", -1.0, "(0, 1e+06]"), ("m_s", 0.0, "(0, 1e+06]"), ("I_phi", 0.0, "(0, 1e+07]"), ("m_uf", -59.0, "(0, "),
    ("k_sf", 0.0, "(0, 1e+10]"), ("k_tr", -1.0, "(0, "), ("n_sf", 0.5, "[1, 3]"), ("n_tf", 3.5, "[1, 3]"),
    ("c_up", -1.0, "[0, 1e+08]"), ("a", 0.0, "(0, 100]"), ("g", -9.81, "(0, "),
    ("m_s", math.nan, "(0, "), ("k_sr", math.inf, "(0, "), ("s", "wide", "(0, "), ("b", None, "(0, "),
    ("m_s", 1e300, "(0, 1e+06]"), ("k_sf", "40000", "a number is required"),
])
def test_bad_vehicle_parameters_name_the_field_and_range(field, value, allowed):
    with pytest.raises(ParameterError) as e:
        fc.Params(**{field: value})
    assert e.value.name == field and allowed in str(e.value)


def test_inertia_must_be_physical_for_mujoco():
    with pytest.raises(ParameterError, match="I_phi"):
        fc.Params(I_phi=5000.0, I_th=2000.0)


@pytest.mark.parametrize("field, value, allowed", [
    ("f", 0.0, "(0, 100]"), ("f", -3.2, "(0, 100]"), ("A", -0.1, "[0, 1]"), ("alpha", math.nan, "finite"),
    ("beta", "x", "finite"), ("alpha", 1e300, "[-360, 360]"), ("psi0", 1e300, "finite"),
])
def test_bad_road_parameters_name_the_field_and_range(field, value, allowed):
    with pytest.raises(ParameterError) as e:
        fc.Road(**{field: value})
    assert e.value.name == field and allowed in str(e.value)


def test_unknown_parameter_names_are_refused():
    with pytest.raises(ParameterError, match="one of m_s"):
        fc.Params().replace(mass=1.0)
    with pytest.raises(ParameterError, match="one of A"):
        fc.Road().replace(gamma=1.0)


def test_numbers_are_required_not_text():
    # the command lines convert their text; the Python API takes numbers (numpy scalars too)
    assert fc.Params(m_s=np.float32(1600)).m_s == 1600.0 and fc.Params(m_s=1600).m_s == 1600.0
    for bad in ("1600", b"1600", True):
        with pytest.raises(ParameterError, match="m_s.*a number is required"):
            fc.Params(m_s=bad)


def test_too_few_steps_per_period_are_refused_with_the_minimum():
    # the fastest mode (a wheel hop, ~83 rad/s) sets the minimum: omega_max dt <= 0.5
    n_min = math.ceil(fc.Road().period * max_frequency(fc.Params()) / 0.5)
    assert 16 < n_min < 128
    with pytest.raises(ParameterError, match=rf"steps_per_period.*>= {n_min} at f = 3.2 Hz"):
        build_model(steps_per_period=n_min - 1)
    build_model(steps_per_period=n_min)
    slow = fc.Road(f=0.05)
    n_min = math.ceil(slow.period * max_frequency(fc.Params()) / 0.5)
    with pytest.raises(ParameterError, match=rf">= {n_min} at f = 0.05 Hz"):
        build_model(road=slow)
    build_model(road=slow, steps_per_period=n_min)
    with pytest.raises(ParameterError, match="timestep"):
        build_model(timestep=0.05)


def test_unreadable_or_foreign_model_files_are_refused(tmp_path):
    with pytest.raises(ParameterError, match="model.*no such file"):
        build_model(model_path=tmp_path / "missing.xml")
    broken = tmp_path / "broken.xml"
    broken.write_text("<mujoco><worldbody><body></mujoco>")
    with pytest.raises(ParameterError, match="model.*readable MJCF"):
        build_model(model_path=broken)
    foreign = tmp_path / "foreign.xml"
    foreign.write_text("<mujoco><worldbody><body><joint/><geom size='1'/></body></worldbody></mujoco>")
    with pytest.raises(ParameterError, match="fullcar layout"):
        build_model(model_path=foreign)


def test_a_modified_model_file_gives_the_defaults(tmp_path):
    """The MJCF is the single source of the defaults: edit a copy, and Params follow it."""
    text = fc.MODEL_PATH.read_text().replace('mass="1500"', 'mass="1700"')
    path = tmp_path / "heavier.xml"
    path.write_text(text)
    assert fc.Params.from_model(path).m_s == 1700.0
    assert fc.Params().m_s == 1500.0
    tr = fc.simulate(fc.Params.from_model(path), fc.Road(A=0.0), duration=1.0, model_path=path)
    assert np.abs(tr.q).max() < 1e-9


def test_simulation_arguments_are_checked():
    with pytest.raises(ParameterError, match="exactly one"):
        fc.simulate(duration=1.0, periods=3)
    with pytest.raises(ParameterError, match="q0"):
        fc.simulate(periods=1, q0=[0.0] * 6)
    with pytest.raises(ParameterError, match="keep"):
        fc.strobe(fc.Params(), fc.Road(), periods=5, keep=6)
    with pytest.raises(ParameterError, match="kinematics"):
        fc.simulate(periods=1, kinematics="exact")
