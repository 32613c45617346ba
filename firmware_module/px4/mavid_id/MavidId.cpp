#include "MavidId.hpp"

using namespace mavid_px4;

MavidId::MavidId() :
	ModuleParams(nullptr),
	ScheduledWorkItem(MODULE_NAME, px4::wq_configurations::lp_default)
{
}

MavidId::~MavidId()
{
	perf_free(_loop_perf);
	perf_free(_read_perf);
}

bool MavidId::init()
{
	configure();

	if (!_attitude_sub.registerCallback()) {
		PX4_ERR("vehicle_attitude callback registration failed");
		return false;
	}

	return true;
}

void MavidId::configure()
{
	mavid_params p;
	mavid_params_default(&p);
	p.bandwidth = _param_bandwidth.get();
	p.forgetting_time = _param_forgetting.get();
	p.excitation = _param_excitation.get();
	p.rcond = 1e-6f;  // float32 resolution (see firmware_module/README.md)

	if (mavid_shared_init(&_shared_att, &p) != 0 || mavid_shared_init(&_shared_pos, &p) != 0) {
		PX4_ERR("invalid MAVID_BW/MAVID_TFORGET, using defaults");
		mavid_params_default(&p);
		p.rcond = 1e-6f;
		mavid_shared_init(&_shared_att, &p);
		mavid_shared_init(&_shared_pos, &p);
	}

	_enabled = _param_enabled.get();

	for (int c = 0; c < NCH; c++) {
		mavid_reset(&_chan[c]);
		_have_ref[c] = false;
	}
}

void MavidId::feed(const Sample samples[NCH], bool attitude_side)
{
	for (int c = 0; c < NCH; c++) {
		if (samples[c].fresh && attitude_stream(c) == attitude_side && enabled(_enabled, c)) {
			mavid_update(_shared_of(c), &_chan[c], samples[c].t_us, samples[c].u, samples[c].y);
		}
	}
}

void MavidId::Run()
{
	if (should_exit()) {
		_attitude_sub.unregisterCallback();
		exit_and_cleanup();
		return;
	}

	perf_begin(_loop_perf);

	if (_parameter_update_sub.updated()) {
		parameter_update_s update;
		_parameter_update_sub.copy(&update);
		const float bw = _param_bandwidth.get(), tf = _param_forgetting.get();
		const float exc = _param_excitation.get();
		const int32_t en = _param_enabled.get();
		updateParams();

		if (bw != _param_bandwidth.get() || tf != _param_forgetting.get()
		    || exc != _param_excitation.get() || en != _param_enabled.get()) {
			configure();  // the sums belong to one filter: restart on a change
		}
	}

	manual_control_setpoint_s manual;

	if (_manual_sub.update(&manual)) {
		_sticks = sticks_from(manual);
	}

	Sample samples[NCH] {};
	vehicle_attitude_s attitude;

	if (_attitude_sub.update(&attitude)) {
		from_attitude(_sticks, attitude, samples);
	}

	vehicle_angular_velocity_s angular_velocity;

	if (_angular_velocity_sub.update(&angular_velocity)) {
		from_angular_velocity(_sticks, angular_velocity, samples);
	}

	feed(samples, true);

	Sample pos_samples[NCH] {};
	vehicle_local_position_s local_position;

	if (_local_position_sub.update(&local_position)) {
		from_local_position(_sticks, local_position, pos_samples);
		feed(pos_samples, false);
	}

	const hrt_abstime now = hrt_absolute_time();

	if (now - _last_publish >= 100_ms) {
		_last_publish = now;
		publish_and_check(now);
	}

	perf_end(_loop_perf);
}

void MavidId::publish_and_check(hrt_abstime now)
{
	mavid_estimate_s msg{};
	msg.timestamp = now;
	msg.enabled_mask = static_cast<uint8_t>(_enabled & 0x7f);

	perf_begin(_read_perf);

	for (int c = 0; c < NCH; c++) {
		mavid_estimate &e = _est[c];

		if (enabled(_enabled, c)) {
			mavid_read(_shared_of(c), &_chan[c], &e);

		} else {
			e = mavid_estimate{};
			e.T = e.zeta = e.k = e.bias = e.T_lo = e.T_hi = NAN;
		}

		msg.state[c] = e.state;
		msg.reason[c] = e.reason;
		msg.time_constant[c] = e.T;
		msg.time_constant_lo[c] = e.T_lo;
		msg.time_constant_hi[c] = e.T_hi;
		msg.damping[c] = e.zeta;
		msg.gain[c] = e.k;
		msg.bias[c] = e.bias;
		msg.n_eff[c] = e.n_eff;
		const uint32_t rejected = (uint32_t)_chan[c].n_nonfinite + _chan[c].n_badtime;
		msg.rejected[c] = rejected > 0xffff ? 0xffff : (uint16_t)rejected;

		// Payload-shift test (the decision is the core's mavid_shift): against the first
		// tracking estimate, then against the estimate that raised the last event.
		if (e.state == MAVID_TRACKING && _param_shift.get() > 0.f) {
			if (!_have_ref[c]) {
				_ref[c] = e;
				_have_ref[c] = true;

			} else if (mavid_shift(_ref[c].T, 0.5f * (_ref[c].T_hi - _ref[c].T_lo), e.T,
					       0.5f * (e.T_hi - e.T_lo), _param_shift.get())) {
				_shift_events++;
				mavlink_log_warning(&_mavlink_log_pub, "mavid: payload shift on %s, T %.3f -> %.3f s",
						    channel_name(c), (double)_ref[c].T, (double)e.T);
				_ref[c] = e;
			}
		}
	}

	perf_end(_read_perf);
	msg.shift_events = _shift_events;
	_estimate_pub.publish(msg);
}

int MavidId::task_spawn(int argc, char *argv[])
{
	MavidId *instance = new MavidId();

	if (instance) {
		_object.store(instance);
		_task_id = task_id_is_work_queue;

		if (instance->init()) {
			return PX4_OK;
		}

	} else {
		PX4_ERR("alloc failed");
	}

	delete instance;
	_object.store(nullptr);
	_task_id = -1;
	return PX4_ERROR;
}

int MavidId::print_status()
{
	static const char *const states[] = {"not identifiable", "tracking", "holding"};
	PX4_INFO("state %u bytes per channel, enabled mask 0x%02x, %u payload-shift events",
		 (unsigned)sizeof(mavid_chan), (unsigned)_enabled, (unsigned)_shift_events);

	for (int c = 0; c < NCH; c++) {
		const mavid_estimate &e = _est[c];

		if (!enabled(_enabled, c)) {
			PX4_INFO("%-9s disabled", channel_name(c));
			continue;
		}

		PX4_INFO("%-9s %-16s T %.3f s [%.3f, %.3f] zeta %.3f k %.3f bias %.3f n %.0f rejected %u",
			 channel_name(c), states[e.state < 3 ? e.state : 0], (double)e.T, (double)e.T_lo,
			 (double)e.T_hi, (double)e.zeta, (double)e.k, (double)e.bias, (double)e.n_eff,
			 (unsigned)(_chan[c].n_nonfinite + _chan[c].n_badtime));
	}

	perf_print_counter(_loop_perf);
	perf_print_counter(_read_perf);
	return 0;
}

int MavidId::custom_command(int argc, char *argv[])
{
	return print_usage("unknown command");
}

int MavidId::print_usage(const char *reason)
{
	if (reason) {
		PX4_WARN("%s\n", reason);
	}

	PRINT_MODULE_DESCRIPTION(
		R"DESCR_STR(
### Description
Streaming identification of the vehicle's stick-to-response dynamics (mavid): for each of
roll, pitch, yaw rate, climb, altitude, forward and lateral speed, the time constant T,
damping zeta, gain k and bias of k/(T^2 s^2 + 2 T zeta s + 1), with 95 % intervals,
published as mavid_estimate. A change of T beyond MAVID_SHIFT logs a payload-shift event.
128 bytes and ~210 instructions per channel and sample on a Cortex-M7.
)DESCR_STR");

	PRINT_MODULE_USAGE_NAME("mavid_id", "estimator");
	PRINT_MODULE_USAGE_COMMAND("start");
	PRINT_MODULE_USAGE_DEFAULT_COMMANDS();
	return 0;
}

extern "C" __EXPORT int mavid_id_main(int argc, char *argv[])
{
	return MavidId::main(argc, argv);
}
