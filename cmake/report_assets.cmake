# mapdiff report's page: web/report_template.html and the viewer script, embedded into the CLI at
# build time. The viewer is web/report.js bundled with the parts of three.js it uses (npm package
# `three`, MIT licence, pinned in web/package-lock.json) by esbuild (web/build.mjs); it needs node
# and `npm ci` in web/ (scripts/setup.sh does both). Without them the CLI builds with no viewer and
# `mapdiff report` says how to get one.
set(MAPDIFF_WEB_DIR ${PROJECT_SOURCE_DIR}/web)
set(report_template ${MAPDIFF_WEB_DIR}/report_template.html)
set(viewer_js ${CMAKE_BINARY_DIR}/web/viewer.min.js)
set(assets_cpp ${CMAKE_BINARY_DIR}/generated/report_assets.cpp)
find_program(MAPDIFF_NODE node)
if(MAPDIFF_NODE AND EXISTS ${MAPDIFF_WEB_DIR}/node_modules/three/package.json
   AND EXISTS ${MAPDIFF_WEB_DIR}/node_modules/esbuild/package.json)
  set(MAPDIFF_HAVE_VIEWER ON)
  add_custom_command(
    OUTPUT ${viewer_js}
    COMMAND ${MAPDIFF_NODE} ${MAPDIFF_WEB_DIR}/build.mjs ${viewer_js}
    DEPENDS ${MAPDIFF_WEB_DIR}/report.js ${MAPDIFF_WEB_DIR}/build.mjs
            ${MAPDIFF_WEB_DIR}/package-lock.json
    COMMENT "Bundling the report viewer (three.js + web/report.js)")
  set(viewer_dep ${viewer_js})
else()
  set(MAPDIFF_HAVE_VIEWER OFF)
  set(viewer_dep "")
  message(STATUS "mapdiff report: no viewer (needs node and `npm ci` in web/; scripts/setup.sh)")
endif()
add_custom_command(
  OUTPUT ${assets_cpp}
  COMMAND ${CMAKE_COMMAND} -DOUT=${assets_cpp} -DNAMESPACE=mapdiff::cli::assets
          "-DFILES=report_template_html=${report_template}\;report_viewer_js=${viewer_js}"
          -P ${PROJECT_SOURCE_DIR}/cmake/embed_text.cmake
  DEPENDS ${report_template} ${viewer_dep} ${PROJECT_SOURCE_DIR}/cmake/embed_text.cmake
  COMMENT "Embedding the report page")
target_sources(mapdiff PRIVATE ${assets_cpp})
