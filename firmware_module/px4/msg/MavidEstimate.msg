# On-board identification of second-order channels y = k/(T^2 s^2 + 2 T zeta s + 1) u + bias
# (mavid_id module). Arrays are indexed by channel; values are NaN while not identifiable.

uint64 timestamp                # time since system start (microseconds)

uint8 NUM_CHANNELS = 7
uint8 CHANNEL_ROLL = 0          # roll stick -> roll angle [rad]
uint8 CHANNEL_PITCH = 1         # pitch stick -> pitch angle [rad]
uint8 CHANNEL_YAW_RATE = 2      # yaw stick -> yaw rate [rad/s]
uint8 CHANNEL_CLIMB = 3         # throttle -> climb rate [m/s]
uint8 CHANNEL_ALTITUDE = 4      # throttle -> height [m]
uint8 CHANNEL_FORWARD = 5       # pitch stick -> forward speed [m/s]
uint8 CHANNEL_LATERAL = 6       # roll stick -> lateral speed [m/s]

uint8 STATE_NOT_IDENTIFIABLE = 0
uint8 STATE_TRACKING = 1        # stick excited: estimate follows the recent past
uint8 STATE_HOLDING = 2         # stick still: sums frozen, last estimate held

uint8 REASON_NONE = 0
uint8 REASON_MIN_INFO = 1       # not enough excited samples yet
uint8 REASON_SINGULAR = 2       # the input does not excite the model
uint8 REASON_P1_NONPOS = 3      # T^2 estimate <= 0
uint8 REASON_CI_WIDE = 4        # T interval still too wide

uint8 enabled_mask              # MAVID_EN at the time of publication
uint8[7] state
uint8[7] reason
float32[7] time_constant        # T [s]
float32[7] time_constant_lo     # 95 % interval of T [s]
float32[7] time_constant_hi
float32[7] damping              # zeta [-]
float32[7] gain                 # k [response unit per stick unit]
float32[7] bias                 # response offset [response unit]
float32[7] n_eff                # forgotten count of excited samples
uint16[7] rejected              # samples ignored (NaN/inf, non-increasing time)
uint32 shift_events             # payload-shift events logged since start
