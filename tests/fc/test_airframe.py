"""Physics tests of the airframe mass-properties module (slidequad_fc.airframe).

Frames: body FRD (x forward, y right, z down), positions relative to the frame centre O.
Every expected value below is computed independently of `Airframe.mass_properties`: by brute-force
point-mass sums, by summing component masses per carrier, or from the raw `AirframeGeometry` numbers.
"""

from __future__ import annotations

import numpy as np
import pytest

from slidequad_fc.airframe import (Airframe, AirframeGeometry, Carrier, Cuboid, Cylinder,
                                   QuadraticMassModel)

DISPLACEMENTS = [(0.0, 0.0), (0.05, 0.0), (0.05, 0.05), (-0.05, 0.03), (0.0, -0.06), (0.06, -0.06)]


# ----------------------------------------------------------------------------- helpers
def _cuboid_points(size, n=40):
    """Cell centres of an n^3 grid over a cuboid centred at the origin, equal weights."""
    axes = [(np.arange(n) + 0.5) / n * a - 0.5 * a for a in size]
    x, y, z = np.meshgrid(*axes, indexing="ij")
    pts = np.stack([x.ravel(), y.ravel(), z.ravel()], axis=1)
    return pts, np.full(len(pts), 1.0 / len(pts))


def _cylinder_points(radius, height, n_r=60, n_t=72, n_z=8):
    """Polar (r, theta, z) cell centres of a solid cylinder (axis z), weights proportional to area r dr dtheta."""
    r = (np.arange(n_r) + 0.5) / n_r * radius
    t = (np.arange(n_t) + 0.5) / n_t * 2.0 * np.pi
    z = (np.arange(n_z) + 0.5) / n_z * height - 0.5 * height
    rr, tt, zz = np.meshgrid(r, t, z, indexing="ij")
    pts = np.stack([(rr * np.cos(tt)).ravel(), (rr * np.sin(tt)).ravel(), zz.ravel()], axis=1)
    w = rr.ravel()
    return pts, w / w.sum()


def _point_cloud(airframe, dx, dy):
    """All components discretised into point masses at their displaced positions: (points, masses)."""
    all_pts, all_m = [], []
    for c in airframe.components:
        if isinstance(c.shape, Cuboid):
            pts, w = _cuboid_points(c.shape.size_m)
        elif isinstance(c.shape, Cylinder):
            pts, w = _cylinder_points(c.shape.radius_m, c.shape.height_m)
        else:  # pragma: no cover - a new shape type must be added here
            raise TypeError(type(c.shape))
        all_pts.append(pts + np.asarray(c.position_at(dx, dy)))
        all_m.append(w * c.mass_kg)
    return np.concatenate(all_pts), np.concatenate(all_m)


def _brute_force(airframe, dx, dy):
    """(mass, cog, 3x3 inertia tensor about the cog) of the point cloud."""
    pts, m = _point_cloud(airframe, dx, dy)
    total = m.sum()
    cog = (m[:, None] * pts).sum(axis=0) / total
    d = pts - cog
    sq = (d * d).sum(axis=1)
    J = np.eye(3) * (m * sq).sum() - np.einsum("i,ij,ik->jk", m, d, d)
    return total, cog, J


def _tensor(inertia):
    xx, yy, zz, xy, xz, yz = inertia
    return np.array([[xx, xy, xz], [xy, yy, yz], [xz, yz, zz]])


def _carrier_mass(airframe, carrier):
    return sum(c.mass_kg for c in airframe.components if c.carrier is carrier)


@pytest.fixture(scope="module")
def airframe():
    return Airframe.from_geometry()


# ----------------------------------------------------------------------------- 1. inertia vs brute force
@pytest.mark.parametrize("dx,dy", DISPLACEMENTS)
def test_inertia_matches_brute_force_point_mass_sum(airframe, dx, dy):
    # GIVEN the default airframe discretised into ~10^5 point masses at the displaced positions
    mass_bf, cog_bf, J_bf = _brute_force(airframe, dx, dy)
    # WHEN the module computes the mass properties analytically
    mp = airframe.mass_properties(dx, dy)
    J = _tensor(mp.inertia_kg_m2)
    # THEN mass and CoG agree to rounding (midpoint grids have exact first moments)
    assert mp.mass_kg == pytest.approx(mass_bf, rel=1e-12)
    np.testing.assert_allclose(mp.cog_m, cog_bf, rtol=0, atol=1e-12)
    # AND every tensor element agrees within the discretisation error: the midpoint rule misses
    # m h^2/12 per cell, O(1/n^2) ~ 1.1e-4 of Jzz at n = 40 (it is 2.9e-4 at n = 24), so 3e-4 of Jzz
    tol = 3e-4 * J_bf[2, 2]
    np.testing.assert_allclose(J, J_bf, rtol=0, atol=tol)
    # AND the tensor element convention is J_xy = -sum m dx dy (check the sign on a case with products)
    if dx != 0.0 and dy != 0.0:
        assert np.sign(J[0, 1]) == np.sign(J_bf[0, 1]) != 0.0


def test_brute_force_helper_reproduces_textbook_solids():
    # GIVEN the discretisation helpers used above (guard against a self-consistent but wrong helper)
    a, b, c = 0.3, 0.2, 0.1
    pts, w = _cuboid_points((a, b, c))
    R, h = 0.1, 0.04
    cp, cw = _cylinder_points(R, h)
    # WHEN the second moments are summed
    Jc = np.diag([(w * (pts[:, 1] ** 2 + pts[:, 2] ** 2)).sum(), (w * (pts[:, 0] ** 2 + pts[:, 2] ** 2)).sum(),
                  (w * (pts[:, 0] ** 2 + pts[:, 1] ** 2)).sum()])
    Jz_cyl = (cw * (cp[:, 0] ** 2 + cp[:, 1] ** 2)).sum()
    # THEN they match the closed forms m(b^2+c^2)/12 ... and m R^2/2 (unit mass)
    np.testing.assert_allclose(np.diag(Jc), [(b * b + c * c) / 12, (a * a + c * c) / 12, (a * a + b * b) / 12],
                               rtol=5e-3)
    assert Jz_cyl == pytest.approx(0.5 * R * R, rel=5e-4)


# ----------------------------------------------------------------------------- 2. totals
def test_total_mass_and_arm_length(airframe):
    # GIVEN the default airframe
    # WHEN its mass and rotor 1 position are read with the arms centred
    mp = airframe.mass_properties(0.0, 0.0)
    rotor1_x = mp.rotor_arm_m[0][0] + mp.cog_m[0]
    # THEN the mass is the paper's 1.56 kg, summed independently over the components too
    assert airframe.mass_kg == pytest.approx(1.56, abs=1e-12)
    assert sum(c.mass_kg for c in airframe.components) == pytest.approx(1.56, abs=1e-12)
    assert mp.mass_kg == pytest.approx(1.56, abs=1e-12)
    # AND the arm length l (rotor 1 forward offset from O at dX = 0) is 0.25 m
    assert rotor1_x == pytest.approx(0.25, abs=1e-15)
    assert airframe.rotor_points_m[0][0] == pytest.approx(0.25, abs=1e-15)
    # AND the four rotors sit in a + at distance l
    expected_xy = [(0.25, 0.0), (0.0, 0.25), (-0.25, 0.0), (0.0, -0.25)]
    np.testing.assert_allclose([p[:2] for p in airframe.rotor_points_m], expected_xy, atol=1e-15)


# ----------------------------------------------------------------------------- 3. CoG shift
@pytest.mark.parametrize("dx,dy", DISPLACEMENTS)
def test_cog_moves_by_arm_mass_fraction(airframe, dx, dy):
    # GIVEN k = (mass carried by the arm) / M, summed by carrier
    M = sum(c.mass_kg for c in airframe.components)
    kx = _carrier_mass(airframe, Carrier.ARM_X) / M
    ky = _carrier_mass(airframe, Carrier.ARM_Y) / M
    assert kx == pytest.approx((0.06 + 2 * (0.105 + 0.015)) / 1.56, rel=1e-12)
    cz0 = sum(c.mass_kg * c.position_m[2] for c in airframe.components) / M
    # WHEN the arms are displaced
    mp = airframe.mass_properties(dx, dy)
    # THEN the CoG moves by k * displacement in plan and not at all vertically
    assert mp.cog_m[0] == pytest.approx(kx * dx, abs=1e-15)
    assert mp.cog_m[1] == pytest.approx(ky * dy, abs=1e-15)
    assert mp.cog_m[2] == pytest.approx(cz0, abs=1e-15)
    assert mp.cog_m[2] == pytest.approx(airframe.mass_properties(0.0, 0.0).cog_m[2], abs=1e-15)
    # AND the reported mass fraction is the same k
    assert mp.arm_mass_fraction == pytest.approx((kx, ky), rel=1e-12)


# ----------------------------------------------------------------------------- 4. product of inertia
@pytest.mark.parametrize("dx,dy", DISPLACEMENTS + [(-0.06, -0.04), (0.02, 0.06)])
def test_jxy_equals_mass_times_cog_product(airframe, dx, dy):
    # GIVEN every component sits on the x or y axis in plan, so sum m x y = 0 about O
    assert all(c.position_m[0] * c.position_m[1] == 0.0 for c in airframe.components)
    # WHEN the tensor about the CoG is computed
    mp = airframe.mass_properties(dx, dy)
    cx, cy, _ = mp.cog_m
    # THEN the element J_xy = -sum m (x-cx)(y-cy) = +M cx cy
    assert mp.inertia_kg_m2[3] == pytest.approx(mp.mass_kg * cx * cy, abs=1e-15)
    # AND its value matches M cx cy worked out by hand for this mass split where listed
    table = {(0.05, 0.05): 1.44e-4, (-0.05, 0.03): -8.65e-5, (0.05, 0.0): 0.0, (0.0, 0.0): 0.0}
    if (dx, dy) in table:
        assert mp.inertia_kg_m2[3] == pytest.approx(table[(dx, dy)], abs=1e-6)


# ----------------------------------------------------------------------------- 5. SPD
def test_inertia_symmetric_positive_definite_over_stroke(airframe):
    # GIVEN a 13 x 13 grid over the full stroke +-0.06 m
    grid = np.linspace(-0.06, 0.06, 13)
    for dx in grid:
        for dy in grid:
            # WHEN the 3x3 tensor is assembled from the six elements
            J = _tensor(airframe.mass_properties(float(dx), float(dy)).inertia_kg_m2)
            # THEN it is symmetric with positive eigenvalues
            np.testing.assert_array_equal(J, J.T)
            eig = np.linalg.eigvalsh(J)
            assert eig.min() > 0.0
            # AND the principal moments satisfy the triangle inequality I1 + I2 >= I3 (all permutations)
            i1, i2, i3 = sorted(eig)
            assert i1 + i2 >= i3 * (1.0 - 1e-12)
            # AND the diagonal elements do too (any physical body)
            d = np.diag(J)
            assert d[0] + d[1] >= d[2] and d[0] + d[2] >= d[1] and d[1] + d[2] >= d[0]


# ----------------------------------------------------------------------------- 6. quadratic model
def test_quadratic_mass_model_is_exact(airframe):
    # GIVEN the quadratic fit used by the plant hot path
    model = QuadraticMassModel(airframe)
    rng = np.random.default_rng(1234)
    points = rng.uniform(-0.06, 0.06, size=(25, 2))
    for dx, dy in points:
        # WHEN it is evaluated at a random displacement
        got = model.evaluate(float(dx), float(dy))
        mp = airframe.mass_properties(float(dx), float(dy))
        # THEN it reproduces the reference cog + inertia to 1e-12
        np.testing.assert_allclose(got, mp.cog_m + mp.inertia_kg_m2, rtol=0, atol=1e-12)
    # AND it carries the total and per-arm masses
    assert model.mass_kg == pytest.approx(1.56, abs=1e-12)
    assert model.arm_mass_kg == pytest.approx((0.3, 0.3), abs=1e-12)


# ----------------------------------------------------------------------------- 7. lever arms
@pytest.mark.parametrize("dx,dy", DISPLACEMENTS)
def test_rotor_lever_arms_relative_to_cog(airframe, dx, dy):
    # GIVEN rotor thrust points built from the raw geometry numbers (propeller centres)
    g = AirframeGeometry()
    l = g.arm_length_m
    z_x = g.arm_x_z_m - 0.5 * g.arm_bar_section_m - g.motor_height_m - 0.5 * g.prop_thickness_m
    z_y = g.arm_y_z_m - 0.5 * g.arm_bar_section_m - g.motor_height_m - 0.5 * g.prop_thickness_m
    rotors = np.array([(l + dx, 0.0, z_x), (0.0, l + dy, z_y), (-l + dx, 0.0, z_x), (0.0, -l + dy, z_y)])
    # AND the CoG from component masses and displaced positions
    M = sum(c.mass_kg for c in airframe.components)
    cog = sum(c.mass_kg * np.asarray(c.position_at(dx, dy)) for c in airframe.components) / M
    # WHEN the module reports the lever arms
    arms = np.asarray(airframe.mass_properties(dx, dy).rotor_arm_m)
    # THEN each is rotor point + displacement - CoG
    np.testing.assert_allclose(arms, rotors - cog, rtol=0, atol=1e-15)
