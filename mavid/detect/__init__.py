"""Detection of an abrupt change of the dynamics (a payload drop), offline and online.

    profile = change_profile(t, u, y, bandwidth=1 / T, delay=d)   # one channel (scan.py)
    det = detect_change([profile, ...])                            # all channels (joint.py)
    det.detected, det.t, det.interval, det.direction
    alarm = OnlineChangeDetector(DetectorConfig(bandwidth=1 / T)).update(t, u, y)  # online.py

`mavid.drop.detect_drop` runs the offline search over a log's channels; `mavid.drop` then
fits each side and reads the physics (a drop lowers T on every affected channel).
"""

from mavid.detect.joint import (
    CHANNEL_LEVEL,
    DEFAULT_THRESHOLD,
    INTERVAL_LR,
    MIN_CHANNELS,
    Detection,
    detect_change,
)
from mavid.detect.online import Alarm, DetectorConfig, OnlineChangeDetector
from mavid.detect.scan import ChangeProfile, change_profile, excited_mask, regressors

__all__ = ["CHANNEL_LEVEL", "DEFAULT_THRESHOLD", "INTERVAL_LR", "MIN_CHANNELS", "Alarm",
           "ChangeProfile", "Detection", "DetectorConfig", "OnlineChangeDetector",
           "change_profile", "detect_change", "excited_mask", "regressors"]
