/*
 * Host check of the PX4 adapter with stub topic structs (same field names as PX4's generated
 * uORB structs): topic -> channel mapping, and a simulated roll channel flown through the
 * adapter into the core, as MavidId::Run does. Prints "OK <what>" lines, exit 0 on success.
 */
#include <cmath>
#include <cstdio>
#include <cstdlib>

#include "mavid_id.h"
#include "mavid_px4_adapter.hpp"

struct manual_control_setpoint_s {
	uint64_t timestamp;
	bool valid;
	float roll, pitch, yaw, throttle;
};
struct vehicle_attitude_s {
	uint64_t timestamp, timestamp_sample;
	float q[4];
};
struct vehicle_angular_velocity_s {
	uint64_t timestamp, timestamp_sample;
	float xyz[3];
};
struct vehicle_local_position_s {
	uint64_t timestamp, timestamp_sample;
	bool xy_valid, z_valid, v_xy_valid, v_z_valid;
	float x, y, z, vx, vy, vz, heading;
};

static int failures = 0;
static void check(bool ok, const char *what)
{
	std::printf("%s %s\n", ok ? "OK" : "FAIL", what);
	failures += !ok;
}

static void quat_from_euler(float r, float p, float y, float q[4])
{
	const float cr = cosf(r / 2), sr = sinf(r / 2), cp = cosf(p / 2), sp = sinf(p / 2);
	const float cy = cosf(y / 2), sy = sinf(y / 2);
	q[0] = cr * cp * cy + sr * sp * sy;
	q[1] = sr * cp * cy - cr * sp * sy;
	q[2] = cr * sp * cy + sr * cp * sy;
	q[3] = cr * cp * sy - sr * sp * cy;
}

int main()
{
	using namespace mavid_px4;
	manual_control_setpoint_s m{1000, true, 0.25f, -0.5f, 0.1f, 0.6f};
	const Sticks s = sticks_from(m);
	Sample out[NUM_CHANNELS] {};

	vehicle_attitude_s att{};
	att.timestamp_sample = 123456789ull;
	quat_from_euler(0.3f, -0.2f, 2.0f, att.q);
	from_attitude(s, att, out);
	check(std::fabs(out[ROLL].y - 0.3f) < 1e-5f && std::fabs(out[PITCH].y + 0.2f) < 1e-5f,
	      "attitude quaternion -> roll/pitch angles");
	check(out[ROLL].u == 0.25f && out[PITCH].u == -0.5f && out[ROLL].t_us == att.timestamp_sample,
	      "roll/pitch sticks and sample time");

	vehicle_angular_velocity_s av{0, 5555ull, {0.f, 0.f, -0.7f}};
	from_angular_velocity(s, av, out);
	check(out[YAW_RATE].y == -0.7f && out[YAW_RATE].u == 0.1f, "yaw stick -> yaw rate");

	vehicle_local_position_s lp{};
	lp.timestamp_sample = 777ull;
	lp.xy_valid = lp.z_valid = lp.v_xy_valid = lp.v_z_valid = true;
	lp.z = -12.f;
	lp.vz = -1.5f;
	lp.vx = 0.f;
	lp.vy = 2.f;              // flying east ...
	lp.heading = 1.5707964f;  // ... facing east: all forward
	from_local_position(s, lp, out);
	check(std::fabs(out[FORWARD].y - 2.f) < 1e-5f && std::fabs(out[LATERAL].y) < 1e-5f,
	      "NED velocity -> forward/lateral in the heading frame");
	check(out[ALTITUDE].y == 12.f && out[CLIMB].y == 1.5f && out[CLIMB].u == 0.6f,
	      "local z/vz -> height/climb, throttle stick");
	lp.v_z_valid = false;
	from_local_position(s, lp, out);
	check(std::isnan(out[CLIMB].y), "invalid estimate -> NaN sample (ignored by the core)");
	manual_control_setpoint_s lost{0, false, 0.f, 0.f, 0.f, 0.f};
	from_attitude(sticks_from(lost), att, out);
	check(std::isnan(out[ROLL].u), "invalid manual control -> NaN stick");
	check(enabled(0x41, ROLL) && enabled(0x41, LATERAL) && !enabled(0x41, PITCH),
	      "MAVID_EN bitmask");

	// A roll channel T = 0.3 s, zeta = 0.6, k = 0.5 rad at 250 Hz through adapter and core.
	mavid_params p;
	mavid_params_default(&p);
	p.rcond = 1e-6f;
	mavid_shared sh;
	mavid_chan ch;
	mavid_shared_init(&sh, &p);
	mavid_reset(&ch);
	const double T = 0.3, z = 0.6, k = 0.5, h = 0.004;
	double x0 = 0, x1 = 0, u = 0;
	unsigned seed = 1;
	for (int i = 0; i < 250 * 60; i++) {
		if (i % 300 == 0) {
			seed = seed * 1103515245u + 12345u;
			u = ((seed >> 16) % 1000) / 1000.0 - 0.5;
		}
		manual_control_setpoint_s mi{0, true, (float)u, 0.f, 0.f, 0.f};
		vehicle_attitude_s ai{};
		ai.timestamp_sample = 10000000ull + (uint64_t)i * 4000u;
		quat_from_euler((float)x0, 0.f, 0.f, ai.q);
		from_attitude(sticks_from(mi), ai, out);
		mavid_update(&sh, &ch, out[ROLL].t_us, out[ROLL].u, out[ROLL].y);
		for (int sub = 0; sub < 40; sub++) {  // plant integrated finer than the sampling
			const double dt = h / 40, a = (k * u - x0 - 2 * z * T * x1) / (T * T);
			x0 += dt * x1;
			x1 += dt * a;
		}
	}
	mavid_estimate e;
	mavid_read(&sh, &ch, &e);
	std::printf("roll estimate: state %d T %.4f zeta %.4f k %.4f\n", e.state, (double)e.T,
		    (double)e.zeta, (double)e.k);
	check(e.state != MAVID_NOT_IDENTIFIABLE && std::fabs(e.T - 0.3f) < 0.01f &&
	      std::fabs(e.zeta - 0.6f) < 0.03f && std::fabs(e.k - 0.5f) < 0.01f,
	      "simulated roll channel identified through the adapter");
	check(mavid_shift(0.30f, 0.005f, 0.36f, 0.005f, 0.1f) == 1 &&
	      mavid_shift(0.30f, 0.005f, 0.31f, 0.005f, 0.1f) == 0 &&
	      mavid_shift(0.30f, 0.05f, 0.36f, 0.05f, 0.1f) == 0,
	      "payload-shift decision (core)");
	return failures ? 1 : 0;
}
