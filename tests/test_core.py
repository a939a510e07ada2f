"""The flight core in lockstep: operator commands, their refusals, and the same flight twice, deterministically.

The core is driven here as :mod:`onboard.sim.scenarios` drives it: a simulated flight computer behind
the flight-link interface, stepped by hand. A link that says it is not simulated stands in for a
real vehicle's (the capabilities are what the core reads).
"""

from __future__ import annotations

import numpy as np
import pytest

from onboard import params
from onboard.bus import Bus
from onboard.commands import (Abort, ClearFault, CommandError, Hold, InjectFault, Land, SetLandingParams,
                              StartMission, UploadMission)
from onboard.core.flight import FlightCore
from onboard.links import LinkCapabilities
from onboard.mission import parse_mission
from onboard.msgs import Event, FaultKind, FlightMode
from onboard.sim.link import SimFlightLink
from onboard.sim.vehicle import SimVehicle
from onboard.sim.wind import WindModel
from onboard.vision.camera import sr305_camera

MISSION = """frame: local
items:
  - takeoff: {alt_m: 4}
  - waypoint: {north_m: 3, east_m: 0, alt_m: 4, hold_s: 0.5}
  - land: {north_m: 3, east_m: 0}
"""
PS = {k: params.load(k) for k in ("airframe", "controller", "sim", "fdi", "landing")}


class HardwareLikeLink(SimFlightLink):
    """The simulated flight computer behind a link that says it is real (no free fault injection)."""

    capabilities = LinkCapabilities(fdi_samples=True, motor_commands=True)


class LossOnlyLink(SimFlightLink):
    """A simulated link that, like MAVLink, can only switch a motor off."""

    capabilities = LinkCapabilities(simulated=True, fdi_samples=True, fault_kinds=frozenset({FaultKind.LOSS}))


def _world(link_cls=SimFlightLink, seed: int = 0, **core_kw):
    v = SimVehicle(PS["airframe"], PS["controller"], PS["sim"], np.random.default_rng(seed))
    link = link_cls(v)
    bus = Bus()
    events: list[Event] = []
    bus.subscribe("events", lambda _t, e: events.append(e))
    core = FlightCore(link, sr305_camera(), bus, airframe=PS["airframe"], controller=PS["controller"],
                      fdi=PS["fdi"], landing=PS["landing"], has_camera=False, **core_kw)
    return v, link, core, events


def _fly(v, link, core, seconds: float, wind=None, until=lambda: False) -> None:
    """Step the world and the core as the lockstep flight does (FDI at 250 Hz, the core at the runner rate),
    for ``seconds`` of sim time or until ``until()``."""
    sub = PS["sim"]["physics_rate_hz"] // PS["fdi"]["fdi_rate_hz"]
    t_end = v.t_s + seconds
    while v.t_s < t_end - 1e-9 and not until():
        if wind is not None:
            v.wind_ned_m_s[:] = wind.step()
        for _ in range(v.block_steps // sub):
            v.advance(sub)
            core.fdi(link.fdi_sample())
        v.update_modes(v.block_steps * v.dt_s)
        core.step(link.vehicle_state())


def test_commands_on_the_ground_are_refused_with_a_reason():
    v, link, core, _ = _world()
    for cmd in (Land(), Abort(), Hold()):
        with pytest.raises(CommandError, match="on the ground") as info:
            core.handle(cmd)
        assert info.value.status == 409
    with pytest.raises(CommandError, match="no mission loaded") as info:
        core.handle(StartMission())
    assert info.value.status == 404
    with pytest.raises(CommandError, match="unknown command") as info:
        core.handle("land")  # a string is not a command
    assert info.value.status == 400
    assert v.mode == FlightMode.DISARMED  # nothing reached the vehicle


def test_a_real_vehicle_refuses_fault_injection_unless_allowed():
    v, link, core, events = _world(HardwareLikeLink)
    with pytest.raises(CommandError, match="--allow-faults") as info:
        core.handle(InjectFault(3))
    assert info.value.status == 403 and v.ws.thrust_factor[2] == 1.0 and not core.injected
    v, link, core, events = _world(HardwareLikeLink, allow_faults=True)
    assert core.handle(InjectFault(3))["rotor"] == 3 and v.ws.thrust_factor[2] == 0.0
    assert core.handle(ClearFault())["cleared"] is True and v.ws.thrust_factor[2] == 1.0
    assert [e.text for e in events if e.kind == "fault"] == ["rotor 3: total loss injected", "faults cleared"]


def test_a_link_that_cannot_carry_a_fault_kind_refuses_it_before_sending():
    v, link, core, _ = _world(LossOnlyLink)
    with pytest.raises(CommandError, match="only loss faults, not loe") as info:
        core.handle(InjectFault(2, FaultKind.LOE, 0.5))
    assert info.value.status == 409 and v.ws.thrust_factor[1] == 1.0


def test_a_mission_mode_the_link_does_not_have_is_refused_at_start():
    with pytest.raises(ValueError, match="cannot hand a mission to the flight computer"):
        _world(fc_mission=True)


def test_landing_parameters_are_checked_by_their_specs():
    _, _, core, _ = _world()
    assert core.handle(SetLandingParams({"gain_h_1_s": 1.5})) == {"landing.gain_h_1_s": 1.5}
    with pytest.raises(ValueError):
        core.handle(SetLandingParams({"gain_h_1_s": -1.0}))
    assert core.landing_params["gain_h_1_s"] == 1.5


def test_a_landing_in_progress_flies_on_with_changed_parameters():
    _, _, core, _ = _world()
    core.loop.active = True  # as when the last leg hands over to the landing loop
    rel = np.array([1.0, 0.0, -5.0])  # 1 m north of the pad, 5 m up
    before = core.loop.controller._horizontal(rel)
    core.handle(SetLandingParams({"gain_h_1_s": 0.5}))
    after = core.loop.controller._horizontal(rel)
    assert before[0] == pytest.approx(-1.5) and after[0] == pytest.approx(-0.5)  # max_speed 1.5 bounded the first
    with pytest.raises(ValueError, match="is above 'max_descent_m_s'"):
        core.handle(SetLandingParams({"min_descent_m_s": 0.9}))
    assert core.loop.controller.p["min_descent_m_s"] == 0.15


def _mission_flight(seed: int):
    v, link, core, events = _world(seed=seed)
    wind = WindModel.from_params(PS["sim"].with_values(wind_speed_m_s=2.0), v.block_steps * v.dt_s,
                                 np.random.default_rng(seed + 100))
    up = core.handle(UploadMission(parse_mission(MISSION, "yaml", "test mission")))
    assert up["waypoints"] == 1 and up["precision_landing"] is True  # but no camera here: a plain landing
    core.handle(StartMission())
    with pytest.raises(CommandError, match="is flying") as info:
        core.handle(StartMission())
    assert info.value.status == 409
    _fly(v, link, core, 30.0, wind, until=lambda: core.reached_t is not None)
    assert core.state == "waypoint" and core.legs[core.leg_i].kind == "waypoint"  # holding at the waypoint
    core.handle(InjectFault(4))
    _fly(v, link, core, 40.0, wind)
    return v, core, events


def test_a_mission_with_a_fault_is_flown_the_same_twice():
    v, core, events = _mission_flight(seed=4)
    texts = [(e.kind, e.text) for e in events]
    kinds = [k for k, _ in texts]
    assert kinds[0] == "mode" and texts[0][1] == "mission started: take-off to 4 m"
    assert ("waypoint", "reached waypoint 1 at [3.0, 0.0, -4.0]") in texts  # numbered from 1
    assert ("fault", "rotor 4: total loss injected") in texts and ("fdi", "rotor 4 identified as failed") in texts
    assert any(k == "reconfigure" and "rotor 4 failed" in t for k, t in texts)
    assert ("mode", "land") in texts and texts[-1] == ("landed", "landed, disarmed")
    assert core.state == "landed" and core.false_alarms == 0
    fdi = core.fdi_summary()
    assert fdi["identified_rotor"] == 4 and 0.0 < fdi["identification_latency_s"] < 0.5
    assert np.hypot(*(v.ws.rb[0:2] - np.array([3.0, 0.0]))) < 0.5  # landed at the land point
    # the same seed, the same flight: every event at the same time, the same figures
    v2, core2, events2 = _mission_flight(seed=4)
    assert events2 == events and core2.fdi_summary() == fdi and np.array_equal(v2.ws.rb, v.ws.rb)


def test_landing_step_on_an_observation_steps_the_loop_once_per_state():
    """In real time the loop steps when an observation arrives; the telemetry step after it does not step it again at
    the same vehicle time (the estimator would count a backward prediction), and a newer state steps it again."""
    v, link, core, _ = _world()
    st = link.vehicle_state()
    assert core.landing_step(st) is False  # no landing loop armed: nothing to step
    core.loop_armed = True
    calls = []
    core.loop.control = lambda t, *a: calls.append(t)
    assert core.landing_step(st) is True and calls == [st.t_s]
    assert core.landing_step(st) is False  # not newer than the loop's last step
    core.step(st)
    assert calls == [st.t_s] and core.loop.estimator.stats["bad_predict"] == 0
    v.advance(v.ctrl_div)
    st2 = link.vehicle_state()
    core.step(st2)
    assert calls == [st.t_s, st2.t_s]


def test_the_realtime_runner_takes_each_fdi_sample_as_it_arrives():
    """`onboard run --sim`'s world paced by the wall clock: the runner's bank takes each 250 Hz sample as the world
    makes it (4 ms after its gyro time, the end of its control period), not at the next 20 ms telemetry tick (which
    would leave the samples 12 ms behind on the median), and reports its latencies on the vehicle clock."""
    import time

    from onboard.sim.realtime import build_sim_runner

    bus = Bus()
    world, runner = build_sim_runner(bus, camera_source="none", seed=1)
    world.start()
    runner.start()
    try:
        t_end = time.monotonic() + 120.0
        while world.ticks == 0 and time.monotonic() < t_end:  # the first step may compile the simulator
            time.sleep(0.05)
        runner.command(UploadMission(parse_mission(MISSION, "yaml", "test mission")))
        runner.command(StartMission())
        world.speed = 4.0  # the climb four times faster than real time
        t_end = time.monotonic() + 60.0
        while not (runner.core.state == "waypoint" and world.vehicle.t_s > 6.0) and time.monotonic() < t_end:
            time.sleep(0.02)
        world.speed = 1.0
        time.sleep(0.3)
        runner.fdi_lag_s.clear()
        time.sleep(0.5)
        runner.command(InjectFault(2))
        t_end = time.monotonic() + 10.0
        while runner.core.bank.decision.handled_rotor is None and time.monotonic() < t_end:
            time.sleep(0.02)
        report = runner.report()
    finally:
        runner.stop(land_timeout_s=0.0)
        world.stop()
    fdi = report["fdi"]
    rt = fdi["realtime"]
    print(f"sim runner FDI (vehicle clock): {rt}")
    assert fdi["identified_rotor"] == 2 and fdi["handled_rotor"] == 2, fdi
    assert rt["sample_lag_ms"]["n"] > 100 and 3.9 <= rt["sample_lag_ms"]["median"] < 10.0, rt
    assert rt["samples_between_ticks"] > 0.1 * rt["samples"], rt  # on wakes of their own (waiting for the ticks: 0)
    assert fdi["identification_latency_s"] + 0.004 - 1e-9 <= rt["identification_latency_s"] < 0.1, (fdi, rt)
