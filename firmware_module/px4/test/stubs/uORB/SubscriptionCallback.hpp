#pragma once
#include "Subscription.hpp"
#include <px4_platform_common/px4_work_queue/ScheduledWorkItem.hpp>
namespace uORB
{
class SubscriptionCallbackWorkItem : public Subscription
{
public:
	SubscriptionCallbackWorkItem(px4::ScheduledWorkItem *item, const orb_metadata *meta,
				     uint8_t instance = 0);
	bool registerCallback();
	void unregisterCallback();
};
}
