"""The plant's actuator faults against independent results: a rotor's lost thrust and drag torque
((1 - f) k_f w^2, (1 - f) k_m w^2) and a stuck arm servo (frozen where it was, whatever it is told)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from firmware_sim.sim.plant import Plant, PlantConfig
from slidequad_fc.airframe import Airframe

G = 9.80665
KF = 2.2e-4
KM = 5.4e-6
W = 130.0
YAW_SIGN = (-1.0, 1.0, -1.0, 1.0)  # rotors 1, 3 clockwise seen from above: reaction -k_m w^2 about z (FRD)
BACKENDS = ("python", "numba")


def _need(backend):
    if backend == "numba":
        pytest.importorskip("numba", reason="numba is not installed: no compiled plant")


def _faults(stuck=0, rotor=0, loss=0.0):
    return {"SIM_ARM_STUCK": float(stuck), "SIM_MOT_FAIL": float(rotor), "SIM_MOT_LOSS": loss}


def _airborne(backend):
    plant = Plant(PlantConfig(ground_enabled=False, backend=backend))
    plant.reset((0.0, 0.0, -50.0), rotor_speed_radps=(W,) * 4)
    plant.set_actuators((W,) * 4, (0.0, 0.0))
    return plant


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("rotor", [1, 2, 3, 4])
@pytest.mark.parametrize("loss", [0.3, 1.0])
def test_a_failed_rotor_loses_that_fraction_of_its_thrust_and_drag_torque(backend, rotor, loss):
    _need(backend)
    # GIVEN the vehicle in free flight, arms centred, every rotor at w, rotor `rotor` losing `loss`
    plant = _airborne(backend)
    plant.set_faults(_faults(rotor=rotor, loss=loss))
    airframe = Airframe.from_geometry()
    props = airframe.mass_properties(0.0, 0.0)
    jxx, jyy, jzz, jxy, jxz, jyz = props.inertia_kg_m2
    inertia = np.array([[jxx, jxy, jxz], [jxy, jyy, jyz], [jxz, jyz, jzz]])
    # the analytic thrusts and torques: F_i = g_i k_f w^2, M_i = g_i k_m w^2, g = 1 - loss on the failed rotor
    gains = np.array([1.0 - loss if i == rotor else 1.0 for i in (1, 2, 3, 4)])
    forces = gains * KF * W * W
    rho = np.array(props.rotor_arm_m)
    tau = np.array([-(rho[:, 1] * forces).sum(), (rho[:, 0] * forces).sum(),
                    (np.array(YAW_SIGN) * gains * KM * W * W).sum()])
    # THEN the specific force is the thrust left over the mass (exactly as summed)...
    assert plant.specific_force_frd()[2] == pytest.approx(-forces.sum() / props.mass_kg, rel=1e-12)
    # ...and one 1 ms step turns at J^-1 tau (the gyroscopic term, zero at rest, grows within the step)
    plant.step()
    wdot = np.array(plant.state[10:13]) / 1e-3
    np.testing.assert_allclose(wdot, np.linalg.solve(inertia, tau), rtol=2e-3, atol=1e-4)
    # the lost lift shows as a torque about the axis across the failed rotor's arm, and a yaw
    assert abs(tau[0 if rotor in (2, 4) else 1]) == pytest.approx(0.25 * loss * KF * W * W, rel=0.05)
    assert tau[2] == pytest.approx(-YAW_SIGN[rotor - 1] * loss * KM * W * W, rel=1e-9)


@pytest.mark.parametrize("backend", BACKENDS)
def test_no_fault_is_bit_for_bit_the_healthy_plant(backend):
    _need(backend)
    # GIVEN two plants on the same commands, one told "no fault" after faults were set and cleared
    a, b = _airborne(backend), _airborne(backend)
    b.set_faults(_faults(stuck=3, rotor=2, loss=0.5))
    b.set_faults(_faults())
    for k in range(300):
        cmd = ((W + 3.0 * math.sin(0.01 * k), W, W - 2.0, W), (0.02 * math.sin(0.02 * k), -0.01))
        for p in (a, b):
            p.set_actuators(*cmd)
            p.step()
    # THEN they are identical to the last bit (the healthy gains are exactly 1.0); the arms moved
    # again once unstuck (the stuck servo's rate had been zeroed, then resumed)
    assert a.state == b.state and a.rotors == b.rotors
    assert abs(b.state[13]) > 0.005


@pytest.mark.parametrize("backend", BACKENDS)
def test_a_stuck_arm_servo_freezes_where_it_is_while_the_other_follows(backend):
    _need(backend)
    # GIVEN arm X sliding towards +0.04 m and arm Y towards -0.03 m
    plant = _airborne(backend)
    plant.set_actuators((W,) * 4, (0.04, -0.03))
    plant.advance(60)
    moving = plant.arm_state()
    assert 0.0 < moving.displacement_m[0] < 0.04 and moving.velocity_mps[0] > 0.05
    # WHEN arm X's servo sticks (SIM_ARM_STUCK = 1) and both arms are commanded elsewhere for 2 s
    plant.set_faults(_faults(stuck=1))
    stuck_at = plant.arm_state().displacement_m[0]
    readings = []
    for k in range(200):
        plant.set_actuators((W,) * 4, (-0.05 + 0.0005 * k, 0.02))
        plant.advance(10)
        readings.append(plant.arm_state())
    # THEN arm X stays exactly where it stuck, at rest; arm Y settles on its new command
    assert {r.displacement_m[0] for r in readings} == {stuck_at}
    assert {r.velocity_mps[0] for r in readings} == {0.0}
    assert readings[-1].displacement_m[1] == pytest.approx(0.02, abs=1e-4)
    assert plant.faults[0] == (True, False)
    # AND cleared, it follows its command again
    plant.set_faults(_faults())
    plant.set_actuators((W,) * 4, (-0.02, 0.02))
    plant.advance(1500)
    assert plant.arm_state().displacement_m[0] == pytest.approx(-0.02, abs=1e-4)
