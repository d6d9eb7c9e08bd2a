"""Airframe mass properties: the paper's parameter-estimation module.

The frame is built from simple solids (Falanga et al., "The Foldable Drone"): a cuboid body, two
cuboid arm bars, four cylindrical motors and four disc propellers. Arm X carries rotors 1 (front)
and 3 (back) and slides along body x by dX; arm Y carries rotors 2 (right) and 4 (left) and
slides along y by dY. Positions are body FRD relative to the geometric centre O (z down, so a
motor on top of its arm has a negative z). The CoG is the mass-weighted mean; the inertia about
the CoG is the sum of each part's own inertia and its parallel-axis term m (|d|^2 I - d d^T).

`Airframe.mass_properties` is the reference computation (the controller calls it live).
`QuadraticMassModel` holds the same quantities as exact quadratic polynomials in (dX, dY), fitted
once, for the plant's 1 kHz hot path.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from enum import Enum

import numpy as np

from slidequad_fc.messages import MassProperties


class Carrier(Enum):
    """Which rigid piece a component moves with."""

    BODY = "body"
    ARM_X = "arm_x"
    ARM_Y = "arm_y"


@dataclass(frozen=True, slots=True)
class Cuboid:
    size_m: tuple[float, float, float]  # edge lengths along body x, y, z

    def own_inertia(self, mass_kg: float) -> tuple[float, float, float]:
        a, b, c = self.size_m
        return (mass_kg * (b * b + c * c) / 12.0,
                mass_kg * (a * a + c * c) / 12.0,
                mass_kg * (a * a + b * b) / 12.0)


@dataclass(frozen=True, slots=True)
class Cylinder:
    radius_m: float
    height_m: float  # axis along body z

    def own_inertia(self, mass_kg: float) -> tuple[float, float, float]:
        r, h = self.radius_m, self.height_m
        transverse = mass_kg * (3.0 * r * r + h * h) / 12.0
        return transverse, transverse, 0.5 * mass_kg * r * r


@dataclass(frozen=True, slots=True)
class Component:
    """A solid with principal axes along the body axes, at `position_m` when the arms are centred."""

    name: str
    mass_kg: float
    shape: Cuboid | Cylinder
    position_m: tuple[float, float, float]
    carrier: Carrier

    def position_at(self, dx_m: float, dy_m: float) -> tuple[float, float, float]:
        x, y, z = self.position_m
        if self.carrier is Carrier.ARM_X:
            return x + dx_m, y, z
        if self.carrier is Carrier.ARM_Y:
            return x, y + dy_m, z
        return x, y, z


@dataclass(frozen=True)
class AirframeGeometry:
    """Dimensions and the mass split of the default airframe (sums to 1.56 kg, l = 0.25 m).

    The split is our assumption (the paper gives only the total): the body holds battery, avionics
    and the two arm servos; each arm is a carbon bar; motors and 10-inch propellers are typical of a
    1.5 kg quad. The arms sit 20 mm apart vertically so they slide past each other.
    """

    arm_length_m: float = 0.25
    body_mass_kg: float = 0.96
    body_size_m: tuple[float, float, float] = (0.15, 0.15, 0.06)
    arm_bar_mass_kg: float = 0.06
    arm_bar_section_m: float = 0.02
    arm_x_z_m: float = -0.01   # arm X above the body centre (z down)
    arm_y_z_m: float = 0.01    # arm Y below it
    motor_mass_kg: float = 0.105
    motor_radius_m: float = 0.014
    motor_height_m: float = 0.03
    prop_mass_kg: float = 0.015
    prop_radius_m: float = 0.127
    prop_thickness_m: float = 0.005


def _rotor_directions() -> tuple[tuple[float, float, Carrier], ...]:
    """Unit offsets of rotors 1..4 from O (+ configuration) and the arm that carries each."""
    return ((1.0, 0.0, Carrier.ARM_X), (0.0, 1.0, Carrier.ARM_Y),
            (-1.0, 0.0, Carrier.ARM_X), (0.0, -1.0, Carrier.ARM_Y))


def build_components(geometry: AirframeGeometry) -> tuple[tuple[Component, ...], tuple[tuple[float, float, float], ...]]:
    """The solids of `geometry` and the nominal rotor thrust points (propeller centres)."""
    g = geometry
    l = g.arm_length_m
    section = g.arm_bar_section_m
    parts = [
        Component("body", g.body_mass_kg, Cuboid(g.body_size_m), (0.0, 0.0, 0.0), Carrier.BODY),
        Component("arm_x", g.arm_bar_mass_kg, Cuboid((2 * l, section, section)), (0.0, 0.0, g.arm_x_z_m), Carrier.ARM_X),
        Component("arm_y", g.arm_bar_mass_kg, Cuboid((section, 2 * l, section)), (0.0, 0.0, g.arm_y_z_m), Carrier.ARM_Y),
    ]
    thrust_points = []
    for i, (ux, uy, carrier) in enumerate(_rotor_directions(), start=1):
        arm_z = g.arm_x_z_m if carrier is Carrier.ARM_X else g.arm_y_z_m
        motor_z = arm_z - 0.5 * section - 0.5 * g.motor_height_m
        prop_z = motor_z - 0.5 * g.motor_height_m - 0.5 * g.prop_thickness_m
        parts.append(Component(f"motor_{i}", g.motor_mass_kg, Cylinder(g.motor_radius_m, g.motor_height_m),
                               (ux * l, uy * l, motor_z), carrier))
        parts.append(Component(f"prop_{i}", g.prop_mass_kg, Cylinder(g.prop_radius_m, g.prop_thickness_m),
                               (ux * l, uy * l, prop_z), carrier))
        thrust_points.append((ux * l, uy * l, prop_z))
    return tuple(parts), tuple(thrust_points)


@dataclass(frozen=True)
class Airframe:
    """The rigid parts of the vehicle and where each rotor pushes."""

    components: tuple[Component, ...]
    rotor_points_m: tuple[tuple[float, float, float], ...]  # rotors 1..4 at dX = dY = 0
    rotor_carriers: tuple[Carrier, ...] = field(default=(Carrier.ARM_X, Carrier.ARM_Y, Carrier.ARM_X, Carrier.ARM_Y))

    @classmethod
    def from_geometry(cls, geometry: AirframeGeometry | None = None, **overrides: float) -> "Airframe":
        geometry = replace(geometry or AirframeGeometry(), **overrides)
        components, points = build_components(geometry)
        return cls(components, points)

    @property
    def mass_kg(self) -> float:
        return sum(c.mass_kg for c in self.components)

    @property
    def arm_mass_fraction(self) -> tuple[float, float]:
        total = self.mass_kg
        on_x = sum(c.mass_kg for c in self.components if c.carrier is Carrier.ARM_X)
        on_y = sum(c.mass_kg for c in self.components if c.carrier is Carrier.ARM_Y)
        return on_x / total, on_y / total

    def mass_properties(self, dx_m: float, dy_m: float, timestamp_us: int = 0) -> MassProperties:
        """CoG and full inertia tensor about the CoG with the arms displaced by (dX, dY)."""
        total = 0.0
        sx = sy = sz = 0.0
        placed = []
        for c in self.components:
            x, y, z = c.position_at(dx_m, dy_m)
            placed.append((c, x, y, z))
            total += c.mass_kg
            sx += c.mass_kg * x
            sy += c.mass_kg * y
            sz += c.mass_kg * z
        cx, cy, cz = sx / total, sy / total, sz / total
        jxx = jyy = jzz = jxy = jxz = jyz = 0.0
        for c, x, y, z in placed:
            ox, oy, oz = c.shape.own_inertia(c.mass_kg)
            m = c.mass_kg
            ddx, ddy, ddz = x - cx, y - cy, z - cz
            jxx += ox + m * (ddy * ddy + ddz * ddz)
            jyy += oy + m * (ddx * ddx + ddz * ddz)
            jzz += oz + m * (ddx * ddx + ddy * ddy)
            jxy -= m * ddx * ddy
            jxz -= m * ddx * ddz
            jyz -= m * ddy * ddz
        arms = []
        for (px, py, pz), carrier in zip(self.rotor_points_m, self.rotor_carriers):
            if carrier is Carrier.ARM_X:
                px += dx_m
            else:
                py += dy_m
            arms.append((px - cx, py - cy, pz - cz))
        return MassProperties(timestamp_us, total, (cx, cy, cz), (jxx, jyy, jzz, jxy, jxz, jyz),
                              tuple(arms), self.arm_mass_fraction)




def _monomials(dx: float, dy: float) -> tuple[float, ...]:
    return 1.0, dx, dy, dx * dx, dy * dy, dx * dy


class QuadraticMassModel:
    """CoG and inertia of an `Airframe` as exact quadratics in (dX, dY), for the plant hot path.

    Component positions are affine in (dX, dY), so the CoG is affine and the tensor about the CoG
    is quadratic: six samples determine every coefficient exactly. `coefficients[name]` is
    (c_1, c_dx, c_dy, c_dx2, c_dy2, c_dxdy) for name in cog_x..cog_z and j_xx..j_yz.
    """

    NAMES = ("cog_x", "cog_y", "cog_z", "j_xx", "j_yy", "j_zz", "j_xy", "j_xz", "j_yz")

    def __init__(self, airframe: Airframe, sample_span_m: float = 0.1):
        s = sample_span_m
        samples = ((0.0, 0.0), (s, 0.0), (-s, 0.0), (0.0, s), (0.0, -s), (s, s))
        basis = np.array([_monomials(dx, dy) for dx, dy in samples])
        values = []
        for dx, dy in samples:
            mp = airframe.mass_properties(dx, dy)
            values.append(mp.cog_m + mp.inertia_kg_m2)
        solved = np.linalg.solve(basis, np.array(values))
        self.coefficients = {name: tuple(float(v) for v in solved[:, i]) for i, name in enumerate(self.NAMES)}
        self._polynomials = tuple(self.coefficients[name] for name in self.NAMES)
        self.mass_kg = airframe.mass_kg
        self.arm_mass_fraction = airframe.arm_mass_fraction
        self.arm_mass_kg = tuple(f * airframe.mass_kg for f in airframe.arm_mass_fraction)
        self.rotor_points_m = airframe.rotor_points_m
        self.rotor_carriers = airframe.rotor_carriers
        # each rotor's thrust point and whether it slides with arm X (else with arm Y)
        self.rotors = tuple((*p, c is Carrier.ARM_X) for p, c in zip(self.rotor_points_m, self.rotor_carriers))

    def mass_properties(self, dx_m: float, dy_m: float, timestamp_us: int = 0) -> MassProperties:
        """The same result as `Airframe.mass_properties`, from the polynomials (the controller
        calls it at 125 Hz, hence straight-line float code: about 6x faster than the reference)."""
        values = self.evaluate(dx_m, dy_m)
        cx, cy, cz = cog = values[:3]
        arms = tuple([(px + dx_m - cx, py - cy, pz - cz) if on_arm_x else (px - cx, py + dy_m - cy, pz - cz)
                      for px, py, pz, on_arm_x in self.rotors])
        return MassProperties(timestamp_us, self.mass_kg, cog, values[3:], arms, self.arm_mass_fraction)

    def evaluate(self, dx_m: float, dy_m: float) -> tuple[float, ...]:
        """(cog_x, cog_y, cog_z, j_xx, j_yy, j_zz, j_xy, j_xz, j_yz) at (dX, dY)."""
        dxx, dyy, dxy = dx_m * dx_m, dy_m * dy_m, dx_m * dy_m
        return tuple([c_1 + c_dx * dx_m + c_dy * dy_m + c_dx2 * dxx + c_dy2 * dyy + c_dxdy * dxy
                      for c_1, c_dx, c_dy, c_dx2, c_dy2, c_dxdy in self._polynomials])
