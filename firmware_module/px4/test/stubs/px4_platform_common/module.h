#pragma once
#include <atomic>
#include <cstdio>
#define PX4_INFO(...) std::printf(__VA_ARGS__)
#define PX4_WARN(...) std::printf(__VA_ARGS__)
#define PX4_ERR(...) std::printf(__VA_ARGS__)
#define PRINT_MODULE_DESCRIPTION(s) (void)(s)
#define PRINT_MODULE_USAGE_NAME(a, b) (void)(a)
#define PRINT_MODULE_USAGE_COMMAND(a) (void)(a)
#define PRINT_MODULE_USAGE_DEFAULT_COMMANDS()
#ifndef MODULE_NAME
#define MODULE_NAME "mavid_id"
#endif
static constexpr int task_id_is_work_queue = -2;
template <class T>
class ModuleBase
{
public:
	virtual ~ModuleBase() = default;
	static int main(int argc, char *argv[]);
	virtual int print_status() { return 0; }
	bool should_exit() const;
	void exit_and_cleanup();
protected:
	static std::atomic<T *> _object;
	static int _task_id;
};
