/*
 * mavid_id: PX4 work-queue module running the mavid identification core (core/mavid_id.c)
 * on the seven stick-to-response channels. Runs on every vehicle_attitude update, feeds the
 * samples the adapter builds, publishes mavid_estimate at 10 Hz and logs payload-shift events.
 * All estimation logic is in the portable core; this class only moves data.
 */
#pragma once

#include <drivers/drv_hrt.h>
#include <lib/perf/perf_counter.h>
#include <px4_platform_common/defines.h>
#include <px4_platform_common/module.h>
#include <px4_platform_common/module_params.h>
#include <px4_platform_common/px4_work_queue/ScheduledWorkItem.hpp>
#include <systemlib/mavlink_log.h>
#include <uORB/Publication.hpp>
#include <uORB/Subscription.hpp>
#include <uORB/SubscriptionCallback.hpp>
#include <uORB/SubscriptionInterval.hpp>
#include <uORB/topics/manual_control_setpoint.h>
#include <uORB/topics/mavid_estimate.h>
#include <uORB/topics/parameter_update.h>
#include <uORB/topics/vehicle_angular_velocity.h>
#include <uORB/topics/vehicle_attitude.h>
#include <uORB/topics/vehicle_local_position.h>

#include "mavid_id.h"
#include "mavid_px4_adapter.hpp"

using namespace time_literals;

class MavidId : public ModuleBase<MavidId>, public ModuleParams, public px4::ScheduledWorkItem
{
public:
	MavidId();
	~MavidId() override;

	/** @see ModuleBase */
	static int task_spawn(int argc, char *argv[]);
	/** @see ModuleBase */
	static int custom_command(int argc, char *argv[]);
	/** @see ModuleBase */
	static int print_usage(const char *reason = nullptr);

	bool init();
	int print_status() override;

private:
	void Run() override;
	void configure();
	void feed(const mavid_px4::Sample samples[mavid_px4::NUM_CHANNELS], bool attitude_side);
	void publish_and_check(hrt_abstime now);
	mavid_shared *_shared_of(int c) { return mavid_px4::attitude_stream(c) ? &_shared_att : &_shared_pos; }

	static constexpr int NCH = mavid_px4::NUM_CHANNELS;

	// One coefficient cache per sample stream: attitude-rate channels and position-rate
	// channels arrive with different steps, and the cache holds one step.
	mavid_shared _shared_att{};
	mavid_shared _shared_pos{};
	mavid_chan _chan[NCH] {};
	mavid_estimate _est[NCH] {};
	mavid_estimate _ref[NCH] {};  // reference estimate of the payload-shift test
	bool _have_ref[NCH] {};
	uint32_t _shift_events{0};
	int32_t _enabled{0};
	mavid_px4::Sticks _sticks{};
	hrt_abstime _last_publish{0};

	uORB::Publication<mavid_estimate_s> _estimate_pub{ORB_ID(mavid_estimate)};
	orb_advert_t _mavlink_log_pub{nullptr};

	uORB::SubscriptionCallbackWorkItem _attitude_sub{this, ORB_ID(vehicle_attitude)};
	uORB::Subscription _manual_sub{ORB_ID(manual_control_setpoint)};
	uORB::Subscription _local_position_sub{ORB_ID(vehicle_local_position)};
	uORB::Subscription _angular_velocity_sub{ORB_ID(vehicle_angular_velocity)};
	uORB::SubscriptionInterval _parameter_update_sub{ORB_ID(parameter_update), 1_s};

	perf_counter_t _loop_perf{perf_alloc(PC_ELAPSED, MODULE_NAME ": cycle")};
	perf_counter_t _read_perf{perf_alloc(PC_ELAPSED, MODULE_NAME ": read-out")};

	DEFINE_PARAMETERS(
		(ParamInt<px4::params::MAVID_EN>) _param_enabled,
		(ParamFloat<px4::params::MAVID_BW>) _param_bandwidth,
		(ParamFloat<px4::params::MAVID_TFORGET>) _param_forgetting,
		(ParamFloat<px4::params::MAVID_EXC>) _param_excitation,
		(ParamFloat<px4::params::MAVID_SHIFT>) _param_shift
	)
};
