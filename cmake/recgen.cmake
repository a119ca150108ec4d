# CMake helpers for recgen's generated C.
#
#   recgen_strict(<target>)
#       the warning set the generated code promises to build clean with,
#       as errors, plus -ffp-contract=off so float results do not depend
#       on whether the compiler fuses multiply-adds.
#   recgen_add_filter_dir(<dir>)
#       one generated filter directory (its manifest.json lists the C
#       sources; without a manifest every *.c but the test program) becomes
#       the static library recgen_filters_<variant>; a golden-vector test
#       program in it (test_vectors.c) becomes an executable registered with
#       CTest (under qemu when cross compiling, under valgrind memcheck too
#       when RECGEN_VALGRIND is on). Without test_vectors.c (recgen generate
#       without --test-vectors) the library is built without tests, said
#       once with message(STATUS).
#       With a size tool (RECGEN_SIZE_TOOL: arm-none-eabi-size when cross
#       compiling, size on the host) the build also writes
#       recgen_sizes_<variant>.json: text/data/bss of each filter object and
#       the stack use of its functions (-fstack-usage .su files).
#   recgen_add_filter_dirs(<dir>)
#       <dir> itself when it holds a manifest.json, else each subdirectory
#       that does (recgen generate --variant all writes one per variant).

include_guard(GLOBAL)
set(RECGEN_CMAKE_DIR "${CMAKE_CURRENT_LIST_DIR}")
if(NOT DEFINED RECGEN_TEST_TIMEOUT)
  set(RECGEN_TEST_TIMEOUT 120)
endif()

set(RECGEN_STRICT_FLAGS
    -Wall -Wextra -Wpedantic -Wconversion -Wdouble-promotion -Werror -ffp-contract=off)

function(recgen_strict target)
  set_target_properties(${target} PROPERTIES C_STANDARD 99 C_STANDARD_REQUIRED ON
                                             C_EXTENSIONS OFF)
  target_compile_options(${target} PRIVATE ${RECGEN_STRICT_FLAGS})
endfunction()

# Read the C sources and the variant from <dir>/manifest.json.
function(_recgen_read_manifest dir out_sources out_variant)
  set(manifest "${dir}/manifest.json")
  get_filename_component(variant "${dir}" NAME)
  set(sources "")
  if(EXISTS "${manifest}")
    set_property(DIRECTORY APPEND PROPERTY CMAKE_CONFIGURE_DEPENDS "${manifest}")
    file(READ "${manifest}" json)
    string(JSON manifest_variant ERROR_VARIABLE err GET "${json}" variant)
    if(NOT err)
      set(variant "${manifest_variant}")
    endif()
    string(JSON n ERROR_VARIABLE err LENGTH "${json}" filters)
    if(err)
      message(FATAL_ERROR "${manifest}: no 'filters' list (${err}); regenerate the directory "
                          "with recgen generate")
    endif()
    if(n GREATER 0)
      math(EXPR last "${n} - 1")
      foreach(i RANGE ${last})
        string(JSON src GET "${json}" filters ${i} source)
        if(NOT EXISTS "${dir}/${src}")
          message(FATAL_ERROR "${manifest}: filter source '${src}' is missing; regenerate")
        endif()
        list(APPEND sources "${dir}/${src}")
      endforeach()
    endif()
  else()
    file(GLOB sources CONFIGURE_DEPENDS "${dir}/*.c")
    list(FILTER sources EXCLUDE REGEX "/test_vectors\\.c$")
  endif()
  if(NOT sources)
    message(FATAL_ERROR "${dir}: no filter sources found (expected manifest.json or *.c)")
  endif()
  string(MAKE_C_IDENTIFIER "${variant}" variant)
  set(${out_sources} "${sources}" PARENT_SCOPE)
  set(${out_variant} "${variant}" PARENT_SCOPE)
endfunction()

function(_recgen_add_test name exe)
  add_test(NAME ${name} COMMAND ${exe})
  # The program prints FAIL on any mismatch and also exits non-zero.
  set_tests_properties(${name} PROPERTIES TIMEOUT ${RECGEN_TEST_TIMEOUT}
                                          FAIL_REGULAR_EXPRESSION "FAIL")
endfunction()

function(recgen_add_filter_dir dir)
  get_filename_component(dir "${dir}" ABSOLUTE)
  _recgen_read_manifest("${dir}" sources variant)
  set(lib recgen_filters_${variant})
  if(TARGET ${lib})
    message(FATAL_ERROR "two filter directories with variant '${variant}': ${dir}")
  endif()
  add_library(${lib} STATIC ${sources})
  target_include_directories(${lib} PUBLIC "$<BUILD_INTERFACE:${dir}>"
                                           "$<INSTALL_INTERFACE:include/recgen/${variant}>")
  target_link_libraries(${lib} PUBLIC recgen::runtime)
  recgen_strict(${lib})
  # recgen::filters_<variant> (and recgen::filters, see recgen_package.cmake)
  add_library(recgen::filters_${variant} ALIAS ${lib})
  set_target_properties(${lib} PROPERTIES EXPORT_NAME filters_${variant})
  set_property(GLOBAL APPEND PROPERTY RECGEN_FILTER_LIBS "${variant}")
  set_property(GLOBAL PROPERTY RECGEN_FILTER_DIR_${variant} "${dir}")
  message(STATUS "recgen: filters '${variant}' from ${dir}")
  if(RECGEN_SIZE_TOOL)
    # recgen_sizes_<variant>.json: size and stack use per filter object.
    set(json "${CMAKE_BINARY_DIR}/recgen_sizes_${variant}.json")
    add_custom_command(
      OUTPUT "${json}"
      COMMAND "${CMAKE_COMMAND}" "-DSIZE_TOOL=${RECGEN_SIZE_TOOL}" "-DOUTPUT=${json}"
              "-DVARIANT=${variant}" "-DCPU=${RECGEN_CPU}"
              "-DOBJECTS=$<JOIN:$<TARGET_OBJECTS:${lib}>,|>"
              -P "${RECGEN_CMAKE_DIR}/size_report.cmake"
      DEPENDS ${lib} "${RECGEN_CMAKE_DIR}/size_report.cmake"
      VERBATIM)
    add_custom_target(recgen_size_${variant} ALL DEPENDS "${json}")
  endif()

  set(program "${dir}/test_vectors.c")
  set(skip_tests OFF)
  if(DEFINED RECGEN_BUILD_TESTS AND NOT RECGEN_BUILD_TESTS)
    set(skip_tests ON)
  endif()
  if(NOT EXISTS "${program}" AND BUILD_TESTING AND NOT skip_tests)
    # A folder from 'recgen generate' without --test-vectors (docs/ci.md's layout): the
    # library without its golden-vector test, said once per configure run.
    get_property(said GLOBAL PROPERTY RECGEN_NO_VECTORS_SAID)
    if(NOT said)
      set_property(GLOBAL PROPERTY RECGEN_NO_VECTORS_SAID ON)
      message(STATUS "recgen: ${dir} has no golden vectors (test_vectors.c): its golden-vector "
                     "tests are off (so for any other folder without them); 'recgen build' or "
                     "'recgen generate --test-vectors' writes them")
    endif()
  endif()
  if(NOT EXISTS "${program}" OR skip_tests)
    return()
  endif()
  set(exe test_vectors_${variant})
  add_executable(${exe} "${program}")
  target_link_libraries(${exe} PRIVATE ${lib})
  recgen_strict(${exe})
  if(TARGET recgen_startup)
    target_link_libraries(${exe} PRIVATE recgen_startup)
  endif()
  if(RECGEN_CAN_RUN)
    _recgen_add_test(golden_${variant} ${exe})
    if(RECGEN_VALGRIND)
      add_test(NAME memcheck_${variant}
               COMMAND ${RECGEN_VALGRIND_EXE} --tool=memcheck --error-exitcode=1
                       --leak-check=full --errors-for-leak-kinds=definite -q $<TARGET_FILE:${exe}>)
      set_tests_properties(memcheck_${variant} PROPERTIES TIMEOUT ${RECGEN_TEST_TIMEOUT}
                                                          FAIL_REGULAR_EXPRESSION "FAIL")
    endif()
  endif()
endfunction()

# Whether <dir>/manifest.json is a CMSIS-DSP folder's (variant cmsis_*, docs/cmsis.md).
function(_recgen_is_cmsis dir out)
  file(READ "${dir}/manifest.json" json)
  string(JSON v ERROR_VARIABLE err GET "${json}" variant)
  if(NOT err AND v MATCHES "^cmsis_")
    set(${out} ON PARENT_SCOPE)
  else()
    set(${out} OFF PARENT_SCOPE)
  endif()
endfunction()

function(recgen_add_filter_dirs dir)
  get_filename_component(dir "${dir}" ABSOLUTE)
  if(EXISTS "${dir}/manifest.json")
    _recgen_is_cmsis("${dir}" cmsis)
    if(cmsis)
      message(FATAL_ERROR "RECGEN_FILTER_DIR=${dir} is a CMSIS-DSP coefficient folder: compile "
                          "it with CMSIS-DSP in your firmware (docs/cmsis.md), or point "
                          "RECGEN_FILTER_DIR at one of recgen's own variant folders")
    endif()
    recgen_add_filter_dir("${dir}")
    return()
  endif()
  file(GLOB manifests "${dir}/*/manifest.json")
  list(SORT manifests)
  set(own "")
  foreach(m IN LISTS manifests)
    get_filename_component(sub "${m}" DIRECTORY)
    _recgen_is_cmsis("${sub}" cmsis)
    if(cmsis)
      message(STATUS "recgen: ${sub} holds CMSIS-DSP coefficients (docs/cmsis.md): not built here")
    else()
      list(APPEND own "${sub}")
    endif()
  endforeach()
  if(NOT own)
    message(FATAL_ERROR "RECGEN_FILTER_DIR=${dir} holds no manifest.json, nor any "
                        "subdirectory with one of recgen's own variants: point it at the "
                        "output of recgen generate")
  endif()
  foreach(sub IN LISTS own)
    recgen_add_filter_dir("${sub}")
  endforeach()
endfunction()
