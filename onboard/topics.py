"""Every topic of the bus, with its message type: the one list publishers, the log, the API and the
dashboard agree on.

A topic carries exactly one message class of :mod:`onboard.msgs`. :class:`onboard.bus.Bus` refuses
a message on an unknown topic or of another class; :func:`decode` turns the API stream's JSON back
into the message (the client and the dashboard read typed messages, not dicts).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from onboard.msgs import (AllocationStatus, CameraFrame, Event, FaultEvent, FdiStatus, FlightReport, ImuSample,
                          LandingStatus, MissionWaypoints, MotorCommands, MotorThrusts, PadObservation, PadTruth,
                          PositionSetpoint, VehicleState, VelocitySetpoint, Wind, from_dict)


@dataclass(frozen=True)
class Topic:
    name: str
    type: type
    description: str
    logged: bool = True  # written to the flight log as itself (camera frames: only as thinned foxglove images)
    event: bool = False  # every message matters: never rate-limited or dropped on the stream


_ALL = (
    Topic("fc/vehicle_state", VehicleState, "the flight computer's state estimate"),
    Topic("truth/vehicle_state", VehicleState, "simulation: the true state"),
    Topic("sensors/imu", ImuSample, "the newest IMU sample"),
    Topic("fc/motor_commands", MotorCommands, "thrust and tilt commands of the allocation"),
    Topic("truth/motor_thrusts", MotorThrusts, "simulation: the rotors' true thrust and tilt"),
    Topic("fc/allocation_status", AllocationStatus, "the allocation's failure state and saturation"),
    Topic("fc/position_setpoint", PositionSetpoint, "the position the mission flies to"),
    Topic("companion/velocity_setpoint", VelocitySetpoint, "the landing controller's velocity set-point"),
    Topic("truth/wind", Wind, "simulation: the wind"),
    Topic("faults", FaultEvent, "faults injected and cleared", event=True),
    Topic("fdi/status", FdiStatus, "the observer bank's residuals and decision"),
    Topic("vision/pad", PadObservation, "the pad seen in a camera frame"),
    Topic("truth/pad", PadTruth, "simulation: where the pad lies"),
    Topic("landing/status", LandingStatus, "the landing controller's phase and estimate"),
    Topic("events", Event, "what a person should know happened", event=True),
    Topic("mission/waypoints", MissionWaypoints, "the uploaded mission's waypoints and land point"),
    Topic("camera/frame", CameraFrame, "a reduced camera frame with the markers found", logged=False),
    Topic("report", FlightReport, "the flight report at the end of a lockstep flight"),
)

TOPICS: dict[str, Topic] = {t.name: t for t in _ALL}
_BY_TYPE: dict[type, str] = {}
for _t in _ALL:
    _BY_TYPE.setdefault(_t.type, _t.name)

#: the topics that are events: never rate-limited, never dropped
EVENT_TOPICS = frozenset(t.name for t in _ALL if t.event)


class TopicError(ValueError):
    pass


def check(topic: str, msg: Any) -> None:
    """Raise TopicError unless ``msg`` is the message class of ``topic``."""
    t = TOPICS.get(topic)
    if t is None:
        raise TopicError(f"unknown topic {topic!r} (onboard.topics lists them)")
    if type(msg) is not t.type:
        raise TopicError(f"topic {topic!r} carries {t.type.__name__}, not {type(msg).__name__}")


def topic_of(cls: type) -> str:
    """The topic a message class is published on where it has one obvious topic (the first listed)."""
    return _BY_TYPE[cls]


def decode(topic: str, data: dict) -> Any:
    """The message of ``topic`` from its JSON dict (as the API's stream sends it); ValueError names what is wrong."""
    t = TOPICS.get(topic)
    if t is None:
        raise TopicError(f"unknown topic {topic!r}")
    return from_dict(t.type, data)
