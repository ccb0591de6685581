add_subdirectory(architectures)
add_subdirectory(datasets)
add_subdirectory(methods)
add_subdirectory(reporters)
