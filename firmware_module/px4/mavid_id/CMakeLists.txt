# mavid_id: on-board identification of the vehicle's second-order channel dynamics.
# Drop this folder into PX4-Autopilot/src/modules/mavid_id with the portable core beside it
# (core/mavid_id.c, core/mavid_id.h; see firmware_module/README.md). In the mavid repository
# the core lives two levels up, which is used when core/ is absent here.
if(EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/core/mavid_id.c)
	set(MAVID_CORE_DIR ${CMAKE_CURRENT_SOURCE_DIR}/core)
else()
	set(MAVID_CORE_DIR ${CMAKE_CURRENT_SOURCE_DIR}/../../core)
endif()

px4_add_module(
	MODULE modules__mavid_id
	MAIN mavid_id
	COMPILE_FLAGS
		-ffp-contract=off
	INCLUDES
		${MAVID_CORE_DIR}
	SRCS
		MavidId.cpp
		MavidId.hpp
		mavid_px4_adapter.hpp
		${MAVID_CORE_DIR}/mavid_id.c
		${MAVID_CORE_DIR}/mavid_id.h
	DEPENDS
		px4_work_queue
	MODULE_CONFIG
		module.yaml
	)
