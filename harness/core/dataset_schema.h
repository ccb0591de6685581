// The names inside a dataset file (docs/dataset-format.md), one set for the
// reader (dataset.cpp, dataset_preflight.cpp) and the writer
// (dataset_writer.cpp). Private to the core.
#pragma once

namespace octb::schema {

// links under the root group
inline constexpr const char* kVolumes = "volumes";  // uint8 [N, Z, Y, X], chunked per volume
inline constexpr const char* kPoses = "poses";      // float64 [N, 6]
inline constexpr const char* kSplits = "splits";    // group: train, val, test (int64 indices)
inline constexpr const char* kObjects = "objects";  // uint8 [N, K], occlusion sets
inline constexpr const char* kSourceFiles = "source_files";  // fixed-length strings [N]
inline constexpr const char* kVolumeCrc = "volume_crc32";    // uint32 [N]
inline constexpr const char* kSplitNames[] = {"train", "val", "test"};

// attributes of the root group
inline constexpr const char* kSchemaVersion = "schema_version";
inline constexpr const char* kSpacing = "spacing_mm";
inline constexpr const char* kFov = "fov_mm";
inline constexpr const char* kMarker = "marker";
inline constexpr const char* kSource = "source";
inline constexpr const char* kCreated = "created";
inline constexpr const char* kVersion = "octbench_version";
// attribute of /objects: the object types' names
inline constexpr const char* kNames = "names";

}  // namespace octb::schema
