target_sources(octbench_core PRIVATE ${CMAKE_CURRENT_LIST_DIR}/tables.cpp)
