target_sources(octbench_core PRIVATE pose_metrics.cpp)
