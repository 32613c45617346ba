module_name: mavid_id
parameters:
  - group: mavid identification
    definitions:
      MAVID_EN:
        description:
          short: Channels to identify
          long: Bitmask of the channels the identifier runs on. Each enabled channel costs
            128 bytes of state and about 210 instructions per sample on a Cortex-M7.
        type: bitmask
        bit:
          0: roll
          1: pitch
          2: yaw rate
          3: climb rate
          4: altitude
          5: forward speed
          6: lateral speed
        default: 127
        min: 0
        max: 127
      MAVID_BW:
        description:
          short: State-variable filter bandwidth
          long: Bandwidth lambda of the filter lambda^2/(s+lambda)^2 applied to stick and
            response. Best near 1/T of the channels; higher amplifies noise bias, lower slows
            tracking. Changing it restarts the estimates.
        type: float
        unit: rad/s
        default: 3.0
        min: 0.1
        max: 50.0
        decimal: 2
      MAVID_TFORGET:
        description:
          short: Forgetting time
          long: Memory of the estimator's sums. Shorter tracks payload changes faster with
            wider intervals. Changing it restarts the estimates.
        type: float
        unit: s
        default: 20.0
        min: 1.0
        max: 600.0
        decimal: 1
      MAVID_EXC:
        description:
          short: Stick excitation threshold
          long: Standard deviation of the stick (over 1 s) below which the sums are frozen
            and the last estimate is held.
        type: float
        default: 0.02
        min: 0.0
        max: 0.5
        decimal: 3
      MAVID_SHIFT:
        description:
          short: Payload-shift threshold
          long: Relative change of a channel's time constant T, with non-overlapping 95 %
            intervals, that logs a payload-shift event. 0 disables the events.
        type: float
        default: 0.1
        min: 0.0
        max: 1.0
        decimal: 2
