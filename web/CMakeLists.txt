# The pages' front-end libraries, OpenSeadragon (the map viewer) and uPlot (the
# scan report's plots), from the npm registry: the versions and their sha512
# integrities are pinned in package-lock.json and
# scripts/fetch_web.py downloads and checks the tarball at build time (Python's
# standard library; neither npm nor Node.js is needed). The library is never
# committed; they land in the build tree (web/openseadragon, web/uplot, where
# the combwatch binary finds them) and are installed to share/combwatch/web.
find_package(Python3 REQUIRED COMPONENTS Interpreter)
set(COMBWATCH_WEB_CACHE "${CMAKE_BINARY_DIR}/web-cache" CACHE PATH
    "Folder holding (or receiving) the verified openseadragon tarball; point it at a filled one to build offline")
set(COMBWATCH_VIEWER_DIR ${CMAKE_BINARY_DIR}/web/openseadragon)
add_custom_command(
  OUTPUT ${COMBWATCH_VIEWER_DIR}/openseadragon.min.js
  COMMAND Python3::Interpreter ${CMAKE_SOURCE_DIR}/scripts/fetch_web.py
          ${CMAKE_CURRENT_SOURCE_DIR}/package-lock.json ${COMBWATCH_VIEWER_DIR} ${COMBWATCH_WEB_CACHE}
  DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/package-lock.json ${CMAKE_SOURCE_DIR}/scripts/fetch_web.py
  COMMENT "Fetching OpenSeadragon pinned in web/package-lock.json"
  VERBATIM)
set(COMBWATCH_PLOTS_DIR ${CMAKE_BINARY_DIR}/web/uplot)
add_custom_command(
  OUTPUT ${COMBWATCH_PLOTS_DIR}/uPlot.iife.min.js
  COMMAND Python3::Interpreter ${CMAKE_SOURCE_DIR}/scripts/fetch_web.py
          ${CMAKE_CURRENT_SOURCE_DIR}/package-lock.json ${COMBWATCH_PLOTS_DIR} ${COMBWATCH_WEB_CACHE} uplot
  DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/package-lock.json ${CMAKE_SOURCE_DIR}/scripts/fetch_web.py
  COMMENT "Fetching uPlot pinned in web/package-lock.json"
  VERBATIM)
add_custom_target(combwatch_web ALL DEPENDS ${COMBWATCH_VIEWER_DIR}/openseadragon.min.js
                                            ${COMBWATCH_PLOTS_DIR}/uPlot.iife.min.js)
install(DIRECTORY ${COMBWATCH_VIEWER_DIR} ${COMBWATCH_PLOTS_DIR} DESTINATION share/combwatch/web)
