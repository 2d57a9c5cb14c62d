# libFuzzer targets, one per reader: fuzz/fuzz_*.cpp. Configure with
#   CC=clang CXX=clang++ cmake -B build-fuzz -DMAPDIFF_BUILD_FUZZ=ON
# (scripts/fuzz.sh does this and runs each target for a short time).
if(NOT CMAKE_CXX_COMPILER_ID MATCHES "Clang")
  message(WARNING "MAPDIFF_BUILD_FUZZ needs clang; fuzz targets skipped")
  return()
endif()
file(GLOB fuzz_sources CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/fuzz_*.cpp)
foreach(src ${fuzz_sources})
  get_filename_component(name ${src} NAME_WE)
  add_executable(${name} ${src})
  target_compile_options(${name} PRIVATE -fsanitize=fuzzer,address,undefined)
  target_link_options(${name} PRIVATE -fsanitize=fuzzer,address,undefined)
  target_link_libraries(${name} PRIVATE mapdiff::io)
endforeach()
