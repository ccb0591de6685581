// Compiles the plugins' shared precompiled header (plugins/CMakeLists.txt).
