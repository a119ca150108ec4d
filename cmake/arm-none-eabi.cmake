# Toolchain file: bare-metal Cortex-M with arm-none-eabi-gcc and newlib.
#
#   cmake -S . -B build-m4f --toolchain cmake/arm-none-eabi.cmake \
#         -DRECGEN_CPU=cortex-m4f -DRECGEN_FILTER_DIR=<generated dir>
#
# RECGEN_CPU picks the core: cortex-m4f (hard float, qemu mps2-an386),
# cortex-m3 (qemu mps2-an385) or cortex-m0plus (build and size only).
# Golden-vector programs are linked with newlib's semihosting (rdimon) and
# run under qemu-system-arm through CMAKE_CROSSCOMPILING_EMULATOR, so CTest
# runs them as it runs host tests; qemu's exit status is the program's.

set(CMAKE_SYSTEM_NAME Generic)
set(CMAKE_SYSTEM_PROCESSOR arm)

set(RECGEN_CPU "cortex-m4f" CACHE STRING "Target core: cortex-m4f, cortex-m3 or cortex-m0plus")
set_property(CACHE RECGEN_CPU PROPERTY STRINGS cortex-m4f cortex-m3 cortex-m0plus)
# try_compile projects read this file again: hand them the choice.
list(APPEND CMAKE_TRY_COMPILE_PLATFORM_VARIABLES RECGEN_CPU)

find_program(RECGEN_ARM_GCC arm-none-eabi-gcc REQUIRED)
set(CMAKE_C_COMPILER "${RECGEN_ARM_GCC}")
set(CMAKE_TRY_COMPILE_TARGET_TYPE STATIC_LIBRARY)
set(CMAKE_FIND_ROOT_PATH_MODE_PROGRAM NEVER)
set(CMAKE_FIND_ROOT_PATH_MODE_LIBRARY ONLY)
set(CMAKE_FIND_ROOT_PATH_MODE_INCLUDE ONLY)

if(RECGEN_CPU STREQUAL "cortex-m4f")
  set(_recgen_cpu_flags "-mcpu=cortex-m4 -mthumb -mfpu=fpv4-sp-d16 -mfloat-abi=hard")
  set(RECGEN_QEMU_MACHINE "mps2-an386")
  set(RECGEN_QEMU_CPU "cortex-m4")
  set(RECGEN_LINKER_SCRIPT "mps2-an386.ld")
elseif(RECGEN_CPU STREQUAL "cortex-m3")
  set(_recgen_cpu_flags "-mcpu=cortex-m3 -mthumb -mfloat-abi=soft")
  set(RECGEN_QEMU_MACHINE "mps2-an385")
  set(RECGEN_QEMU_CPU "cortex-m3")
  set(RECGEN_LINKER_SCRIPT "mps2-an385.ld")
elseif(RECGEN_CPU STREQUAL "cortex-m0plus")
  set(_recgen_cpu_flags "-mcpu=cortex-m0plus -mthumb -mfloat-abi=soft")
  set(RECGEN_QEMU_MACHINE "")
  set(RECGEN_QEMU_CPU "")
  set(RECGEN_LINKER_SCRIPT "cortex-m0plus.ld")
else()
  message(FATAL_ERROR "RECGEN_CPU='${RECGEN_CPU}' is not a known core: "
                      "use cortex-m4f, cortex-m3 or cortex-m0plus")
endif()

# Stack use of every function goes to <object>.su beside the object.
set(CMAKE_C_FLAGS_INIT "${_recgen_cpu_flags} -ffunction-sections -fdata-sections -fstack-usage")
set(CMAKE_EXE_LINKER_FLAGS_INIT "--specs=rdimon.specs -nostartfiles -Wl,--gc-sections")

if(RECGEN_QEMU_MACHINE)
  find_program(RECGEN_QEMU qemu-system-arm)
  if(RECGEN_QEMU)
    set(CMAKE_CROSSCOMPILING_EMULATOR
        "${RECGEN_QEMU};-M;${RECGEN_QEMU_MACHINE};-cpu;${RECGEN_QEMU_CPU};-nographic;-monitor;none;-semihosting-config;enable=on,target=native;-kernel")
  endif()
endif()
