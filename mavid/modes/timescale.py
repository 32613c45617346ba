"""How much stick movement makes a segment, in units of the channel's time scale.

mavid.segments' defaults (2 s rolling-std window, 1 s / 3 s padding, 2 s merge gap, 4 s
minimum) are 4, 2, 6, 4 and 8 times a time scale TAU_DEFAULT = 0.5 s: the settling time of
an angle, climb-rate or velocity response (closed-loop T 0.2-1.5 s) fits in the padding
and a segment holds a manoeuvre and its settling several times over.

The body-rate channels of the rate modes (ACRO: stick -> roll/pitch rate) are the fastest
loops of a multicopter: ArduCopter's rate PIDs (ATC_RAT_RLL_*/ATC_RAT_PIT_*, 400 Hz, input
filters ~20 Hz) and ACRO's rate-target shaping give closed-loop T ~0.05-0.2 s, so their
time scale is TAU_RATE = 0.125 s and every rule shrinks 4x: a 0.5 s window finds a 1 s
flip, a 1 s segment still spans 5-20 T. The yaw rate keeps the default: yaw authority is
the rotors' drag torque, an order of magnitude weaker, and its loop (ATC_RAT_YAW_*, 2.5 Hz
error filter) is as slow as the angle loops.

The threshold (0.05 stick std) is not scaled: it is what separates a manoeuvre from RC
jitter and trim, whatever the channel. A segment is never shorter than MIN_SEGMENT_SAMPLES
samples of the channel's grid (the estimator needs 20; two halves need 40).
"""

from __future__ import annotations

TAU_DEFAULT = 0.5  # s: the time scale mavid.segments' defaults are made for
TAU_RATE = 0.125  # s: the roll/pitch body-rate loops
TIME_SCALE = {"roll_rate": TAU_RATE, "pitch_rate": TAU_RATE}
MIN_SEGMENT_SAMPLES = 40
# rule -> multiple of the time scale (mavid.segments.find_segments' keywords)
MULTIPLES = {"window": 4.0, "pad_before": 2.0, "pad_after": 6.0, "merge_gap": 4.0,
             "min_length": 8.0}


def time_scale(channel: str) -> float:
    """The response time scale [s] the channel's segment rules are made for."""
    return TIME_SCALE.get(channel, TAU_DEFAULT)


def segment_rules(channel: str, dt: float) -> dict[str, float]:
    """find_segments keywords for `channel` sampled every dt [s]: {} for the default time
    scale (mavid.segments' defaults), else every duration scaled to the channel's (the
    minimum length never below MIN_SEGMENT_SAMPLES samples)."""
    tau = time_scale(channel)
    if tau == TAU_DEFAULT:
        return {}
    kw = {name: m * tau for name, m in MULTIPLES.items()}
    kw["min_length"] = max(kw["min_length"], MIN_SEGMENT_SAMPLES * dt)
    return kw
