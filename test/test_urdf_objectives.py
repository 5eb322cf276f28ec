"""The urdf model's compact objectives (pruned closed form, compiled and numpy) against the
closed form at every rest point and state (the computation they replaced)."""

from __future__ import annotations

import numpy as np
import pytest

from balancing_dev.urdf_models import puma_settings, ur5_model
from balancing_ros.models import get_model
from balancing_ros.models.grid import grid_support
from balancing_ros.models.urdf import UrdfModel, term_weights


def every_point_objectives(model: UrdfModel, designs: np.ndarray) -> np.ndarray:
    """The exact support over the root's grid at every (rest point, reduced state)."""
    q = model.design_quantities(designs)
    n_b = len(model.balanced_joints)
    states = np.einsum("st,rtdo->rsdo", term_weights(model.reduced_states), model._terms)
    loads = np.einsum("nd,rsdo->nors", q, states + model._k0[:, None])
    g_c = np.einsum("nd,rdo->nor", q, model._gc)[..., None]
    g_s = np.einsum("nd,rdo->nor", q, model._gs)[..., None]
    angles = np.radians(model.grids_deg[model._root])
    out = np.empty((len(q), model.n_objectives))
    for b in range(n_b):
        high = loads[:, b].max(axis=2) + grid_support(g_c[:, b, :, 0], g_s[:, b, :, 0], angles)
        low = grid_support(-g_c[:, b, :, 0], -g_s[:, b, :, 0], angles) - loads[:, b].min(axis=2)
        out[:, b] = np.maximum(high, low).max(axis=1)
    for b in range(n_b if model.reaction_forces else 0):
        axes = range(n_b + 3 * b, n_b + 3 * b + 3)
        along_c = sum(loads[:, i] * g_c[:, i] for i in axes)
        along_s = sum(loads[:, i] * g_s[:, i] for i in axes)
        squared = 2 * grid_support(along_c, along_s, angles)
        squared += sum(loads[:, i] ** 2 + g_c[:, i] ** 2 for i in axes)
        out[:, n_b + b] = np.sqrt(np.maximum(squared.reshape(len(q), -1).max(axis=1), 0.0))
    return out


MODELS = {
    "puma560 at 2 deg": lambda: get_model("urdf", **puma_settings(2.0)),
    "puma560, all phases": lambda: get_model(
        "urdf", **(puma_settings(10.0) | {"profile": "trapezoidal_phases"})
    ),
    "ur5 dynamic, 3 force axes": lambda: ur5_model(
        step_deg=20.0,
        max_speed=[1.5, 2.5],
        max_acceleration=[4.0, 8.0],
        reaction_forces=True,
        held={"wrist_1_joint": -1.2, "wrist_2_joint": 0.6},
    ),
    "ur5 statics with forces": lambda: ur5_model(step_deg=10.0, reaction_forces=True),
    "ur5 statics": lambda: ur5_model(step_deg=10.0),
}


@pytest.mark.parametrize("name", MODELS)
def test_compact_objectives_equal_the_closed_form_at_every_point(name):
    model = MODELS[name]()
    rng = np.random.default_rng(11)
    x = rng.uniform(model.lower_bounds, model.upper_bounds, (150, model.n_variables))
    x = np.vstack([x, model.lower_bounds, model.upper_bounds, 2 * model.upper_bounds])
    expected = every_point_objectives(model, x)
    compiled = model.evaluate(x).objectives
    model._kernel = None
    plain = model.evaluate(x).objectives
    np.testing.assert_allclose(compiled, expected, rtol=1e-12)
    np.testing.assert_allclose(plain, expected, rtol=1e-12)


def test_the_trapezoidal_states_of_two_joints_are_a_box_and_all_phases_are_not():
    """Two joints' sign states give max and min over states in closed form; the phases do not."""
    box = get_model("urdf", **puma_settings(20.0))
    assert box._mix.shape == (8, 4) and len(box._box) == 3
    phases = get_model("urdf", **(puma_settings(20.0) | {"profile": "trapezoidal_phases"}))
    assert len(phases._box) == 0 and phases._mix.shape[1] < len(phases.reduced_states)
