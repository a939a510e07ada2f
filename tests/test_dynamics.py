"""Physics sanity: free fall, hover equilibrium, torque-free rotation, a tilted rotor's side force."""

import math

import numpy as np
import pytest

from onboard import params
from onboard.flight.geometry import RotorGeometry, effectiveness_full, rotor_index
from onboard.flight.rotations import quat_from_euler, quat_to_dcm
from onboard.sim import dynamics as dyn

AIRFRAME = params.load("airframe")
SIM = params.load("sim")
C0 = dyn.sim_constants(AIRFRAME, SIM)
G = dyn.GRAVITY_M_S2


def _run(ws, C, thrust_cmd, tilt_cmd, seconds, wind=None):
    wind = np.zeros(3) if wind is None else wind
    n = round(seconds / C.dt_s)
    for k in range(n):
        dyn.physics_step(ws, thrust_cmd, tilt_cmd, wind, (k + 1) * C.dt_s, C)
    return n * C.dt_s


def _airborne(C, z=-100.0, omega=(0.0, 0.0, 0.0), q=None):
    ws = dyn.new_world_state(C, pos_ned_m=(0.0, 0.0, z))
    ws.rb[dyn.OMEGA] = omega
    if q is not None:
        ws.rb[dyn.Q] = q
    return ws


def test_free_fall_matches_the_closed_form():
    C = C0._replace(drag_h=0.0, drag_v=0.0)
    ws = _airborne(C)
    t = _run(ws, C, np.zeros(6), np.zeros(6), 2.0)
    assert ws.rb[5] == pytest.approx(G * t, rel=1e-12)
    assert ws.rb[2] == pytest.approx(-100.0 + 0.5 * G * t * t, rel=1e-12)
    np.testing.assert_allclose(ws.rb[0:2], 0.0, atol=1e-12)


def test_drag_gives_a_terminal_velocity():
    ws = _airborne(C0, z=-5000.0)
    _run(ws, C0, np.zeros(6), np.zeros(6), 60.0)
    v_terminal = math.sqrt(C0.mass_kg * G / C0.drag_v)
    assert ws.rb[5] == pytest.approx(v_terminal, rel=1e-3)


def test_hover_equilibrium_at_the_computed_thrust():
    hover = np.full(6, C0.mass_kg * G / 6)
    ws = _airborne(C0, z=-10.0)
    ws.thrust_n[:] = hover  # motors already spun up
    _run(ws, C0, hover, np.zeros(6), 5.0)
    np.testing.assert_allclose(ws.rb[dyn.POS], [0.0, 0.0, -10.0], atol=1e-9)
    np.testing.assert_allclose(ws.rb[dyn.VEL], 0.0, atol=1e-9)
    np.testing.assert_allclose(ws.rb[dyn.OMEGA], 0.0, atol=1e-9)
    # 1 % more thrust climbs at 0.01 g
    C = C0._replace(drag_h=0.0, drag_v=0.0)
    ws = _airborne(C, z=-10.0)
    ws.thrust_n[:] = 1.01 * hover
    _run(ws, C, 1.01 * hover, np.zeros(6), 1.0)
    assert ws.rb[5] == pytest.approx(-0.01 * G * 1.0, rel=1e-3)


def test_torque_free_rotation_conserves_angular_momentum_and_energy():
    J = np.array([0.03, 0.05, 0.085])  # unequal, so that the gyroscopic terms matter
    C = C0._replace(inertia_kg_m2=J, drag_h=0.0, drag_v=0.0)
    q0 = quat_from_euler(0.3, -0.2, 1.0)
    ws = _airborne(C, z=-1e5, omega=(1.5, -0.7, 2.0), q=q0)

    def momentum_ned(rb):
        return quat_to_dcm(rb[dyn.Q]) @ (J * rb[dyn.OMEGA])

    L0, E0 = momentum_ned(ws.rb), 0.5 * np.sum(J * ws.rb[dyn.OMEGA] ** 2)
    _run(ws, C, np.zeros(6), np.zeros(6), 10.0)
    np.testing.assert_allclose(momentum_ned(ws.rb), L0, rtol=0, atol=1e-6 * np.linalg.norm(L0))
    assert 0.5 * np.sum(J * ws.rb[dyn.OMEGA] ** 2) == pytest.approx(E0, rel=1e-6)
    assert np.linalg.norm(ws.rb[dyn.Q]) == pytest.approx(1.0, abs=1e-12)
    # and the body rates did change: the rotation is not trivially about a principal axis
    assert abs(ws.rb[10] - 1.5) > 0.1


def test_rotor_wrench_matches_the_effectiveness_matrix():
    # the simulator and the allocation compute rotor wrenches independently; with the
    # rotor plane at the centre of mass they must agree for any thrusts and tilts
    C = C0._replace(rotor_pos_frd_m=C0.rotor_pos_frd_m * np.array([1.0, 1.0, 0.0]))
    geom = RotorGeometry.from_airframe(AIRFRAME)
    rng = np.random.default_rng(4)
    for _ in range(20):
        thrust = rng.uniform(0.0, 9.81, 6)
        tilt = rng.uniform(-0.8, 0.8, 6)
        force, torque = dyn.rotor_wrench_frd(thrust, dyn.rotor_axes_frd(C.azimuth_rad, tilt), C.rotor_pos_frd_m,
                                             C.spin, C.yaw_moment_coeff_m)
        expected = effectiveness_full(geom, tilt) @ thrust
        np.testing.assert_allclose(np.concatenate([torque, force]), expected, atol=1e-12)


def test_a_tilted_rotor_pushes_sideways():
    alpha = math.radians(30.0)
    k = rotor_index(4)
    tilt = np.zeros(6)
    tilt[k] = alpha
    thrust = np.zeros(6)
    thrust[k] = 8.0
    C = C0._replace(drag_h=0.0, drag_v=0.0)
    yaw = 0.7  # body axes turned away from NED, so the test also checks the rotation into NED
    ws = _airborne(C, q=quat_from_euler(0.0, 0.0, yaw))
    d = dyn.rigid_body_derivative(ws.rb, thrust, dyn.rotor_axes_frd(C.azimuth_rad, tilt), np.zeros(3), C)
    psi = C.azimuth_rad[k] + yaw
    tangential_ned = np.array([-math.sin(psi), math.cos(psi)])
    np.testing.assert_allclose(d[3:5], 8.0 * math.sin(alpha) / C.mass_kg * tangential_ned, atol=1e-12)
    assert d[5] == pytest.approx(G - 8.0 * math.cos(alpha) / C.mass_kg, abs=1e-12)
    # the side force carries on into motion when integrated
    ws.tilt_rad[:] = tilt
    ws.thrust_n[:] = thrust
    _run(ws, C, thrust, tilt, 0.01)
    assert ws.rb[3:5] @ tangential_ned > 0.9 * 8.0 * math.sin(alpha) / C.mass_kg * 0.01


def test_motors_follow_a_first_order_lag_and_saturate():
    ws = _airborne(C0)
    cmd = np.full(6, 5.0)
    tau = AIRFRAME["motor_time_constant_s"]
    _run(ws, C0, cmd, np.zeros(6), tau)
    np.testing.assert_allclose(ws.thrust_n, 5.0 * (1.0 - math.exp(-1.0)), rtol=1e-9)
    _run(ws, C0, np.full(6, 100.0), np.zeros(6), 1.0)
    np.testing.assert_allclose(ws.thrust_n, AIRFRAME["max_thrust_n"], rtol=1e-6)


def test_failed_rotor_thrust_decays_with_the_motor_dynamics():
    ws = _airborne(C0)
    ws.thrust_n[:] = 5.0
    ws.thrust_factor[rotor_index(3)] = 0.0
    _run(ws, C0, np.full(6, 5.0), np.zeros(6), AIRFRAME["motor_time_constant_s"])
    assert ws.thrust_n[rotor_index(3)] == pytest.approx(5.0 * math.exp(-1.0), rel=1e-9)
    assert ws.thrust_n[rotor_index(2)] == pytest.approx(5.0)


def test_tilt_servo_moves_at_its_rate_and_stops_at_its_limit():
    ws = _airborne(C0)
    goal = np.zeros(6)
    goal[0] = math.radians(80.0)  # beyond the servo's range
    rate = math.radians(AIRFRAME["tilt_servo_rate_deg_s"])
    _run(ws, C0, np.zeros(6), goal, 0.1)
    assert ws.tilt_rad[0] == pytest.approx(rate * 0.1, rel=1e-9)
    _run(ws, C0, np.zeros(6), goal, 1.0)
    assert ws.tilt_rad[0] == pytest.approx(math.radians(AIRFRAME["tilt_servo_max_deg"]), rel=1e-12)


def test_ground_holds_the_vehicle_and_records_a_touchdown():
    ws = dyn.new_world_state(C0)
    _run(ws, C0, np.zeros(6), np.zeros(6), 2.0)
    # at rest on the gear, the spring carries the weight
    assert ws.rb[2] == pytest.approx(-C0.gear_height_m + C0.mass_kg * G / C0.ground_k, abs=1e-4)
    assert ws.contact[dyn.C_TOUCHDOWNS] == 0  # never airborne, no touchdown
    # dropped from 1 m: a touchdown at about sqrt(2 g h), and no rotor strike when level
    C = C0._replace(drag_h=0.0, drag_v=0.0)
    ws = dyn.new_world_state(C, pos_ned_m=(1.0, 2.0, -1.0 - C.gear_height_m))
    _run(ws, C, np.zeros(6), np.zeros(6), 2.0)
    assert ws.contact[dyn.C_TOUCHDOWNS] >= 1
    assert ws.contact[dyn.C_TD_VZ] == pytest.approx(math.sqrt(2 * G * 1.0), rel=0.02)
    assert (ws.contact[dyn.C_TD_X], ws.contact[dyn.C_TD_Y]) == pytest.approx((1.0, 2.0), abs=1e-6)
    assert ws.contact[dyn.C_ROTOR_STRIKE] == 0


def test_a_vehicle_falling_on_its_side_strikes_a_rotor():
    q = quat_from_euler(math.radians(70.0), 0.0, 0.0)
    ws = _airborne(C0, z=-2.0, q=q)
    _run(ws, C0, np.zeros(6), np.zeros(6), 1.0)
    assert ws.contact[dyn.C_ROTOR_STRIKE] == 1


def _flown_vehicle(step_sizes, ticks=250):
    """A vehicle that takes off and climbs for ``ticks`` runner ticks (more than one block of drawn noise), each
    advanced in ``step_sizes`` physics steps."""
    from onboard.sim.vehicle import SimVehicle

    v = SimVehicle(AIRFRAME, params.load("controller"), SIM, np.random.default_rng(42))
    v.takeoff(5.0)
    v.wind_ned_m_s[:] = (1.0, -0.5, 0.0)
    for _ in range(ticks):
        for n in step_sizes:
            v.advance(n)
        v.update_modes(v.block_steps * v.dt_s)
    return v


def test_a_tick_split_in_control_periods_flies_the_same_bit_for_bit():
    """The sensor noise is drawn ahead a block at a time and the kernel is called without the dispatcher's typing:
    a tick in one call or in one call per control period (as with the FDI bank) is the same flight."""
    whole = _flown_vehicle([SIM["physics_rate_hz"] // SIM["runner_rate_hz"]])
    split = _flown_vehicle([2] * (SIM["physics_rate_hz"] // SIM["runner_rate_hz"] // 2))
    assert whole.step_count == split.step_count and whole.ws.rb[2] < -1.0  # it flew
    for a, b in zip((*whole.ws, *whole.fs, whole.imu), (*split.ws, *split.fs, split.imu)):
        assert np.array_equal(a, b)


def test_the_kernels_kept_scratch_flies_as_a_fresh_one_through_failures_and_tilts():
    """The vehicle keeps the kernel's scratch from call to call (cached rotor axes, the allocation's QR factors and
    last solves, keyed by the numbers they were computed from): the same flight, bit for bit, as a vehicle whose
    scratch is fresh on every call, through a rotor failure (a saturated rotor: the other factorisation), a
    reconfiguration with a tilted rotor (another matrix, servos moving) and back to nominal."""
    from onboard.flight.geometry import FailureState
    from onboard.flight.reconfig import table_from_airframe
    from onboard.sim.vehicle import SimVehicle, new_work

    table = table_from_airframe(AIRFRAME)
    tilted = next(s for s in table.values() if s.tilted_rotor)
    flights, max_tilt = [], []
    for fresh in (False, True):
        v = SimVehicle(AIRFRAME, params.load("controller"), SIM, np.random.default_rng(7))
        tilt = 0.0
        v.takeoff(4.0)
        for tick in range(400):
            if tick == 150:
                v.set_rotor_factor(tilted.failed_rotor, 0.0)
                v.set_failure_state(FailureState(failed_rotor=tilted.failed_rotor))
            elif tick == 200:
                v.set_failure_state(tilted)
            elif tick == 330:
                v.set_rotor_factor(tilted.failed_rotor, 1.0)
                v.set_failure_state(FailureState())
            if fresh:
                v._work = new_work(v.geometry.n)
            v.step()
            tilt = max(tilt, float(np.abs(v.ws.tilt_rad).max()))
        flights.append(v)
        max_tilt.append(tilt)
    kept, fresh = flights
    # it flew, a servo tilted and went back
    assert kept.ws.rb[2] < -1.0 and max_tilt[0] > 0.05 and not np.any(kept.ws.tilt_rad)
    for a, b in zip((*kept.ws, *kept.fs, kept.imu), (*fresh.ws, *fresh.fs, fresh.imu)):
        assert np.array_equal(a, b)


def test_wind_gusts_follow_their_recurrence_with_one_draw_of_three_per_step():
    """The gusts drawn a block at a time are the recurrence drawn three normals at a time, bit for bit."""
    from onboard.sim.wind import WindModel

    w = WindModel(4.0, 30.0, 0.4, 1.5, 0.02, np.random.default_rng(9))
    rng = np.random.default_rng(9)
    a = math.radians(30.0)
    mean = np.array([-4.0 * math.cos(a), -4.0 * math.sin(a), 0.0])
    sigma = 0.4 * 4.0 * np.array([1.0, 1.0, 0.5])
    phi = math.exp(-0.02 / 1.5)
    gust = sigma * rng.standard_normal(3)
    for _ in range(1000):
        gust = phi * gust + math.sqrt(1.0 - phi * phi) * sigma * rng.standard_normal(3)
        assert np.array_equal(w.step(), mean + gust)


def test_an_airborne_start_hovers_where_it_starts_with_the_flight_computer_holding():
    """SimVehicle(start_ned_m=...): airborne at rest, every rotor at its share of the weight, the FC armed in position
    mode holding the point (the pad-descent-fault scenario's start); a later take-off to that height is done at once."""
    from onboard.msgs import FlightMode
    from onboard.sim.vehicle import SimVehicle

    v = SimVehicle(AIRFRAME, params.load("controller"), SIM, np.random.default_rng(4), start_ned_m=(3.0, -2.0, -10.0))
    assert v.airborne and v.mode == FlightMode.POSITION and not v.on_ground
    v.takeoff(10.0)
    for _ in range(100):  # 2 s
        v.step()
    assert v.mode == FlightMode.POSITION and v.touchdown() is None and not v.rotor_strike
    assert np.linalg.norm(v.ws.rb[dyn.POS] - (3.0, -2.0, -10.0)) < 0.1 and np.linalg.norm(v.ws.rb[dyn.VEL]) < 0.1
    assert np.allclose(v.ws.thrust_n, AIRFRAME["mass_kg"] * G / 6, rtol=0.05)
    with pytest.raises(ValueError, match="airborne start"):
        SimVehicle(AIRFRAME, params.load("controller"), SIM, np.random.default_rng(4), start_ned_m=(0.0, 0.0, -0.3))


def test_a_recorded_advance_shows_what_single_sub_steps_show_and_stops_at_a_trigger_altitude():
    """The lockstep world's sub-steps in one call: each record row is what the vehicle showed after advancing
    that far alone (the FDI sample's gyro and commands, the estimate's height, the truth, the touchdowns), bit
    for bit, and the call stops after the first row that finds the vehicle descending at or below the height."""
    from onboard.sim.vehicle import SimVehicle

    controller = params.load("controller")
    single, batched = (SimVehicle(AIRFRAME, controller, SIM, np.random.default_rng(7)) for _ in range(2))
    block, sub = single.block_steps, 2
    n = single.geometry.n
    stops = []
    for v in (single, batched):
        v.takeoff(3.0)
        v.wind_ned_m_s[:] = (2.0, 1.0, 0.0)
    for tick in range(400):
        if tick == 200:
            single.land()
            batched.land()
        rows = []
        for _ in range(block // sub):
            single.advance(sub)
            s = single
            rows.append(np.concatenate((s.imu[:3], s.fs.thrust_cmd, s.fs.tilt_cmd, s.fs.pos_est[2:3], s.ws.rb,
                                        s.ws.contact[dyn.C_TOUCHDOWNS:dyn.C_TOUCHDOWNS + 1])))
        rec = batched.advance_recorded(block, sub, stop_below_m=2.0)
        first = next((j for j, r in enumerate(rows) if -r[4 + 2 * n + 2] <= 2.0 and r[4 + 2 * n + 5] > 0.0), None)
        assert rec.shape[0] == (block // sub if first is None else first + 1)
        if first is not None:  # stopped there; the rest of the tick singly
            stops.append(tick)
            batched.advance(block - rec.shape[0] * sub)
        assert np.array_equal(rec, np.array(rows[:rec.shape[0]]))
        for v in (single, batched):
            v.update_modes(block * v.dt_s)
    assert any(t > 200 for t in stops) and not any(20 < t < 200 for t in stops)  # on the way down, not up
    assert single.step_count == batched.step_count
    for a, b in zip((*single.ws, *single.fs, single.imu), (*batched.ws, *batched.fs, batched.imu)):
        assert np.array_equal(a, b)
    with pytest.raises(ValueError, match="record every 3"):
        batched.advance_recorded(block, 3)
