"""Payload drop: when it happened (from the log's events, else detected) and how each channel's
dynamics changed, with the paper's physical reading.

    report = drop_report(log, channels)     # dict for `mavid analyze --json` key "drop", or None
    analysis = analyse_drop(log, channels)  # the same with the Identification objects (plots)

mavid.drop.events: the drop time from the log (one is_release rule for logs and live links);
mavid.drop.analysis: the pre/post fits and the reading; mavid.drop.render: the terminal table;
mavid.drop.plots: the figures. Times are seconds since FlightLog.t0, like the channels' t.
"""

from mavid.drop.analysis import (
    CHANGE_OF_DYNAMICS,
    GUARD,
    PAYLOAD_DROP,
    ChannelShift,
    DropAnalysis,
    analyse_drop,
    compare,
    detect_drop,
    drop_physics,
    drop_report,
    physical_reading,
)
from mavid.drop.events import (
    EV_GRIPPER_RELEASE,
    MAV_CMD_DO_GRIPPER,
    MAV_CMD_DO_SET_SERVO,
    RELEASE_TEXT,
    DropEvent,
    find_drop_event,
    is_release,
    payload_servos,
)

__all__ = ["CHANGE_OF_DYNAMICS", "EV_GRIPPER_RELEASE", "GUARD", "MAV_CMD_DO_GRIPPER",
           "MAV_CMD_DO_SET_SERVO", "PAYLOAD_DROP", "RELEASE_TEXT", "ChannelShift", "DropAnalysis",
           "DropEvent", "analyse_drop", "compare", "detect_drop", "drop_physics", "drop_report",
           "find_drop_event", "is_release", "payload_servos", "physical_reading"]
