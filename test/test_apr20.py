"""APR 20 spring-balancing model: exact statics, published designs, validation, vectorisation.

The physics checks do not trust the model's own algebra:
- virtual work: the forces equal J^-T grad V of the potential energy V (issue 3), with grad V
  and J taken by complex-step differentiation;
- a literal, scalar transcription of the corrected eqs. (6)-(24) (``reference_point`` below,
  written with atan2 and per-point trigonometry as printed, unlike the model's vectorised
  rewrite) gives the same forces and deflections for random and published designs;
- perfect balance: scipy least_squares drives fav below 1e-6 N within the Table 1 bounds, and
  the closed-form zero-free-length design gives F = 0 on a fine grid.
"""

from __future__ import annotations

import importlib.util
import math
import warnings
from pathlib import Path

import numpy as np
import pytest
from scipy.optimize import least_squares

from balancing_ros.models import get_model
from balancing_ros.models.apr20 import (
    CASES,
    LOWER_BOUNDS,
    PUBLISHED_DESIGNS,
    UPPER_BOUNDS,
    VARIABLE_NAMES,
    APR20Model,
    APR20Params,
    angles_to_point,
    average_force,
    forces,
    point_to_angles,
    potential_energy,
    workspace_points,
    zero_free_length_design,
)
from balancing_ros.models.base import BalancingModel, ModelInputError

SPAN = UPPER_BOUNDS - LOWER_BOUNDS
CORNERS = [(0.115, -0.025), (0.295, -0.025), (0.115, 0.155), (0.295, 0.155)]


def random_designs(rng: np.random.Generator, n: int) -> np.ndarray:
    return LOWER_BOUNDS + SPAN * rng.random((n, len(VARIABLE_NAMES)))


# ---------------------------------------------------------------- literal scalar reference


def reference_point(x: tuple[float, ...], px: float, py: float, case: int):
    """Eqs. (5)-(24) as reconstructed in issue 3, literally, for one design at one point C.

    Returns (Fx, Fy, delta1, delta2). Paper's values (section 3), a = l6 (eqs. 8-9 as printed).
    """
    k1, l01, lx1, ly1, phi10, k2, l02, lx2, ly2, phi20, e1, e2 = x
    d, m7 = {1: (0.2225, 97.43), 2: (0.0, 97.43), 3: (0.12236, 87.43)}[case]
    g = 9.81
    G5, G6, G7, G8 = 57.0 * g, 1.0 * g, m7 * g, 5.16 * g
    a = b = l6 = 0.18
    l5, l8, c, p, q, tm1, tm2 = 1.098, 0.918, 0.458, 0.5, 0.105, 0.15, 0.1
    r = math.sqrt(px * px + py * py)
    phi2 = 2 * math.asin(r / (2 * a))  # (8)
    phi1 = math.pi / 2 + phi2 / 2 - math.asin(py / r)  # (9)
    cv, sf1, sf2 = math.cos(phi1 - phi2), math.sin(phi1), math.sin(phi2)  # (10)-(12)
    sv, cf1 = math.sin(phi1 - phi2), math.cos(phi1)  # (13)-(14)
    b1 = e1 * math.cos(phi1 + phi10) - lx1  # (16)
    b2 = -e1 * math.sin(phi1 + phi10) + ly1  # (17), sign corrected
    beta1 = math.atan2(b1, b2)  # (18)
    l1T = math.sqrt(lx1**2 + ly1**2) + tm1  # (23)
    delta1 = l01 - (l1T - math.sqrt(b1**2 + b2**2))
    M5P = -k1 * delta1 * e1 * math.sin(beta1 + math.pi / 2 - phi1 - phi10)  # (15)
    chi = 3 * math.pi / 2 - phi20 - phi1 + phi2
    a1 = e2 * math.cos(chi) + ly2  # (20)
    a2 = e2 * math.sin(chi) + lx2  # (21)
    beta2 = math.atan2(a2, a1)  # (22)
    l2T = math.sqrt((e2 + ly2) ** 2 + lx2**2) + tm2  # (24), repaired
    delta2 = l02 - (l2T - math.sqrt(a1**2 + a2**2))
    M7P = k2 * delta2 * e2 * math.sin(chi - beta2)  # (19), sign corrected
    K5 = G5 * p / a + G6 + l5 * G7 / a + l5 * G8 * c / (a * l8)
    K7 = G6 * q / l6 + G7 * d / b
    H = G8 * c / l8
    Fx = (cf1 * cv * (K5 - K7 - H) + cv * M5P / a + cf1 * M7P / b) / sf2  # (6)
    Fy = (cf1 * sv * (H - K5) - sv * M5P / a + sf1 * cv * K7 - sf1 * M7P / b) / sf2 + G8  # (7)
    return Fx, Fy, delta1, delta2


def reference_fav(x, case: int, points=CORNERS) -> float:
    return sum(math.hypot(*reference_point(x, px, py, case)[:2]) for px, py in points) / len(points)


# ---------------------------------------------------------------- virtual work


def virtual_work_forces(designs, phi1, phi2, params, case):
    """J^-T grad V at each (design, point): complex-step derivatives of V and of C(phi1, phi2).

    Plain central differences cannot meet 1e-8 of |F| here (measured: about 7e-8 at h = 1e-6,
    2e-8 with one Richardson step; V is steep where a spring is short), complex step is exact to
    rounding.
    """
    h = 1e-30
    dV1 = potential_energy(designs, phi1 + 1j * h, phi2, params, case).imag / h
    dV2 = potential_energy(designs, phi1, phi2 + 1j * h, params, case).imag / h
    dC1 = angles_to_point(phi1 + 1j * h, phi2, params).imag / h  # (p, 2)
    dC2 = angles_to_point(phi1, phi2 + 1j * h, params).imag / h
    # J = [dC/dphi1, dC/dphi2]; J^T F = grad V for each point
    J = np.stack((dC1, dC2), axis=-1)  # (p, 2 coords, 2 angles)
    JT = np.transpose(J, (0, 2, 1))  # (p, 2 angles, 2 coords)
    grad = np.stack((dV1, dV2), axis=-1)  # (n, p, 2)
    return np.linalg.solve(JT[None, :, :, :], grad[..., None])[..., 0]


def assert_virtual_work(model: APR20Model, designs: np.ndarray) -> None:
    F, _ = model.forces(designs)
    Fvw = virtual_work_forces(designs, model.phi1, model.phi2, model.params, model.case)
    tol = np.maximum(1e-5, 1e-8 * np.linalg.norm(F, axis=-1))
    err = np.abs(F - Fvw).max(axis=-1)
    worst = np.unravel_index(np.argmax(err / tol), err.shape)
    assert np.all(err <= tol), (
        f"virtual work mismatch {err[worst]} N > {tol[worst]} N at design {worst[0]}, "
        f"point {worst[1]}"
    )


@pytest.mark.parametrize("case", [1, 2, 3])
def test_forces_equal_virtual_work_forces(case):
    rng = np.random.default_rng(100 + case)
    model = APR20Model(case=case, grid=7)
    assert_virtual_work(model, random_designs(rng, 200))


def test_virtual_work_holds_for_other_robots():
    # a != l6 (general kinematics), other masses, own d and m7; b = l6 and l8 = l5 - a kept
    params = APR20Params(
        a=0.2, l6=0.17, b=0.17, l5=1.2, l8=1.0, m5=40.0, m6=2.0, m7=60.0, m8=3.0, d=0.1, c=0.4,
        p=0.45, q=0.09, g=9.80665, x_min=0.1, x_max=0.3, y_min=-0.05, y_max=0.15,
    )  # fmt: skip
    model = APR20Model(case=2, grid=5, params=params)
    assert model.params.d == 0.1 and model.params.m7 == 60.0
    assert_virtual_work(model, random_designs(np.random.default_rng(7), 100))


def test_published_designs_obey_virtual_work():
    for case in (1, 2, 3):
        designs = np.array([x for c, _, x, _ in PUBLISHED_DESIGNS if c == case])
        assert_virtual_work(APR20Model(case=case, grid=5), designs)


# ---------------------------------------------------------------- kinematics


def test_point_angle_conversion_round_trip_and_paper_formula():
    pts = workspace_points(9)
    phi1, phi2 = point_to_angles(pts)
    np.testing.assert_allclose(angles_to_point(phi1, phi2), pts, rtol=0, atol=1e-15)
    r = np.hypot(pts[:, 0], pts[:, 1])
    np.testing.assert_allclose(phi2, 2 * np.arcsin(r / 0.36), rtol=0, atol=1e-14)  # eq. (8)
    np.testing.assert_allclose(
        phi1, np.pi / 2 + phi2 / 2 - np.arcsin(pts[:, 1] / r), rtol=0, atol=1e-14
    )  # eq. (9)
    params = APR20Params(a=0.25, l8=1.098 - 0.25)  # a != l6
    p1, p2 = point_to_angles(pts, params)
    np.testing.assert_allclose(angles_to_point(p1, p2, params), pts, rtol=0, atol=1e-15)
    assert np.all((p2 > 0) & (p2 < np.pi))


def test_workspace_points():
    np.testing.assert_array_equal(workspace_points(), np.array(CORNERS))
    np.testing.assert_array_equal(workspace_points(2), np.array(CORNERS))
    g = workspace_points(21)
    assert g.shape == (441, 2)
    assert g[:, 0].min() == 0.115 and g[:, 0].max() == 0.295
    assert g[:, 1].min() == -0.025 and g[:, 1].max() == 0.155


# ---------------------------------------------------------------- literal reference


@pytest.mark.parametrize("case", [1, 2, 3])
def test_model_matches_literal_transcription(case):
    rng = np.random.default_rng(case)
    designs = random_designs(rng, 30)
    pts = rng.uniform((0.115, -0.025), (0.295, 0.155), size=(6, 2))
    F, defl = forces(designs, pts, case=case)
    ref = np.array([[reference_point(x, px, py, case) for px, py in pts] for x in designs])
    scale = np.linalg.norm(ref[..., :2], axis=-1, keepdims=True)
    err = np.abs(F - ref[..., :2])
    assert np.all(err <= 1e-12 * scale + 1e-9), err.max()
    np.testing.assert_allclose(defl, ref[..., 2:], rtol=0, atol=1e-14)
    fav = average_force(designs, pts, case=case)
    np.testing.assert_allclose(fav, scale[..., 0].mean(axis=1), rtol=1e-12)


def test_collapsed_spring_uses_the_printed_atan2_convention():
    # place V1 exactly where T is at the first corner, so that b1 = b2 = 0 in floating point
    model = APR20Model(case=1)
    x = np.array(PUBLISHED_DESIGNS[1][2])
    # the same floating-point operations as the model's core, so that b1 and b2 are exactly 0
    cf1, sf1 = model._terms.cf1[0, 0], model._terms.sf1[0, 0]
    c10, s10 = np.cos(x[4:5])[0], np.sin(x[4:5])[0]
    e1 = x[10]
    x[2] = cf1 * (e1 * c10) - sf1 * (e1 * s10)  # lx1 = e1 cos psi1
    x[3] = sf1 * (e1 * c10) + cf1 * (e1 * s10)  # ly1 = e1 sin psi1
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        F, defl = model.forces(x)
    assert np.all(np.isfinite(F))
    # atan2(0, 0) = 0: M5P = -k1 delta1 e1 sin(pi/2 - psi1); compare with the literal reference
    # evaluated at a V1 slightly off the collapse along the direction beta1 = 0 (b1 = 0, b2 > 0)
    near = x.copy()
    near[3] += 1e-9
    ref = reference_point(tuple(near), *CORNERS[0], 1)
    np.testing.assert_allclose(F[0, 0], ref[:2], rtol=1e-6)
    assert defl[0, 0, 0] == pytest.approx(x[1] - (math.hypot(x[2], x[3]) + 0.15), abs=1e-15)


# ---------------------------------------------------------------- published designs

# Bounds expected from Table 1 alone: the TLBO column has ly1 = 0.0158 in case 1 (lower bound
# 0.035) and phi20 = 2.717 in case 3 (lower bound 2.7925); every other design is inside.
OUT_OF_BOUNDS = {
    (1, "TLBO"): ("ly1", 0.035 - 0.015795403),
    (3, "TLBO"): ("phi20", 2.7925 - 2.717442461),
}


def test_published_designs_in_the_model():
    for case, method, x, printed in PUBLISHED_DESIGNS:
        model = APR20Model(case=case, constraints="none")
        fav = model.evaluate(x).objectives[0, 0]
        assert fav == pytest.approx(reference_fav(x, case), rel=1e-12)
        ratio = fav / printed
        if method in ("Segla", "DE"):
            # issue 3: "between 0.1 and 7 times the printed values" (measured 0.086 to 6.96)
            assert 0.08 < ratio < 7.0, (case, method, ratio)
        else:
            assert ratio > 30.0, (case, method, ratio)  # TLBO: far off
        bv = model.evaluate(x).violations[0]
        if (case, method) in OUT_OF_BOUNDS:
            name, amount = OUT_OF_BOUNDS[(case, method)]
            assert bv == pytest.approx(amount, rel=1e-9)
            i = VARIABLE_NAMES.index(name)
            assert x[i] < LOWER_BOUNDS[i]
        else:
            assert bv == 0.0, (case, method)


def test_published_deflection_violations_match_reference():
    for case, method, x, _ in PUBLISHED_DESIGNS:
        model = APR20Model(case=case)
        violation = model.evaluate(x).violations[0] - model.bounds_violation(np.array([x]))[0]
        expected = 0.0
        for px, py in CORNERS:
            _, _, d1, d2 = reference_point(x, px, py, case)
            expected += max(-d1, 0, d1 - 0.15) + max(-d2, 0, d2 - 0.1)
        assert violation == pytest.approx(expected, abs=1e-12), (case, method)
    # only case 2 DE keeps both springs within 0 <= delta_i <= tm_i at the 4 corners
    feasible = [
        (c, m)
        for c, m, x, _ in PUBLISHED_DESIGNS
        if APR20Model(case=c).evaluate(x).violations[0] == 0
    ]
    assert feasible == [(2, "DE")]


# Regression fixture: guards the documented table docs/apr20_published.md (fav at the 4 corners,
# N). It is the model's own output; the physics is proven by the tests above, not by this.
PUBLISHED_FAV = {
    (1, "Segla"): 12.3234918285, (1, "DE"): 74.1886567329, (1, "TLBO"): 3607.56794271,
    (2, "Segla"): 3.07455418015, (2, "DE"): 62.1966216635, (2, "TLBO"): 573.054693902,
    (3, "Segla"): 16.8433596080, (3, "DE"): 83.4251392089, (3, "TLBO"): 472.692260551,
}  # fmt: skip


def test_published_fav_regression():
    for case, method, x, _ in PUBLISHED_DESIGNS:
        fav = APR20Model(case=case).evaluate(x).objectives[0, 0]
        assert fav == pytest.approx(PUBLISHED_FAV[(case, method)], rel=1e-9), (case, method)


def test_documented_table_is_what_the_script_writes():
    root = Path(__file__).resolve().parents[1]
    spec = importlib.util.spec_from_file_location(
        "apr20_published_designs", root / "bench" / "apr20_published_designs.py"
    )
    script = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(script)
    text = (root / "docs" / "apr20_published.md").read_text()
    assert text == script.render(), "docs/apr20_published.md is stale: rerun the script"
    for record in script.rows():
        assert record["fav"] == pytest.approx(PUBLISHED_FAV[(record["case"], record["method"])])


# ---------------------------------------------------------------- perfect balance


@pytest.mark.parametrize("case", [1, 2, 3])
def test_perfect_balance_reached_by_least_squares(case):
    model = APR20Model(case=case)

    def residuals(u):
        F, _ = model.forces(LOWER_BOUNDS + u * SPAN)
        return F.ravel()

    sol = least_squares(residuals, np.full(12, 0.5), bounds=(0.0, 1.0), xtol=1e-15,
                        ftol=1e-15, gtol=1e-15, max_nfev=500)  # fmt: skip
    x = LOWER_BOUNDS + sol.x * SPAN
    x = np.clip(x, LOWER_BOUNDS, UPPER_BOUNDS)
    ev = APR20Model(case=case, constraints="none").evaluate(x)
    assert ev.violations[0] == 0.0
    assert ev.objectives[0, 0] < 1e-6
    assert reference_fav(tuple(x), case) < 1e-6


@pytest.mark.parametrize("case", [1, 2, 3])
def test_zero_free_length_design_balances_the_whole_workspace(case):
    x = zero_free_length_design(case)
    model = APR20Model(case=case, grid=21)
    ev = model.evaluate(x, return_loads=True)
    assert ev.violations[0] == 0.0  # inside Table 1 and 0 <= delta_i <= tm_i everywhere
    assert np.abs(ev.loads).max() < 1e-9
    assert reference_fav(tuple(x), case, points=model.points) < 1e-9


# ---------------------------------------------------------------- validation


def test_bad_designs_raise():
    model = APR20Model()
    with pytest.raises(ModelInputError, match=r"shape \(n, 12\)"):
        model.evaluate(np.zeros((3, 11)))
    with pytest.raises(ModelInputError, match=r"shape \(n, 12\)"):
        model.evaluate(np.zeros((2, 3, 12)))
    with pytest.raises(ModelInputError, match="empty"):
        model.evaluate(np.zeros((0, 12)))
    bad = np.tile((LOWER_BOUNDS + UPPER_BOUNDS) / 2, (2, 1))
    bad[1, 6] = np.nan
    with pytest.raises(ModelInputError, match=r"finite.*'l02'"):
        model.evaluate(bad)
    bad[1, 6] = np.inf
    with pytest.raises(ModelInputError, match="finite"):
        model.evaluate(bad)
    with pytest.raises(ModelInputError, match="numeric"):
        model.evaluate([["a"] * 12])
    with pytest.raises(ModelInputError, match="shape"):
        forces(np.zeros(5), CORNERS)
    with pytest.raises(ModelInputError, match="finite"):
        average_force(np.full((1, 12), np.nan), CORNERS)
    with pytest.raises(ModelInputError, match=r"points must have shape \(p, 2\)"):
        forces(bad[:1], np.zeros((3, 3)))


def test_bad_settings_raise():
    for case in (0, 4, "1", True, 1.0):
        with pytest.raises(ModelInputError, match="case must be 1, 2 or 3"):
            APR20Model(case=case)
    for grid in (1, 0, -3):
        with pytest.raises(ModelInputError, match="grid must be >= 2"):
            APR20Model(grid=grid)
    for grid in (2.5, True, "4"):
        with pytest.raises(ModelInputError, match="grid must be None or an integer"):
            APR20Model(grid=grid)
    with pytest.raises(ModelInputError, match="unknown constraint set 'limits'"):
        APR20Model(constraints="limits")
    with pytest.raises(ModelInputError, match="params must be an APR20Params"):
        APR20Model(params={"a": 0.18})
    with pytest.raises(ModelInputError, match="outside the arm's reach"):
        APR20Model(params=APR20Params(x_max=0.4))
    with pytest.raises(ModelInputError, match="outside the arm's reach"):
        APR20Model(params=APR20Params(a=0.1, l6=0.1, b=0.1, l8=0.998))
    with pytest.raises(ModelInputError, match="outside the arm's reach"):
        point_to_angles([(0.0, 0.0)])
    with pytest.raises(ModelInputError, match="b = l6"):
        APR20Params(b=0.2)
    with pytest.raises(ModelInputError, match="l8 = l5 - a"):
        APR20Params(l8=0.9)
    with pytest.raises(ModelInputError, match="m5 must be >= 0"):
        APR20Params(m5=-1.0)
    with pytest.raises(ModelInputError, match="tm1 must be > 0"):
        APR20Params(tm1=0.0)
    with pytest.raises(ModelInputError, match="g must be finite"):
        APR20Params(g=math.nan)
    with pytest.raises(ModelInputError, match="x_min < x_max"):
        APR20Params(x_min=0.3)
    with pytest.raises(ModelInputError, match="unknown model"):
        get_model("apr21")


# ---------------------------------------------------------------- model interface


def test_model_description():
    model = get_model("apr20", case=3, grid=5)
    assert isinstance(model, APR20Model)
    assert model.n_variables == 12 and model.n_objectives == 1 and model.n_points == 25
    assert model.objective_names == ("fav",) and model.load_names == ("Fx", "Fy")
    assert len(model.units) == 12 and model.units[0] == "N/m" and model.units[4] == "rad"
    assert model.lower_bounds.shape == model.upper_bounds.shape == (12,)
    assert np.all(model.lower_bounds < model.upper_bounds)
    fixed = model.fixed_parameters()
    assert fixed["d"] == CASES[3][0] and fixed["m7"] == CASES[3][1]
    assert fixed["m5"] == 57.0 and fixed["tm2"] == 0.1 and fixed["g"] == 9.81
    assert all(isinstance(v, float) for v in fixed.values())
    assert APR20Params.for_case(2).d == 0.0
    with pytest.raises(ValueError):
        model.lower_bounds[0] = 1.0  # read-only


def test_vectorised_equals_per_design_and_grid2_equals_corners():
    rng = np.random.default_rng(5)
    designs = LOWER_BOUNDS - 0.1 * SPAN + 1.2 * SPAN * rng.random((40, 12))  # some outside
    for constraints in ("none", "deflection"):
        model = APR20Model(case=2, constraints=constraints)
        ev = model.evaluate(designs, return_loads=True)
        assert ev.objectives.shape == (40, 1) and ev.violations.shape == (40,)
        assert ev.loads.shape == (40, 4, 2)
        for i, x in enumerate(designs):
            one = model.evaluate(x, return_loads=True)
            # equal up to rounding (numpy may take other SIMD paths for other lengths)
            np.testing.assert_allclose(one.objectives[0], ev.objectives[i], rtol=1e-12)
            np.testing.assert_allclose(one.violations[0], ev.violations[i], rtol=1e-12)
            np.testing.assert_allclose(one.loads[0], ev.loads[i], rtol=1e-12, atol=1e-9)
        two = APR20Model(case=2, grid=2, constraints=constraints).evaluate(designs, True)
        np.testing.assert_array_equal(two.objectives, ev.objectives)
        np.testing.assert_array_equal(two.violations, ev.violations)
        np.testing.assert_array_equal(two.loads, ev.loads)
    assert model.evaluate(designs).loads is None


def test_violations_are_bounds_plus_deflection():
    rng = np.random.default_rng(9)
    designs = LOWER_BOUNDS - 0.2 * SPAN + 1.4 * SPAN * rng.random((300, 12))
    plain = APR20Model(case=1, grid=4, constraints="none")
    full = APR20Model(case=1, grid=4)
    bounds = BalancingModel.bounds_violation(plain, designs)
    np.testing.assert_allclose(plain.evaluate(designs).violations, bounds, rtol=1e-13, atol=0)
    _, defl = full.forces(designs)
    tm = np.array([0.15, 0.1])
    deflection = (np.maximum(-defl, 0) + np.maximum(defl - tm, 0)).sum(axis=(1, 2))
    np.testing.assert_allclose(full.deflection_violation(defl), deflection, rtol=1e-13, atol=1e-15)
    np.testing.assert_allclose(
        full.evaluate(designs).violations, bounds + deflection, rtol=1e-13, atol=1e-15
    )
    inside = random_designs(rng, 50)
    assert np.all(plain.evaluate(inside).violations == 0.0)


def test_chunked_population_equals_unchunked_forces():
    rng = np.random.default_rng(11)
    designs = random_designs(rng, 300)  # 300 x 441 points: several chunks
    model = APR20Model(case=3, grid=21)
    ev = model.evaluate(designs, return_loads=True)
    F, defl = forces(designs, model.points, case=3)
    np.testing.assert_allclose(ev.loads, F, rtol=1e-12, atol=1e-9)
    np.testing.assert_allclose(
        ev.objectives[:, 0], np.linalg.norm(F, axis=-1).mean(axis=1), rtol=1e-13
    )
    np.testing.assert_allclose(
        ev.violations, model.deflection_violation(defl), rtol=1e-13, atol=1e-15
    )
