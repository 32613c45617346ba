#pragma once
#include <uORB/uORB.h>
struct manual_control_setpoint_s {
	uint64_t timestamp, timestamp_sample;
	bool valid;
	uint8_t data_source;
	float roll, pitch, yaw, throttle, flaps, aux1, aux2, aux3, aux4, aux5, aux6;
	bool sticks_moving;
};
ORB_DECLARE(manual_control_setpoint);
