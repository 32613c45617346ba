#pragma once
#include "uORB.h"
namespace uORB
{
template <class T> class Publication
{
public:
	explicit Publication(const orb_metadata *meta);
	bool publish(const T &data);
};
}
