#pragma once
namespace px4
{
struct wq_config_t { const char *name; };
namespace wq_configurations
{
extern const wq_config_t lp_default;
extern const wq_config_t test1;
}
class ScheduledWorkItem
{
public:
	ScheduledWorkItem(const char *name, const wq_config_t &config);
	virtual ~ScheduledWorkItem() = default;
	void ScheduleClear();
	void ScheduleOnInterval(unsigned interval_us);
protected:
	virtual void Run() = 0;
};
}
