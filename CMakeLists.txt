cmake_minimum_required(VERSION 3.22)
project(mapdiff VERSION 0.1.0 LANGUAGES C CXX)

set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)
if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()
set(CMAKE_RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/bin)
set(CMAKE_LIBRARY_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/lib)
set(CMAKE_ARCHIVE_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/lib)

option(MAPDIFF_BUILD_TESTS "Build the unit tests" ON)
option(MAPDIFF_BUILD_BENCH "Build the Google Benchmark cases" ON)
option(MAPDIFF_BUILD_FUZZ "Build libFuzzer targets (needs clang)" OFF)
option(MAPDIFF_WERROR "Treat warnings as errors" OFF)
# ROS 1 (Debian's ros-desktop-dev, librosbag-dev): `mapdiff sequence --bag` and mapdiff_node.
# On by default when rosbag's headers are there; ros/CMakeLists.txt finds the rest.
find_path(MAPDIFF_ROSBAG_HEADER rosbag/bag.h)
if(MAPDIFF_ROSBAG_HEADER)
  set(ros_default ON)
else()
  set(ros_default OFF)
endif()
option(MAPDIFF_BUILD_ROS "Build ROS 1 bag input and mapdiff_node" ${ros_default})

find_package(Eigen3 3.3 REQUIRED NO_MODULE)
find_package(TBB REQUIRED)
find_package(nanoflann REQUIRED)
find_package(CLI11 REQUIRED)
find_package(nlohmann_json 3 REQUIRED)
find_path(TSL_HOPSCOTCH_INCLUDE_DIR tsl/hopscotch_map.h REQUIRED)
# liblzf (Debian liblzf-dev) is the LZF codec PCD's binary_compressed uses.
find_path(LZF_INCLUDE_DIR lzf.h PATH_SUFFIXES liblzf REQUIRED)
find_library(LZF_LIBRARY lzf REQUIRED)
# OctoMap (Debian liboctomap-dev) reads .bt/.ot maps; only mapdiff_io sees it, never core.
find_package(octomap 1.9 REQUIRED)

set(MAPDIFF_WARNINGS -Wall -Wextra -Wpedantic)
if(MAPDIFF_WERROR)
  list(APPEND MAPDIFF_WARNINGS -Werror)
endif()

if(MAPDIFF_BUILD_FUZZ)
  # Instrument every layer for coverage and memory errors, not only the fuzz drivers.
  add_compile_options(-fsanitize=fuzzer-no-link,address,undefined -g)
  add_link_options(-fsanitize=address,undefined)
endif()

# One static library per layer; dependencies point inward (DESIGN.md).
function(mapdiff_layer name)
  cmake_parse_arguments(L "" "" "DEPS" ${ARGN})
  file(GLOB sources CONFIGURE_DEPENDS ${PROJECT_SOURCE_DIR}/src/mapdiff/${name}/*.cpp)
  add_library(mapdiff_${name} STATIC ${sources})
  add_library(mapdiff::${name} ALIAS mapdiff_${name})
  target_include_directories(mapdiff_${name} PUBLIC ${PROJECT_SOURCE_DIR}/src)
  target_compile_options(mapdiff_${name} PRIVATE ${MAPDIFF_WARNINGS})
  set_target_properties(mapdiff_${name} PROPERTIES POSITION_INDEPENDENT_CODE ON)
  target_link_libraries(mapdiff_${name} PUBLIC ${L_DEPS})
endfunction()

mapdiff_layer(core DEPS Eigen3::Eigen TBB::tbb)
target_include_directories(mapdiff_core SYSTEM PUBLIC ${TSL_HOPSCOTCH_INCLUDE_DIR})
target_link_libraries(mapdiff_core PRIVATE nanoflann::nanoflann)
mapdiff_layer(io DEPS mapdiff::core)
target_include_directories(mapdiff_io SYSTEM PRIVATE ${LZF_INCLUDE_DIR})
target_link_libraries(mapdiff_io PRIVATE ${LZF_LIBRARY})
target_include_directories(mapdiff_io SYSTEM PRIVATE ${OCTOMAP_INCLUDE_DIRS})
target_link_libraries(mapdiff_io PRIVATE ${OCTOMAP_LIBRARIES})
mapdiff_layer(eval DEPS mapdiff::core)
mapdiff_layer(methods DEPS mapdiff::core)
# align reads its settings through the methods layer's parameter tables (align/params.hpp).
mapdiff_layer(align DEPS mapdiff::core mapdiff::methods)
# The simulator ray-casts with Embree 3 (Debian libembree-dev); only mapdiff_sim sees it.
find_package(embree 3 REQUIRED)
mapdiff_layer(sim DEPS mapdiff::core)
target_link_libraries(mapdiff_sim PRIVATE embree)

if(MAPDIFF_BUILD_ROS)
  add_subdirectory(ros)
endif()

add_executable(mapdiff apps/mapdiff.cpp)
file(GLOB app_sources CONFIGURE_DEPENDS ${PROJECT_SOURCE_DIR}/apps/cli/*.cpp)
target_sources(mapdiff PRIVATE ${app_sources})
target_compile_options(mapdiff PRIVATE ${MAPDIFF_WARNINGS})
# mapdiff bench plots its curves with this script (MAPDIFF_PLOT_SCRIPT in the environment wins).
target_compile_definitions(mapdiff PRIVATE
                           MAPDIFF_PLOT_SCRIPT="${PROJECT_SOURCE_DIR}/scripts/plot_curves.py")
target_link_libraries(mapdiff PRIVATE mapdiff::io mapdiff::eval mapdiff::methods mapdiff::sim
                                      mapdiff::align CLI11::CLI11 nlohmann_json::nlohmann_json)
if(MAPDIFF_BUILD_ROS)
  target_compile_definitions(mapdiff PRIVATE MAPDIFF_WITH_ROS=1)
  target_link_libraries(mapdiff PRIVATE mapdiff::ros)
else()
  target_compile_definitions(mapdiff PRIVATE MAPDIFF_WITH_ROS=0)
endif()

# The Python module (python/): pybind11 against Debian's /usr/bin/python3, where python3-numpy
# and python3-pytest are, unless -DPython3_EXECUTABLE names another: CMake would otherwise take
# the first python3 on PATH (here a pyenv build that cannot see Debian's modules).
if(NOT Python3_EXECUTABLE AND EXISTS /usr/bin/python3)
  set(Python3_EXECUTABLE /usr/bin/python3 CACHE FILEPATH "Python for the bindings and their tests")
endif()
find_package(Python3 3.8 COMPONENTS Interpreter Development.Module QUIET)
if(Python3_FOUND)
  find_package(pybind11 2.6 CONFIG QUIET)
endif()
set(python_default OFF)
if(Python3_FOUND AND pybind11_FOUND AND NOT MAPDIFF_BUILD_FUZZ)
  set(python_default ON)
endif()
option(MAPDIFF_BUILD_PYTHON "Build the Python module (ON when pybind11 is found)" ${python_default})
if(MAPDIFF_BUILD_PYTHON AND NOT (Python3_FOUND AND pybind11_FOUND))
  message(FATAL_ERROR "MAPDIFF_BUILD_PYTHON needs Python 3 with its headers and pybind11 "
                      "(Debian: python3-dev pybind11-dev)")
endif()

if(MAPDIFF_BUILD_TESTS)
  enable_testing()
  add_subdirectory(tests)
endif()
if(MAPDIFF_BUILD_PYTHON)
  add_subdirectory(python)
endif()
if(MAPDIFF_BUILD_BENCH)
  add_subdirectory(bench)
endif()
if(MAPDIFF_BUILD_FUZZ)
  add_subdirectory(fuzz)
endif()
