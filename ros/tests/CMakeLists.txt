# ROS layer tests (built only with MAPDIFF_BUILD_ROS): the PointCloud2 conversion, `mapdiff
# sequence --bag` against `--scans --poses` on the same simulated sortie, the node's per-cloud
# logic, and the node itself against a roscore when one can be started.
find_package(GTest REQUIRED)
include(GoogleTest)
foreach(name test_ros_cloud_msg test_ros_bag test_ros_node)
  add_executable(${name} ${name}.cpp)
  target_compile_options(${name} PRIVATE ${MAPDIFF_WARNINGS})
  target_compile_definitions(${name} PRIVATE MAPDIFF_CLI="$<TARGET_FILE:mapdiff>"
                                             MAPDIFF_NODE="$<TARGET_FILE:mapdiff_node>"
                                             MAPDIFF_PC2_TOOL="${CMAKE_CURRENT_SOURCE_DIR}/pc2_tool.py")
  target_include_directories(${name} PRIVATE ${PROJECT_SOURCE_DIR}/tests)
  target_link_libraries(${name} PRIVATE mapdiff::ros mapdiff::io mapdiff::methods
                                        GTest::gtest_main nlohmann_json::nlohmann_json)
  add_dependencies(${name} mapdiff mapdiff_node)
  gtest_discover_tests(${name} DISCOVERY_TIMEOUT 60 PROPERTIES TIMEOUT 300)
endforeach()
