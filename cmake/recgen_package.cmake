# The CMake package of recgen's generated C.
#
#   recgen::runtime          header-only runtime (recgen_runtime.h)
#   recgen::filters_<v>      the filter library of variant <v> (f64, f32, q31, q15)
#   recgen::filters          the one the firmware links: RECGEN_FILTERS_VARIANT, or the
#                            only variant, or the first of f64/f32/q31/q15 present
#                            (single-precision FPU cores: of f32/q31/q15, never f64)
#
# Consumed three ways (docs/cmake.md):
#   add_subdirectory(recgen) / FetchContent with -DRECGEN_FILTER_DIR=<generated dir>
#   find_package(recgen CONFIG) after cmake --install (lib/cmake/recgen/recgenConfig.cmake)
# Install rules only with RECGEN_INSTALL (ON when recgen is the top-level project).

include_guard(GLOBAL)

get_property(_recgen_variants GLOBAL PROPERTY RECGEN_FILTER_LIBS)
set(RECGEN_FILTERS_VARIANT "" CACHE STRING "Variant behind recgen::filters (default: the only or first one)")
set(_recgen_default "")
if(RECGEN_FILTERS_VARIANT)
  if(NOT RECGEN_FILTERS_VARIANT IN_LIST _recgen_variants)
    message(FATAL_ERROR "RECGEN_FILTERS_VARIANT=${RECGEN_FILTERS_VARIANT} was not generated: "
                        "RECGEN_FILTER_DIR holds ${_recgen_variants}")
  endif()
  set(_recgen_default "${RECGEN_FILTERS_VARIANT}")
else()
  # A Cortex-M with a single-precision FPU only (RECGEN_CPU cortex-m4f, cortex-m33f ...: an
  # "f" suffix, or an -mfpu=...-sp-... flag) would run f64 in software double: never the
  # default there; f32 (the FPU) first, then q31, q15.
  set(_recgen_order f64 f32 q31 q15)
  set(_recgen_sp_fpu OFF)
  if(RECGEN_CPU MATCHES "^cortex-m[0-9]+p?f$" OR CMAKE_C_FLAGS MATCHES "-mfpu=[a-z0-9]+-sp-")
    set(_recgen_sp_fpu ON)
    set(_recgen_order f32 q31 q15)
  endif()
  foreach(v IN LISTS _recgen_order)
    if(v IN_LIST _recgen_variants AND NOT _recgen_default)
      set(_recgen_default "${v}")
    endif()
  endforeach()
  if(_recgen_sp_fpu AND NOT _recgen_default AND _recgen_variants)
    message(FATAL_ERROR "RECGEN_CPU=${RECGEN_CPU} has a single-precision FPU and "
                        "RECGEN_FILTER_DIR holds only ${_recgen_variants}: f64 would run as "
                        "software double. Generate f32 or q31 (recgen generate --variant f32), "
                        "or choose f64 on purpose with -DRECGEN_FILTERS_VARIANT=f64")
  endif()
endif()
if(_recgen_default)
  add_library(recgen::filters ALIAS recgen_filters_${_recgen_default})
  message(STATUS "recgen: recgen::filters is variant '${_recgen_default}'")
endif()

if(NOT RECGEN_INSTALL)
  return()
endif()

include(GNUInstallDirs)
include(CMakePackageConfigHelpers)
set(_recgen_cmake_dest "${CMAKE_INSTALL_LIBDIR}/cmake/recgen")
set_target_properties(recgen_runtime PROPERTIES EXPORT_NAME runtime)
set(_recgen_libs "")
foreach(v IN LISTS _recgen_variants)
  list(APPEND _recgen_libs recgen_filters_${v})
  get_property(_dir GLOBAL PROPERTY RECGEN_FILTER_DIR_${v})
  file(GLOB _headers "${_dir}/*.h")
  install(FILES ${_headers} DESTINATION "${CMAKE_INSTALL_INCLUDEDIR}/recgen/${v}")
endforeach()
install(TARGETS recgen_runtime ${_recgen_libs} EXPORT recgenTargets
        ARCHIVE DESTINATION "${CMAKE_INSTALL_LIBDIR}")
install(FILES "${PROJECT_SOURCE_DIR}/c_runtime/recgen_runtime.h"
        DESTINATION "${CMAKE_INSTALL_INCLUDEDIR}/recgen")
install(EXPORT recgenTargets NAMESPACE recgen:: DESTINATION "${_recgen_cmake_dest}")
export(EXPORT recgenTargets NAMESPACE recgen:: FILE "${PROJECT_BINARY_DIR}/recgenTargets.cmake")

set(RECGEN_DEFAULT_VARIANT "${_recgen_default}")
string(REPLACE ";" " " RECGEN_EXPORTED_VARIANTS "${_recgen_variants}")
configure_package_config_file("${CMAKE_CURRENT_LIST_DIR}/recgenConfig.cmake.in"
                              "${PROJECT_BINARY_DIR}/recgenConfig.cmake"
                              INSTALL_DESTINATION "${_recgen_cmake_dest}")
write_basic_package_version_file("${PROJECT_BINARY_DIR}/recgenConfigVersion.cmake"
                                 VERSION "${PROJECT_VERSION}" COMPATIBILITY SameMinorVersion)
install(FILES "${PROJECT_BINARY_DIR}/recgenConfig.cmake"
              "${PROJECT_BINARY_DIR}/recgenConfigVersion.cmake"
              "${CMAKE_CURRENT_LIST_DIR}/recgen.cmake"
              "${CMAKE_CURRENT_LIST_DIR}/size_report.cmake"
        DESTINATION "${_recgen_cmake_dest}")
