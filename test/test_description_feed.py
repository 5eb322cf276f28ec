"""A model fed from a topic keeps its last good text: the model service without DDS."""

from __future__ import annotations

import numpy as np
import pytest

from balancing_dev.urdf_texts import (
    LOOP,
    NAN_MASS,
    SECOND_PARENT,
    UR5,
    UR5_DESIGNS,
    UR5_PARAMETERS,
    forearm,
)
from balancing_ros.models import ModelInputError, get_model
from balancing_ros.models.urdf import settings_from_parameters
from balancing_ros.service.model_service import ModelService, settings_from_flat

TOPIC = {"urdf.description_topic": "/robot_description"}


def fed_service() -> ModelService:
    flat = {f"urdf.{key}": value for key, value in UR5_PARAMETERS.items()}
    return ModelService(settings_from_flat(flat | TOPIC))


def objectives(service: ModelService) -> np.ndarray:
    designs = np.array(UR5_DESIGNS)
    reply = service.evaluate("urdf", 0, designs.shape[1], designs.ravel())
    assert reply.success, reply.message
    return np.reshape(reply.objectives, (len(designs), -1))


def local(xml: str) -> np.ndarray:
    model = get_model("urdf", description=xml, **settings_from_parameters(UR5_PARAMETERS))
    return model.evaluate(np.array(UR5_DESIGNS)).objectives


@pytest.mark.parametrize(
    ("bad", "fragment"),
    [(LOOP, "form a loop"), (SECOND_PARENT, "2 parents"), (NAN_MASS, "finite number")],
    ids=["loop", "second parent", "nan mass"],
)
def test_a_bad_text_is_refused_and_the_last_good_one_stays(bad: str, fragment: str) -> None:
    service = fed_service()
    service.feed("urdf", UR5)
    before, served = objectives(service), service.settings_hash("urdf", 0)
    np.testing.assert_allclose(before, local(UR5), rtol=1e-12)
    with pytest.raises(ModelInputError, match=fragment):
        service.feed("urdf", bad)
    np.testing.assert_array_equal(objectives(service), before)
    assert service.settings_hash("urdf", 0) == served
    heavier = forearm(mass="3.0")
    service.feed("urdf", heavier)  # a good text replaces the good one
    np.testing.assert_allclose(objectives(service), local(heavier), rtol=1e-12)
    assert not np.allclose(objectives(service), before)


def test_without_a_good_text_the_requests_give_the_reason() -> None:
    service = fed_service()
    assert "nothing has arrived yet" in service.evaluate("urdf", 0, 4, UR5_DESIGNS[0]).message
    with pytest.raises(ModelInputError, match="form a loop"):
        service.feed("urdf", LOOP)
    reply = service.evaluate("urdf", 0, 4, UR5_DESIGNS[0])
    assert not reply.success and "form a loop" in reply.message
    with pytest.raises(ModelInputError, match="2 parents"):
        service.feed("urdf", SECOND_PARENT)
    assert "2 parents" in service.evaluate("urdf", 0, 4, UR5_DESIGNS[0]).message
    service.feed("urdf", UR5)
    np.testing.assert_allclose(objectives(service), local(UR5), rtol=1e-12)
    assert service.evaluate("puma560", 0, 4, [0.1, 0.1, 5.0, 3.0]).success
