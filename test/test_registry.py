"""The model registry: specs, settings and their coercion, parameters declared from them."""

from __future__ import annotations

import math

import numpy as np
import pytest

from balancing_ros.models import MODELS, REGISTRY, ModelInputError, get_model
from balancing_ros.models.spec import Setting
from balancing_ros.service.model_service import ModelService, ModelSettings, settings_from_flat


def test_every_registered_model_is_served_and_declares_its_settings() -> None:
    assert tuple(REGISTRY) == MODELS
    for name, spec in REGISTRY.items():
        assert spec.name == name and spec.cases
        defaults = spec.defaults()
        assert {s.name for s in spec.settings} <= set(defaults)
        for setting in spec.settings:
            assert setting.coerce(setting.default) == setting.default, (name, setting.name)
        if spec.ready(defaults):  # the default model is get_model's
            model = spec.model(spec.cases[0])
            assert model.name == name
            assert model.fixed_parameters() == get_model(name).fixed_parameters()


def test_spec_models_equal_get_model_with_the_same_settings() -> None:
    apr20 = REGISTRY["apr20"].model(2, {"grid": 3, "params.m8": 6.0})
    direct = get_model("apr20", case=2, grid=3, params=apr20.params)
    designs = np.random.default_rng(0).uniform(apr20.lower_bounds, apr20.upper_bounds, (5, 12))
    np.testing.assert_array_equal(
        apr20.evaluate(designs).objectives, direct.evaluate(designs).objectives
    )
    assert apr20.params.m8 == 6.0 and apr20.params.d == 0.0  # d from case 2


@pytest.mark.parametrize(
    ("setting", "value", "expected"),
    [
        (Setting("x", "double", 1.0, ""), 2, 2.0),
        (Setting("x", "double_array", [], ""), [0, 1], [0.0, 1.0]),
        (Setting("x", "integer", 0, ""), 3, 3),
        (Setting("x", "string_array", [], ""), ("a", "b"), ["a", "b"]),
        (Setting("x", "bool", False, ""), True, True),
    ],
)
def test_settings_take_values_of_their_type(setting, value, expected) -> None:
    assert setting.coerce(value) == expected


@pytest.mark.parametrize(
    ("setting", "value", "fragment"),
    [
        (Setting("x", "double", 1.0, ""), "1", "must be a number"),
        (Setting("x", "double", 1.0, ""), True, "must be a number"),
        (Setting("x", "double", 1.0, "", low=0.0, high=2.0), 3.0, "must lie in"),
        (Setting("x", "double_array", [], ""), [1.0, "a"], "must be a number"),
        (Setting("x", "double_array", [], ""), 1.0, "must be a list"),
        (Setting("x", "integer", 0, ""), 1.5, "must be an integer"),
        (Setting("x", "integer", 0, ""), math.nan, "must be an integer"),
        (Setting("x", "string", "", ""), 3, "must be text"),
        (Setting("x", "string_array", [], ""), "ab", "must be a list"),
        (Setting("x", "bool", False, ""), 1, "true or false"),
    ],
)
def test_settings_refuse_values_of_another_type(setting, value, fragment) -> None:
    with pytest.raises(ModelInputError, match=fragment):
        setting.coerce(value)


def test_unknown_models_settings_and_cases_are_refused() -> None:
    with pytest.raises(ModelInputError, match="unknown model"):
        get_model("scara")
    with pytest.raises(ModelInputError, match="unknown apr20 settings"):
        REGISTRY["apr20"].model(1, {"springs": 3})
    with pytest.raises(ModelInputError, match="case_id"):
        REGISTRY["puma560"].model(4)


def test_flat_parameters_become_model_settings() -> None:
    flat = {"apr20.grid": 4, "puma560.step_deg": 10, "puma560.params.m3": 3, "other": 1}
    settings = settings_from_flat(flat)
    assert settings.of("apr20")["grid"] == 4
    assert settings.of("puma560")["step_deg"] == 10.0
    assert settings.of("puma560")["params.m3"] == 3.0
    with pytest.raises(ModelInputError, match=r"apr20\.grid must be an integer"):
        settings_from_flat({"apr20.grid": "fine"})


def test_a_model_without_its_input_is_not_built_until_a_request_names_it() -> None:
    service = ModelService()
    service.configure(ModelSettings())  # the urdf model has no URDF: nothing to check yet
    reply = service.evaluate("urdf", 0, 4, [0.1, 0.1, 1.0, 1.0])
    assert not reply.success and "not configured" in reply.message
    assert service.evaluate("puma560", 0, 4, [0.1, 0.1, 1.0, 1.0]).success
