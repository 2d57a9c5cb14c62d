find_package(benchmark REQUIRED)
file(GLOB bench_sources CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/bench_*.cpp)
foreach(src ${bench_sources})
  get_filename_component(name ${src} NAME_WE)
  add_executable(${name} ${src})
  target_compile_options(${name} PRIVATE ${MAPDIFF_WARNINGS})
  target_link_libraries(${name} PRIVATE mapdiff::io mapdiff::eval mapdiff::methods mapdiff::sim
                                        benchmark::benchmark)
endforeach()
