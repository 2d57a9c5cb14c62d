# The Python module `mapdiff` (pybind11): a package folder build/python/mapdiff/ with
# __init__.py and the compiled _core, importable with PYTHONPATH=build/python and installed by
# `cmake --install` into MAPDIFF_PYTHON_INSTALL_DIR.

file(GLOB python_sources CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/src/*.cpp)
# NO_EXTRAS: no LTO (slow to link on a small machine, nothing to gain across a thin layer).
pybind11_add_module(mapdiff_python MODULE NO_EXTRAS ${python_sources})
set(package_dir ${PROJECT_BINARY_DIR}/python/mapdiff)
set_target_properties(mapdiff_python PROPERTIES OUTPUT_NAME _core LIBRARY_OUTPUT_DIRECTORY
                                                                  ${package_dir})
target_compile_options(mapdiff_python PRIVATE ${MAPDIFF_WARNINGS})
target_compile_definitions(mapdiff_python PRIVATE MAPDIFF_VERSION="${PROJECT_VERSION}")
target_link_libraries(mapdiff_python PRIVATE mapdiff::io mapdiff::eval mapdiff::methods
                                             mapdiff::sim mapdiff::align)
# The pure-Python part of the package, copied beside the module at build time.
add_custom_command(
  TARGET mapdiff_python POST_BUILD
  COMMAND ${CMAKE_COMMAND} -E copy_if_different ${CMAKE_CURRENT_SOURCE_DIR}/mapdiff/__init__.py
          ${package_dir}/__init__.py)

if(NOT MAPDIFF_PYTHON_INSTALL_DIR)
  execute_process(
    COMMAND ${Python3_EXECUTABLE} -c "import sysconfig; print(sysconfig.get_path('platlib'))"
    OUTPUT_VARIABLE platlib OUTPUT_STRIP_TRAILING_WHITESPACE)
  set(MAPDIFF_PYTHON_INSTALL_DIR ${platlib} CACHE PATH
      "where cmake --install puts the mapdiff package (default: ${Python3_EXECUTABLE}'s platlib)")
endif()
install(TARGETS mapdiff_python LIBRARY DESTINATION ${MAPDIFF_PYTHON_INSTALL_DIR}/mapdiff)
install(FILES ${CMAKE_CURRENT_SOURCE_DIR}/mapdiff/__init__.py
        DESTINATION ${MAPDIFF_PYTHON_INSTALL_DIR}/mapdiff)

if(MAPDIFF_BUILD_TESTS)
  get_filename_component(MAPDIFF_REAL_DATA ${PROJECT_SOURCE_DIR}/../shared/data/real ABSOLUTE)
  # pytest with the built package first on the path; the tests run build/bin/mapdiff as the
  # oracle and the example script so that it cannot rot.
  add_test(NAME python COMMAND ${Python3_EXECUTABLE} -m pytest -q -p no:cacheprovider
                               ${CMAKE_CURRENT_SOURCE_DIR}/tests)
  set_tests_properties(
    python PROPERTIES
    ENVIRONMENT
    "PYTHONPATH=${PROJECT_BINARY_DIR}/python;MAPDIFF_CLI=$<TARGET_FILE:mapdiff>;MAPDIFF_EXAMPLES=${PROJECT_SOURCE_DIR}/examples;MAPDIFF_REAL_DATA=${MAPDIFF_REAL_DATA}"
    TIMEOUT 600)
endif()
