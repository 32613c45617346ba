#pragma once
#include "uORB.h"
namespace uORB
{
class Subscription
{
public:
	explicit Subscription(const orb_metadata *meta, uint8_t instance = 0);
	bool updated();
	bool update(void *dst);
	bool copy(void *dst);
};
}
