#pragma once
#include <stdint.h>
struct orb_metadata { const char *name; };
#define ORB_ID(name) (&__orb_##name)
#define ORB_DECLARE(name) extern const orb_metadata __orb_##name
