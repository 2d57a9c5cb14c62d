find_package(GTest REQUIRED)
include(GoogleTest)

# Every tests/test_*.cpp is one test binary; tests find the real data through this path and skip
# with a message when it is absent.
get_filename_component(MAPDIFF_REAL_DATA ${PROJECT_SOURCE_DIR}/../shared/data/real ABSOLUTE)
file(GLOB test_sources CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/test_*.cpp)
foreach(src ${test_sources})
  get_filename_component(name ${src} NAME_WE)
  add_executable(${name} ${src})
  target_compile_options(${name} PRIVATE ${MAPDIFF_WARNINGS})
  target_compile_definitions(${name} PRIVATE MAPDIFF_REAL_DATA="${MAPDIFF_REAL_DATA}"
                                             MAPDIFF_CLI="$<TARGET_FILE:mapdiff>"
                                             MAPDIFF_WITH_ROS=$<BOOL:${MAPDIFF_BUILD_ROS}>)
  target_link_libraries(${name} PRIVATE mapdiff::io mapdiff::eval mapdiff::methods mapdiff::sim
                                        mapdiff::align
                                        GTest::gtest_main nlohmann_json::nlohmann_json)
  if(name MATCHES "^test_cli")
    add_dependencies(${name} mapdiff)  # these run the built CLI
  endif()
  if(name STREQUAL "test_occupancy")  # OctoMap itself is the oracle there
    target_include_directories(${name} SYSTEM PRIVATE ${OCTOMAP_INCLUDE_DIRS})
    target_link_libraries(${name} PRIVATE ${OCTOMAP_LIBRARIES})
  endif()
  gtest_discover_tests(${name} DISCOVERY_TIMEOUT 60 PROPERTIES TIMEOUT 300)
endforeach()
