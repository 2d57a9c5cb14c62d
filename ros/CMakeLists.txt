# ROS 1 layer (DESIGN.md: thin, like apps/ and python/): bag input for `mapdiff sequence --bag`
# and mapdiff_node. Debian's ROS packages (scripts/setup.sh) ship catkin-generated CMake configs;
# they are found here, in this directory, so that the compile definitions they add
# (ROS_PACKAGE_NAME, ROSCONSOLE_BACKEND_LOG4CXX) stay out of the core's targets.
#
# rosbag's config reaches pluginlib's ament_cmake_core, which runs Python scripts that import
# Debian's ament_package: only /usr/bin/python3 sees it (the pyenv python3 on PATH does not).
if(NOT Python3_EXECUTABLE AND EXISTS /usr/bin/python3)
  set(Python3_EXECUTABLE /usr/bin/python3 CACHE FILEPATH "Python with Debian's modules")
endif()
find_package(roscpp REQUIRED)
find_package(rosbag REQUIRED)
# Message packages are header-only beyond roscpp_serialization (in roscpp's libraries); their
# CMake configs would pull in catkin itself (which switches BUILD_SHARED_LIBS on), so only their
# headers are looked for.
foreach(header sensor_msgs/PointCloud2.h geometry_msgs/PoseStamped.h nav_msgs/Odometry.h
               visualization_msgs/MarkerArray.h)
  string(MAKE_C_IDENTIFIER ${header} var)
  find_path(MAPDIFF_ROS_${var} ${header} REQUIRED)
  list(APPEND ros_message_dirs ${MAPDIFF_ROS_${var}})
endforeach()
list(REMOVE_DUPLICATES ros_message_dirs)
set(ros_include_dirs ${roscpp_INCLUDE_DIRS} ${rosbag_INCLUDE_DIRS} ${ros_message_dirs})
list(REMOVE_DUPLICATES ros_include_dirs)

# The conversions, the bag reader and the node's ROS-free logic. bag_reader.hpp holds no ROS
# type, so the CLI's sources include no ROS header.
add_library(mapdiff_ros STATIC cloud_msg.cpp bag_reader.cpp change_node.cpp)
add_library(mapdiff::ros ALIAS mapdiff_ros)
target_include_directories(mapdiff_ros PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
target_include_directories(mapdiff_ros SYSTEM PUBLIC ${ros_include_dirs})
target_compile_options(mapdiff_ros PRIVATE ${MAPDIFF_WARNINGS})
target_link_libraries(mapdiff_ros PUBLIC mapdiff::io mapdiff::methods mapdiff::align ${roscpp_LIBRARIES}
                                         ${rosbag_LIBRARIES})

add_executable(mapdiff_node mapdiff_node.cpp)
target_compile_options(mapdiff_node PRIVATE ${MAPDIFF_WARNINGS})
target_link_libraries(mapdiff_node PRIVATE mapdiff::ros)

if(MAPDIFF_BUILD_TESTS)
  add_subdirectory(tests)
endif()
