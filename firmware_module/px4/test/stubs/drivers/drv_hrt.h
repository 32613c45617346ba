#pragma once
#include <stdint.h>
typedef uint64_t hrt_abstime;
hrt_abstime hrt_absolute_time();
namespace time_literals
{
constexpr hrt_abstime operator""_ms(unsigned long long v) { return v * 1000ULL; }
constexpr hrt_abstime operator""_s(unsigned long long v) { return v * 1000000ULL; }
constexpr hrt_abstime operator""_us(unsigned long long v) { return v; }
}
