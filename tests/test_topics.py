"""The topic registry: one message type per topic, refused otherwise, and every topic's message comes back
from the API stream's JSON as the same message (onboard.topics.decode)."""

from __future__ import annotations

import json

import pytest

from onboard.bus import Bus
from onboard.client import decode_frame
from onboard.msgs import CameraFrame, Event, FaultEvent, FaultKind, FrameMarker, MissionWaypoints, to_dict
from onboard.topics import EVENT_TOPICS, TOPICS, TopicError, decode
from test_log import one_of_each

EXTRA = {
    "camera/frame": CameraFrame(2.0, 1280, 720, "/9j/4AAQ", (FrameMarker(7, ((1.5, 2.0), (3.0, 2.0), (3.0, 4.5),
                                                                              (1.5, 4.5))),)),
    "mission/waypoints": MissionWaypoints(2.0, ((15.0, 0.0, -10.0),), (30.0, 10.0)),
}


def _examples() -> dict[str, object]:
    """A message for every registered topic: the log test's one-of-each where the class matches, else EXTRA."""
    by_type = {}
    for _topic, msg in one_of_each(2.0):
        by_type.setdefault(type(msg), msg)
    return {name: EXTRA.get(name, by_type.get(t.type)) for name, t in TOPICS.items()}


@pytest.mark.parametrize("topic", sorted(TOPICS))
def test_every_topic_round_trips_through_the_stream_encoding(topic):
    msg = _examples()[topic]
    assert msg is not None, f"no example message for {topic}"
    text = json.dumps({"topic": topic, "msg": to_dict(msg)}, allow_nan=False)  # as onboard.api sends it
    assert decode(topic, json.loads(text)["msg"]) == msg
    assert decode_frame(text) == (topic, msg)


def test_the_bus_refuses_unknown_topics_and_other_message_types():
    bus = Bus()
    bus.publish("events", Event(1.0, "mode", "hold"))
    with pytest.raises(TopicError, match="unknown topic 'event'"):
        bus.publish("event", Event(1.0, "mode", "hold"))
    with pytest.raises(TopicError, match="carries FaultEvent, not Event"):
        bus.publish("faults", Event(1.0, "fault", "rotor 3"))
    with pytest.raises(TopicError, match="carries Event, not dict"):
        bus.publish("events", {"t_s": 1.0, "kind": "mode", "text": "hold"})
    bus.publish("faults", FaultEvent(1.0, 3, FaultKind.LOSS, 0.0))
    assert bus.latest("faults").rotor == 3


def test_decode_names_what_is_wrong():
    with pytest.raises(ValueError, match="unknown field"):
        decode("events", {"t_s": 1.0, "kind": "mode", "text": "x", "colour": "red"})
    with pytest.raises(ValueError):
        decode("fc/vehicle_state", {"t_s": 1.0})
    assert EVENT_TOPICS == {"events", "faults"}
