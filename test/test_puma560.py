"""PUMA-560 counterweight model: rigid-body check, Table 1 reproduction, vectorisation, inputs."""

from __future__ import annotations

import dataclasses
import importlib.util
import sys
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

from balancing_ros.models import ModelInputError, get_model
from balancing_ros.models.puma560 import (
    PUMA560Model,
    PUMA560Params,
    equivalent_states,
    joint_grid,
    joint_loads,
    load_magnitudes,
    velocity_states,
)
from balancing_ros.models.puma560_table1 import TABLE1, Table1Row, designs, printed_objectives

PARAMS = PUMA560Params()
LOWER, UPPER = PUMA560Model.lower_bounds, PUMA560Model.upper_bounds


def random_designs(n: int, seed: int) -> np.ndarray:
    return np.random.default_rng(seed).uniform(LOWER, UPPER, (n, 4))


def pinocchio_arm(design: np.ndarray, p: PUMA560Params) -> pin.Model:
    """The arm as a Pinocchio model: two revolute-z joints, counterweights as point bodies."""
    x1, x2, x3, x4 = design

    def body(mass: float, along: float, inertia: float = 0.0) -> pin.Inertia:
        return pin.Inertia(mass, np.array([along, 0.0, 0.0]), inertia * np.eye(3))

    model = pin.Model()
    model.gravity.linear = np.array([0.0, -p.g, 0.0])
    joint1 = model.addJoint(0, pin.JointModelRZ(), pin.SE3.Identity(), "joint1")
    model.appendBodyToJoint(joint1, body(p.m1, p.e1, p.j1) + body(x3, -x1), pin.SE3.Identity())
    placement2 = pin.SE3(np.eye(3), np.array([p.l1, 0.0, 0.0]))
    joint2 = model.addJoint(joint1, pin.JointModelRZ(), placement2, "joint2")
    link2 = body(p.m2, p.e2, p.j2) + body(p.m3, p.l2) + body(x4, -x2)
    model.appendBodyToJoint(joint2, link2, pin.SE3.Identity())
    return model


def brute_force_objectives(model: PUMA560Model, x: np.ndarray) -> np.ndarray:
    """Max |load| over every grid point and every state of the profile (no shortcut)."""
    pts = model.points
    loads = joint_loads(
        x,
        np.radians(pts[:, 0]),
        np.radians(pts[:, 1]),
        pts[:, 2:4],
        pts[:, 4:6],
        model.params,
        model.variant,
    )
    return np.abs(load_magnitudes(loads)).max(axis=1)


def chunked_brute_force(model: PUMA560Model, x: np.ndarray, chunk: int = 40_000) -> np.ndarray:
    """``brute_force_objectives`` over the grid's points in chunks (for the 1-degree grid)."""
    pts, best = model.points, np.zeros((len(x), 4))
    for start in range(0, len(pts), chunk):
        p = pts[start : start + chunk]
        loads = joint_loads(
            x, np.radians(p[:, 0]), np.radians(p[:, 1]), p[:, 2:4], p[:, 4:6], model.params,
            model.variant,
        )  # fmt: skip
        np.maximum(best, np.abs(load_magnitudes(loads)).max(axis=1), out=best)
    return best


def table_rows(predicate) -> tuple[Table1Row, ...]:
    return tuple(row for row in TABLE1 if predicate(row))


def relative_error(model: PUMA560Model, rows: tuple[Table1Row, ...]) -> np.ndarray:
    return model.evaluate(designs(rows)).objectives / printed_objectives(rows) - 1.0


@pytest.fixture(scope="module")
def fine_exact() -> PUMA560Model:
    return PUMA560Model(step_deg=1.0)


@pytest.fixture(scope="module")
def fine_koski() -> PUMA560Model:
    return PUMA560Model(step_deg=1.0, variant="koski1990")


# --- dynamics against a rigid-body library --------------------------------------------------


def test_torques_and_joint_forces_match_pinocchio_rnea():
    rng = np.random.default_rng(7)
    x = np.vstack([random_designs(12, 1), [[0.0, 0.0, 0.0, 0.0]], [[0.3, 0.25, 40.0, 20.0]]])
    m = 15
    theta = rng.uniform(-np.pi, np.pi, (m, 2))
    dq, ddq = rng.normal(0.0, 3.0, (m, 2)), rng.normal(0.0, 15.0, (m, 2))
    ours = joint_loads(x, theta[:, 0], theta[:, 1], dq, ddq, PARAMS)
    reference = np.empty_like(ours)
    for i, design in enumerate(x):
        model = pinocchio_arm(design, PARAMS)
        data = model.createData()
        for j in range(m):
            tau = pin.rnea(model, data, theta[j], dq[j], ddq[j])
            pin.forwardKinematics(model, data, theta[j])
            force1 = data.oMi[1].rotation @ data.f[1].linear
            force2 = data.oMi[2].rotation @ data.f[2].linear
            assert abs(force1[2]) + abs(force2[2]) < 1e-9 * np.abs(force1).max()
            reference[i, j] = [tau[0], tau[1], force1[0], force1[1], force2[0], force2[1]]
    for k in range(6):
        scale = np.abs(reference[..., k]).max()
        np.testing.assert_allclose(ours[..., k], reference[..., k], rtol=1e-9, atol=1e-9 * scale)


def test_variant_equals_exact_without_a_link2_counterweight_moment():
    x = random_designs(6, 2)
    x[:3, 3] = 0.0
    x[3:, 1] = 0.0
    exact = PUMA560Model(10.0).evaluate(x).objectives
    koski = PUMA560Model(10.0, variant="koski1990").evaluate(x).objectives
    np.testing.assert_allclose(koski, exact, rtol=1e-13)
    loaded = random_designs(4, 3)
    assert np.all(
        PUMA560Model(10.0, variant="koski1990").evaluate(loaded).objectives[:, 3]
        > PUMA560Model(10.0).evaluate(loaded).objectives[:, 3]
    )


def test_loads_are_mirror_symmetric():
    """Reflecting the arm in the vertical axis and reversing all rates keeps every magnitude."""
    rng = np.random.default_rng(4)
    x = random_designs(5, 5)
    t1, t2 = rng.uniform(-1, 4, 9), rng.uniform(-2.4, 2.4, 9)
    dq, ddq = rng.normal(0, 3, (9, 2)), rng.normal(0, 15, (9, 2))
    here = load_magnitudes(joint_loads(x, t1, t2, dq, ddq))
    mirrored = load_magnitudes(joint_loads(x, np.pi - t1, -t2, -dq, -ddq))
    np.testing.assert_allclose(mirrored[..., :2], -here[..., :2], rtol=1e-12, atol=1e-10)
    np.testing.assert_allclose(mirrored[..., 2:], here[..., 2:], rtol=1e-12)
    reversed_rates = load_magnitudes(joint_loads(x, t1, t2, -dq, ddq))
    np.testing.assert_allclose(reversed_rates, here, rtol=1e-12, atol=1e-10)


# --- closed-form max and symmetry shortcuts equal the brute-force max ---------------------------


@pytest.mark.parametrize("step", [20.0, 7.0, 45.0])
@pytest.mark.parametrize("variant", ["exact", "koski1990"])
@pytest.mark.parametrize("engine", ["numpy", "numba"])
def test_shortcuts_equal_brute_force_over_full_grid_and_states(step, variant, engine):
    model = PUMA560Model(step, variant=variant, engine=engine)
    outside = np.random.default_rng(12).uniform(-40.0, 40.0, (6, 4))  # negative masses too
    x = np.vstack([random_designs(25, 6), designs()[:4], outside])
    np.testing.assert_allclose(
        model.evaluate(x).objectives, brute_force_objectives(model, x), rtol=1e-12
    )


def test_one_degree_grid_equals_brute_force(fine_exact, fine_koski):
    """The pruned closed-form max (exact support only where a bound can reach the row max)
    against every grid point and state of the 1-degree grid."""
    rng = np.random.default_rng(21)
    x = np.vstack(
        [random_designs(8, 22), designs()[::5], [LOWER, UPPER], rng.uniform(-40.0, 40.0, (2, 4))]
    )
    for model in (fine_exact, fine_koski):
        np.testing.assert_allclose(
            model.evaluate(x).objectives, chunked_brute_force(model, x), rtol=1e-12
        )


def test_numba_and_numpy_engines_agree_on_the_one_degree_grid(fine_exact):
    numpy_engine = PUMA560Model(step_deg=1.0, engine="numpy")
    assert fine_exact.engine == "numba" and numpy_engine.engine == "numpy"
    rng = np.random.default_rng(25)
    x = np.vstack([random_designs(500, 26), rng.normal(0.0, 30.0, (20, 4)), [LOWER, UPPER]])
    np.testing.assert_allclose(
        fine_exact.evaluate(x).objectives, numpy_engine.evaluate(x).objectives, rtol=1e-12
    )


def test_large_population_equals_brute_force():
    model = PUMA560Model(10.0)
    x = np.vstack([random_designs(1000, 23), np.random.default_rng(24).normal(0, 30, (50, 4))])
    expected = np.vstack(
        [brute_force_objectives(model, x[i : i + 100]) for i in range(0, 1050, 100)]
    )
    np.testing.assert_allclose(model.evaluate(x).objectives, expected, rtol=1e-12)


def test_state_reduction_counts_and_phases_profile():
    corners = velocity_states("trapezoidal", PARAMS)
    assert corners.shape == (16, 4)
    assert len(equivalent_states(corners, mirror=False)) == 8
    assert len(equivalent_states(corners, mirror=True)) == 4
    assert PUMA560Model(20.0).mirror_symmetric and not PUMA560Model(7.0).mirror_symmetric
    phases = PUMA560Model(20.0, profile="trapezoidal_phases")
    assert phases.states.shape == (81, 4)
    x = np.vstack([random_designs(10, 8), designs()])
    np.testing.assert_allclose(
        phases.evaluate(x).objectives, brute_force_objectives(phases, x), rtol=1e-12
    )
    # adding the zero-speed and zero-acceleration phases changes no maximum (observed)
    np.testing.assert_allclose(
        phases.evaluate(x).objectives, PUMA560Model(20.0).evaluate(x).objectives, rtol=1e-12
    )


def test_population_equals_one_design_at_a_time_and_loads_agree():
    model = PUMA560Model(20.0)
    x = random_designs(9, 9)
    together = model.evaluate(x, return_loads=True)
    for i in range(len(x)):
        alone = model.evaluate(x[i])
        np.testing.assert_allclose(alone.objectives[0], together.objectives[i], rtol=1e-14)
    assert together.loads.shape == (9, 14 * 15 * 16, 4)
    assert model.n_points == together.loads.shape[1] == len(model.points)
    np.testing.assert_allclose(np.abs(together.loads).max(axis=1), together.objectives, rtol=1e-12)


def test_chunked_population_equals_unchunked(monkeypatch):
    model = PUMA560Model(20.0)
    x = random_designs(50, 10)
    whole = model.evaluate(x).objectives
    monkeypatch.setattr("balancing_ros.models.puma560._CHUNK_BYTES", 1.0)
    np.testing.assert_allclose(model.evaluate(x).objectives, whole, rtol=1e-14)


# --- Table 1 of the paper ------------------------------------------------------------------------


def test_table1_fixture_shape_and_miscopied_row():
    assert len(TABLE1) == 30
    assert [row.source for row in TABLE1] == ["koski", "ga"] * 15
    assert sum(row.is_single_objective for row in TABLE1) == 8
    (miscopied,) = table_rows(lambda row: bool(row.note))
    twin = TABLE1[TABLE1.index(miscopied) + 1]
    assert miscopied.x == twin.x and miscopied.f != twin.f
    assert all(np.all((row.x >= LOWER) & (row.x <= UPPER)) for row in TABLE1)


def test_rows_without_link2_counterweight_reproduce_table1(fine_exact):
    rows = table_rows(lambda row: row.x[3] <= 0.002)
    assert len(rows) == 4
    assert np.abs(relative_error(fine_exact, rows)).max() < 5e-4


def test_large_link2_counterweight_rows_come_out_low_in_exact_physics(fine_exact):
    rows = table_rows(lambda row: row.x[3] >= 3.0 and not row.note)
    error = relative_error(fine_exact, rows)
    assert len(rows) == 11
    assert np.all(error < -0.05)
    assert error.min() < -0.30


def test_koski1990_variant_reproduces_joint_forces_of_all_rows(fine_koski):
    rows = table_rows(lambda row: not row.note)
    error = relative_error(fine_koski, rows)
    assert np.abs(error[:, 2:]).max() < 4e-3
    ga = np.array([row.source == "ga" for row in rows])
    assert np.abs(error[ga, :2]).max() < 0.06
    assert np.abs(error[~ga, 1]).max() > 0.10  # f2 of the Koski rows stays unexplained


def test_miscopied_row_matches_neither_its_printed_values(fine_exact, fine_koski):
    (row,) = table_rows(lambda row: bool(row.note))
    for model in (fine_exact, fine_koski):
        assert np.abs(relative_error(model, (row,))).max() > 0.15


def test_coarse_grid_lies_below_fine_grid():
    x = designs()
    coarse = PUMA560Model(20.0).evaluate(x).objectives
    fine = PUMA560Model(1.0).evaluate(x).objectives
    gap = 1.0 - coarse / fine
    assert np.all(gap >= 0.0) and gap.max() < 0.008 and gap.max() > 0.005


def test_fine_grid_is_fast_for_a_handful_of_designs():
    import time

    start = time.perf_counter()
    model = PUMA560Model(1.0)
    model.evaluate(random_designs(8, 11))
    assert time.perf_counter() - start < 2.0


# --- grid, settings and inputs ---------------------------------------------------------------


def test_grid_includes_both_limits():
    np.testing.assert_allclose(joint_grid(-40.0, 220.0, 20.0), np.arange(-40.0, 221.0, 20.0))
    grid = joint_grid(-140.0, 140.0, 60.0)
    np.testing.assert_allclose(grid, [-140.0, -80.0, -20.0, 40.0, 100.0, 140.0])
    assert len(joint_grid(-40.0, 220.0, 1.0)) == 261
    assert len(joint_grid(0.0, 10.0, 100.0)) == 2
    model = PUMA560Model(1.0)
    assert model.n_points == 261 * 281 * 16


@pytest.mark.parametrize(
    "settings",
    [
        {"step_deg": 0.0},
        {"step_deg": -5.0},
        {"step_deg": float("nan")},
        {"step_deg": "fine"},
        {"profile": "sinusoidal"},
        {"variant": "koski"},
        {"engine": "fortran"},
        {"params": {"m1": 17.0}},
        {"params": dataclasses.replace(PARAMS, theta1_max_deg=400.0)},
        lambda: {"params": dataclasses.replace(PARAMS, e2=float("inf"))},
        lambda: {"params": dataclasses.replace(PARAMS, m3=-2.0)},
        lambda: {"params": dataclasses.replace(PARAMS, l2=0.0)},
    ],
)
def test_invalid_settings_are_rejected(settings):
    with pytest.raises(ModelInputError):
        PUMA560Model(**(settings() if callable(settings) else settings))


@pytest.mark.parametrize(
    "bad", [np.zeros((3, 3)), np.zeros((0, 4)), [[0.1, 0.1, np.nan, 1.0]], "x", [[1, 2], [3]]]
)
def test_invalid_designs_are_rejected(bad):
    with pytest.raises(ModelInputError):
        PUMA560Model().evaluate(bad)


def test_bounds_violation_and_metadata():
    model = get_model("puma560", step_deg=20.0)
    assert isinstance(model, PUMA560Model)
    inside = model.evaluate(designs()).violations
    np.testing.assert_array_equal(inside, 0.0)
    outside = model.evaluate([[0.25, -0.1, 35.0, 16.0]]).violations
    np.testing.assert_allclose(outside, [0.05 + 0.1 + 1.0])
    assert model.n_variables == 4 and model.n_objectives == 4
    assert model.load_names == ("M1", "M2", "R1", "R2")
    assert model.fixed_parameters()["j1"] == 0.2619
    no_payload = PUMA560Model(params=dataclasses.replace(PARAMS, m3=0.0))
    assert no_payload.fixed_parameters()["m3"] == 0.0
    bare = np.zeros((1, 4))
    assert np.all(no_payload.evaluate(bare).objectives < model.evaluate(bare).objectives)


def test_committed_table1_docs_are_what_the_script_writes(monkeypatch):
    root = Path(__file__).resolve().parents[1]
    spec = importlib.util.spec_from_file_location(
        "puma560_table1_compare", root / "bench" / "puma560_table1_compare.py"
    )
    script = importlib.util.module_from_spec(spec)
    monkeypatch.setitem(sys.modules, spec.name, script)
    spec.loader.exec_module(script)
    comparison = script.compare()
    assert comparison.phases_equal
    assert (root / "docs" / script.TABLE_NAME).read_text() == script.render_table(comparison)
    assert (root / "docs" / script.MODEL_NAME).read_text() == script.render_model(comparison)
