/*
 * Maps PX4 topics to the seven mavid channel samples (stick u, response y, sample time).
 * Header-only and templated on the topic structs, so the same code compiles in PX4 (with the
 * generated uORB structs) and on the host with stub structs (px4/test/adapter_test.cpp).
 * No identification logic here: that is all in core/mavid_id.c.
 *
 * Channels (u = stick in -1..1, y = response; signs are carried by the gain k):
 *   ROLL      roll stick     -> roll angle [rad]           (vehicle_attitude)
 *   PITCH     pitch stick    -> pitch angle [rad]          (vehicle_attitude)
 *   YAW_RATE  yaw stick      -> yaw rate [rad/s]           (vehicle_angular_velocity)
 *   CLIMB     throttle stick -> climb rate -vz [m/s]       (vehicle_local_position)
 *   ALTITUDE  throttle stick -> height -z [m]              (vehicle_local_position)
 *   FORWARD   pitch stick    -> body-forward speed [m/s]   (vehicle_local_position)
 *   LATERAL   roll stick     -> body-right speed [m/s]     (vehicle_local_position)
 */
#pragma once

#include <math.h>
#include <stdint.h>

namespace mavid_px4
{

enum Channel : uint8_t { ROLL = 0, PITCH, YAW_RATE, CLIMB, ALTITUDE, FORWARD, LATERAL, NUM_CHANNELS };

static constexpr const char *channel_name(int c)
{
	return c == ROLL ? "roll" : c == PITCH ? "pitch" : c == YAW_RATE ? "yaw_rate" :
	       c == CLIMB ? "climb" : c == ALTITUDE ? "altitude" : c == FORWARD ? "forward" :
	       c == LATERAL ? "lateral" : "?";
}

struct Sample {
	uint64_t t_us{0};   // sample time of the response [us since boot]
	float u{NAN};
	float y{NAN};
	bool fresh{false};  // a new response sample to feed this cycle
};

struct Sticks {
	float roll{NAN}, pitch{NAN}, yaw{NAN}, throttle{NAN};
	bool valid{false};
};

template <class ManualControl>
inline Sticks sticks_from(const ManualControl &m)
{
	Sticks s;
	s.valid = m.valid;
	s.roll = m.roll;
	s.pitch = m.pitch;
	s.yaw = m.yaw;
	s.throttle = m.throttle;
	return s;
}

// Roll and pitch angles [rad] of a Hamilton quaternion q = (w, x, y, z), body to NED.
inline void roll_pitch(const float q[4], float &roll, float &pitch)
{
	const float w = q[0], x = q[1], y = q[2], z = q[3];
	roll = atan2f(2.f * (w * x + y * z), 1.f - 2.f * (x * x + y * y));
	float s = 2.f * (w * y - z * x);
	s = s > 1.f ? 1.f : (s < -1.f ? -1.f : s);
	pitch = asinf(s);
}

// A stick missing (invalid manual control) makes u NaN: the core ignores and counts it.
inline float stick_or_nan(const Sticks &s, float v) { return s.valid ? v : NAN; }

template <class Attitude>
inline void from_attitude(const Sticks &s, const Attitude &att, Sample out[NUM_CHANNELS])
{
	float roll, pitch;
	roll_pitch(att.q, roll, pitch);
	out[ROLL] = Sample{att.timestamp_sample, stick_or_nan(s, s.roll), roll, true};
	out[PITCH] = Sample{att.timestamp_sample, stick_or_nan(s, s.pitch), pitch, true};
}

template <class AngularVelocity>
inline void from_angular_velocity(const Sticks &s, const AngularVelocity &av, Sample out[NUM_CHANNELS])
{
	out[YAW_RATE] = Sample{av.timestamp_sample, stick_or_nan(s, s.yaw), av.xyz[2], true};
}

template <class LocalPosition>
inline void from_local_position(const Sticks &s, const LocalPosition &lp, Sample out[NUM_CHANNELS])
{
	const float thr = stick_or_nan(s, s.throttle);
	const uint64_t t = lp.timestamp_sample;
	out[CLIMB] = Sample{t, thr, lp.v_z_valid ? -lp.vz : NAN, true};
	out[ALTITUDE] = Sample{t, thr, lp.z_valid ? -lp.z : NAN, true};
	// NED velocity rotated into the heading frame: forward along the nose, right positive.
	const float c = cosf(lp.heading), sn = sinf(lp.heading);
	const bool ok = lp.v_xy_valid && isfinite(lp.heading);
	out[FORWARD] = Sample{t, stick_or_nan(s, s.pitch), ok ? c * lp.vx + sn * lp.vy : NAN, true};
	out[LATERAL] = Sample{t, stick_or_nan(s, s.roll), ok ? -sn * lp.vx + c * lp.vy : NAN, true};
}

// Channels fed from the attitude-rate stream (the others come at the position rate).
inline bool attitude_stream(int c) { return c == ROLL || c == PITCH || c == YAW_RATE; }

// Enable bitmask parameter (MAVID_EN): bit c enables channel c.
inline bool enabled(int32_t mask, int c) { return (mask >> c) & 1; }

} // namespace mavid_px4
