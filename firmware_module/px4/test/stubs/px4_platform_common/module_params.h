#pragma once
#include <stdint.h>
namespace px4
{
namespace params
{
enum ParamId { MAVID_EN, MAVID_BW, MAVID_TFORGET, MAVID_EXC, MAVID_SHIFT };
}
}
template <px4::params::ParamId P> struct ParamInt { int32_t get() const; };
template <px4::params::ParamId P> struct ParamFloat { float get() const; };
class ModuleParams
{
public:
	explicit ModuleParams(ModuleParams *parent);
	virtual ~ModuleParams() = default;
	void updateParams();
};
#define MAVID_STUB_EAT(...) __VA_ARGS__
#define MAVID_STUB_DECL(x) MAVID_STUB_EAT x;
#define MAVID_STUB_N(_1, _2, _3, _4, _5, _6, _7, _8, N, ...) N
#define MAVID_STUB_1(a) MAVID_STUB_DECL(a)
#define MAVID_STUB_2(a, ...) MAVID_STUB_DECL(a) MAVID_STUB_1(__VA_ARGS__)
#define MAVID_STUB_3(a, ...) MAVID_STUB_DECL(a) MAVID_STUB_2(__VA_ARGS__)
#define MAVID_STUB_4(a, ...) MAVID_STUB_DECL(a) MAVID_STUB_3(__VA_ARGS__)
#define MAVID_STUB_5(a, ...) MAVID_STUB_DECL(a) MAVID_STUB_4(__VA_ARGS__)
#define MAVID_STUB_CAT(a, b) a##b
#define MAVID_STUB_SEL(n) MAVID_STUB_CAT(MAVID_STUB_, n)
#define DEFINE_PARAMETERS(...) \
	MAVID_STUB_SEL(MAVID_STUB_N(__VA_ARGS__, 8, 7, 6, 5, 4, 3, 2, 1))(__VA_ARGS__)
