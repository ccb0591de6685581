target_sources(octbench_core PRIVATE ${CMAKE_CURRENT_LIST_DIR}/cnn.cpp ${CMAKE_CURRENT_LIST_DIR}/zhang_woern.cpp
                                    ${CMAKE_CURRENT_LIST_DIR}/feature_registration.cpp
                                    ${CMAKE_CURRENT_LIST_DIR}/marker_model.cpp)
