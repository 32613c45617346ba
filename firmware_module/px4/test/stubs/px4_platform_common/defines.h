#pragma once
#include <math.h>
#define PX4_OK 0
#define PX4_ERROR (-1)
#define __EXPORT
