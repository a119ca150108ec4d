# cmake -P script behind the recgen_size_report target: code/data size of
# each filter object (size -B) and the stack use of its functions (the .su
# files that -fstack-usage writes beside each object), as one JSON file.
#
# Inputs (-D): SIZE_TOOL, OUTPUT, VARIANT, CPU, OBJECTS (;-separated, may be
# passed as a |-separated string).

foreach(var SIZE_TOOL OUTPUT VARIANT OBJECTS)
  if(NOT DEFINED ${var})
    message(FATAL_ERROR "size_report.cmake: -D${var}=... is required")
  endif()
endforeach()
string(REPLACE "|" ";" OBJECTS "${OBJECTS}")

set(entries "")
foreach(obj IN LISTS OBJECTS)
  execute_process(COMMAND "${SIZE_TOOL}" -B "${obj}" OUTPUT_VARIABLE out
                  RESULT_VARIABLE rc ERROR_VARIABLE err)
  if(NOT rc EQUAL 0)
    message(FATAL_ERROR "${SIZE_TOOL} ${obj} failed: ${err}")
  endif()
  # Berkeley format: header line, then "text data bss dec hex filename".
  string(REGEX MATCH "\n[ \t]*([0-9]+)[ \t]+([0-9]+)[ \t]+([0-9]+)" _ "${out}")
  set(text ${CMAKE_MATCH_1})
  set(data ${CMAKE_MATCH_2})
  set(bss ${CMAKE_MATCH_3})
  get_filename_component(name "${obj}" NAME)
  string(REGEX REPLACE "\\.c\\.(o|obj)$" "" name "${name}")
  # -fstack-usage writes <object minus .o/.obj>.su
  string(REGEX REPLACE "\\.(o|obj)$" ".su" su "${obj}")
  set(stack "")
  if(EXISTS "${su}")
    file(STRINGS "${su}" lines)
    foreach(line IN LISTS lines)
      # file:line:col:function<TAB>bytes<TAB>qualifier
      if(line MATCHES ":([A-Za-z_][A-Za-z0-9_]*)\t([0-9]+)\t([a-z,]+)$")
        string(APPEND stack ",\"${CMAKE_MATCH_1}\":{\"bytes\":${CMAKE_MATCH_2},\"kind\":\"${CMAKE_MATCH_3}\"}")
      endif()
    endforeach()
    string(REGEX REPLACE "^," "" stack "${stack}")
  endif()
  string(APPEND entries
         ",{\"filter\":\"${name}\",\"text\":${text},\"data\":${data},\"bss\":${bss},\"stack\":{${stack}}}")
endforeach()
string(REGEX REPLACE "^," "" entries "${entries}")
file(WRITE "${OUTPUT}"
     "{\"cpu\":\"${CPU}\",\"variant\":\"${VARIANT}\",\"objects\":[${entries}]}\n")
message(STATUS "recgen: sizes of ${VARIANT} filters -> ${OUTPUT}")
