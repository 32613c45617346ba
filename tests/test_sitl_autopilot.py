"""The autopilot's message handling without sockets: real pymavlink frames in, frames out."""

from __future__ import annotations

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mav

from sitl.autopilot import Autopilot
from sitl.scenario import resolve

GCS = mav.MAVLink(None, srcSystem=255, srcComponent=190)


def roundtrip(msg):
    """Pack as a GCS would and parse back: the vehicle sees exactly what a link delivers."""
    return mav.MAVLink(None).parse_char(msg.pack(GCS))


def replies(ap, msg):
    parser = mav.MAVLink(None)
    out = []
    for buf in ap.handle(roundtrip(msg)):
        out.extend(parser.parse_buffer(buf) or [])
    return out


def cmd(ap, command, *params):
    p = list(params) + [0.0] * (7 - len(params))
    return replies(ap, mav.MAVLink_command_long_message(1, 1, command, 0, *p))


def run(ap, seconds):
    for _ in range(int(round(seconds / ap.dt))):
        ap.tick()
    sent = mav.MAVLink(None).parse_buffer(b"".join(ap.out)) or []
    ap.out.clear()
    return sent


@pytest.fixture
def ap():
    return Autopilot(resolve("no-drop"), seed=0, pilot="none")


def test_message_interval_get_set_disable(ap):
    r = cmd(ap, mav.MAV_CMD_GET_MESSAGE_INTERVAL, mav.MAVLINK_MSG_ID_ATTITUDE)
    assert r[0].result == mav.MAV_RESULT_ACCEPTED and r[1].interval_us == 20000
    cmd(ap, mav.MAV_CMD_SET_MESSAGE_INTERVAL, mav.MAVLINK_MSG_ID_ATTITUDE, -1)
    types = {m.get_type() for m in run(ap, 1.0)}
    assert "ATTITUDE" not in types and "RC_CHANNELS" in types
    r = cmd(ap, mav.MAV_CMD_GET_MESSAGE_INTERVAL, mav.MAVLINK_MSG_ID_ATTITUDE)
    assert r[1].interval_us == -1
    cmd(ap, mav.MAV_CMD_SET_MESSAGE_INTERVAL, mav.MAVLINK_MSG_ID_ATTITUDE, 100000)  # 10 Hz
    n = sum(m.get_type() == "ATTITUDE" for m in run(ap, 2.0))
    assert n == pytest.approx(20, abs=1)
    # faster than the physics is clamped to one per step, not an error
    r = cmd(ap, mav.MAV_CMD_SET_MESSAGE_INTERVAL, mav.MAVLINK_MSG_ID_ATTITUDE, 1)
    assert r[0].result == mav.MAV_RESULT_ACCEPTED
    assert sum(m.get_type() == "ATTITUDE" for m in run(ap, 0.1)) == pytest.approx(20, abs=1)


def test_release_paths_and_gripper_grab(ap):
    assert cmd(ap, mav.MAV_CMD_DO_GRIPPER, 1, mav.GRIPPER_ACTION_GRAB)[0].result == 0
    assert cmd(ap, mav.MAV_CMD_DO_GRIPPER, 1, 7)[0].result == mav.MAV_RESULT_DENIED
    assert not ap.dyn.released
    r = replies(ap, mav.MAVLink_param_set_message(1, 1, b"SIM_PLD_REL", 1.0,
                                                 mav.MAV_PARAM_TYPE_INT32))
    assert r[0].param_value == 1.0 and ap.dyn.released
    assert any(b"Payload released" in b for b in ap.out)
    assert ap.truth()["drop"]["source"] == "param SIM_PLD_REL"
    grab = cmd(ap, mav.MAV_CMD_DO_GRIPPER, 1, mav.GRIPPER_ACTION_GRAB)
    assert grab[0].result == mav.MAV_RESULT_DENIED  # cannot re-attach in flight


def test_param_changes_reach_plant_and_truth(ap):
    before = ap.dyn.current_model("altitude")
    replies(ap, mav.MAVLink_param_set_message(1, 1, b"SIM_ALT_DLY", 0.2,
                                              mav.MAV_PARAM_TYPE_REAL32))
    assert ap.dyn.current_model("altitude").delay == pytest.approx(0.2)
    assert ap.dyn.current_model("altitude").T == pytest.approx(before.T)
    replies(ap, mav.MAVLink_param_set_message(1, 1, b"RCMAP_ROLL", 6,
                                              mav.MAV_PARAM_TYPE_INT32))
    truth = ap.truth()
    assert truth["channels"]["roll"]["rc_channel"] == 6
    assert truth["channels"]["altitude"]["before"]["delay"] == pytest.approx(0.2)
    assert [e["name"] for e in truth["events"]] == ["SIM_ALT_DLY", "RCMAP_ROLL"]
    # Read-only parameters refuse a set (answer with the unchanged value).
    r = replies(ap, mav.MAVLink_param_set_message(1, 1, b"SIM_DT", 0.01,
                                                  mav.MAV_PARAM_TYPE_REAL32))
    assert r[0].param_value == pytest.approx(0.005)
    assert replies(ap, mav.MAVLink_param_set_message(1, 1, b"NO_SUCH", 1.0, 9)) == []


def test_rc_override_on_remapped_channel_moves_roll(ap):
    replies(ap, mav.MAVLink_param_set_message(1, 1, b"RCMAP_ROLL", 6,
                                              mav.MAV_PARAM_TYPE_INT32))
    chans = [65535] * 8
    chans[5] = 2000  # RC6 is roll now
    for _ in range(10):
        replies(ap, mav.MAVLink_rc_channels_override_message(1, 1, *chans, *([0] * 10)))
        run(ap, 0.1)
    assert ap.dyn.outputs()["roll"] > 0.4
    assert ap.pwm[5] == 2000


def test_unknown_and_foreign_messages_are_ignored(ap):
    assert replies(ap, mav.MAVLink_param_request_list_message(9, 1)) == []
    assert replies(ap, mav.MAVLink_mission_request_list_message(9, 1, 0)) == []
    assert replies(ap, mav.MAVLink_named_value_float_message(0, b"x", 1.0)) == []
    r = replies(ap, mav.MAVLink_mission_count_message(1, 1, 3, 0))
    assert r[0].type == mav.MAV_MISSION_UNSUPPORTED
