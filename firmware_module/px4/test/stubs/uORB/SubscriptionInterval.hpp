#pragma once
#include "uORB.h"
namespace uORB
{
class SubscriptionInterval
{
public:
	SubscriptionInterval(const orb_metadata *meta, uint32_t interval_us = 0);
	bool updated();
	bool update(void *dst);
	bool copy(void *dst);
};
}
