# Toolchain file: 32-bit x86 host build (gcc-multilib), so the golden-vector
# tests also run where long is 32 bits.  SSE2 arithmetic instead of x87 keeps
# float and double results the same as on a 64-bit host.
#
#   cmake -S . -B build-m32 --toolchain cmake/host-m32.cmake -DRECGEN_FILTER_DIR=<dir>

set(CMAKE_SYSTEM_NAME Linux)
set(CMAKE_SYSTEM_PROCESSOR i686)
if(NOT CMAKE_C_COMPILER)
  set(CMAKE_C_COMPILER gcc)
endif()
set(CMAKE_C_FLAGS_INIT "-m32 -msse2 -mfpmath=sse")
set(CMAKE_EXE_LINKER_FLAGS_INIT "-m32")
