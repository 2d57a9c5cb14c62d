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
                                        mapdiff::align mapdiff::view
                                        GTest::gtest_main nlohmann_json::nlohmann_json)
  if(name MATCHES "^test_cli")
    add_dependencies(${name} mapdiff)  # these run the built CLI
  endif()
  if(name STREQUAL "test_cli_report")  # the page tests skip without the viewer
    target_compile_definitions(${name} PRIVATE MAPDIFF_HAVE_VIEWER=$<BOOL:${MAPDIFF_HAVE_VIEWER}>)
  endif()
  if(name STREQUAL "test_occupancy")  # OctoMap itself is the oracle there
    target_include_directories(${name} SYSTEM PRIVATE ${OCTOMAP_INCLUDE_DIRS})
    target_link_libraries(${name} PRIVATE ${OCTOMAP_LIBRARIES})
  endif()
  gtest_discover_tests(${name} DISCOVERY_TIMEOUT 60 PROPERTIES TIMEOUT 300)
endforeach()

# The report page in headless Chromium (tests/report/report_test.mjs, playwright-core from
# web/node_modules): skipped with a message when node, the npm packages (so the viewer) or
# chromium are missing.
find_program(MAPDIFF_NODE node)
set(MAPDIFF_CHROMIUM /usr/bin/chromium CACHE FILEPATH "Chromium for the report page test")
if(MAPDIFF_NODE AND MAPDIFF_HAVE_VIEWER)
  add_test(NAME report_browser
           COMMAND ${MAPDIFF_NODE} ${CMAKE_CURRENT_SOURCE_DIR}/report/report_test.mjs
                   --mapdiff $<TARGET_FILE:mapdiff> --chromium ${MAPDIFF_CHROMIUM}
                   --work ${CMAKE_CURRENT_BINARY_DIR}/report_browser)
else()
  add_test(NAME report_browser COMMAND ${CMAKE_COMMAND} -E echo
           "SKIPPED: mapdiff was built without the report viewer (node, npm ci in web/)")
endif()
set_tests_properties(report_browser PROPERTIES SKIP_REGULAR_EXPRESSION "SKIPPED:" TIMEOUT 300)
