# The generated LQR-DOB controller as a static library.
#
# From a firmware project:
#   set(LQRDOB_GENERATED_DIR ${CMAKE_SOURCE_DIR}/generated/lqrdob CACHE PATH "" FORCE)
#   add_subdirectory(path/to/lqrdob-casadi/codegen lqrdob)
#   target_link_libraries(firmware PRIVATE lqrdob::controller)
#
# On its own (host): builds the replay harness too, and `ctest` replays vectors.csv:
#   cmake -S codegen -B codegen/build -DLQRDOB_GENERATED_DIR=$PWD/generated && cmake --build codegen/build
#   ctest --test-dir codegen/build
cmake_minimum_required(VERSION 3.13)
project(lqrdob_codegen LANGUAGES C)

set(LQRDOB_GENERATED_DIR "${CMAKE_CURRENT_SOURCE_DIR}/../generated" CACHE PATH
    "the folder written by `lqrdob codegen -o`")
set(LQRDOB_PREFIX "lqrdob" CACHE STRING "the --prefix given to lqrdob codegen")
set(LQRDOB_REPLAY_TOL "1e-12" CACHE STRING "replay test: largest |u error| relative to max |u| (float: 1e-4)")
option(LQRDOB_WERROR "treat warnings in the generated code as errors" OFF)
if(CMAKE_SOURCE_DIR STREQUAL CMAKE_CURRENT_SOURCE_DIR)
  set(_lqrdob_top ON)
else()
  set(_lqrdob_top OFF)
endif()
option(LQRDOB_BUILD_REPLAY "build the host replay harness and its test" ${_lqrdob_top})

get_filename_component(_gen "${LQRDOB_GENERATED_DIR}" ABSOLUTE BASE_DIR "${CMAKE_CURRENT_SOURCE_DIR}")
set(_p "${LQRDOB_PREFIX}")
foreach(_f "${_p}.h" "${_p}.c")
  if(NOT EXISTS "${_gen}/${_f}")
    message(FATAL_ERROR "${_gen}/${_f} is missing: run `lqrdob codegen -o ${_gen} --prefix ${_p}` "
                        "or set LQRDOB_GENERATED_DIR / LQRDOB_PREFIX")
  endif()
endforeach()

add_library(${_p}_controller STATIC "${_gen}/${_p}.c")
add_library(${_p}::controller ALIAS ${_p}_controller)
target_include_directories(${_p}_controller PUBLIC "${_gen}")
set_target_properties(${_p}_controller PROPERTIES C_STANDARD 99 C_STANDARD_REQUIRED ON C_EXTENSIONS OFF)
if(CMAKE_C_COMPILER_ID MATCHES "GNU|Clang")
  # The strict firmware flag set the generated code is tested with (tests/test_codegen_strict.py).
  target_compile_options(${_p}_controller PRIVATE -Wall -Wextra -Wpedantic -Wconversion -Wdouble-promotion -Wshadow
                         -Wcast-qual -Wstrict-prototypes -Wmissing-prototypes $<$<BOOL:${LQRDOB_WERROR}>:-Werror>)
endif()

if(LQRDOB_BUILD_REPLAY)
  string(TOUPPER "${_p}" _P)
  add_executable(${_p}_replay replay.c)
  set_target_properties(${_p}_replay PROPERTIES C_STANDARD 99 C_STANDARD_REQUIRED ON C_EXTENSIONS OFF)
  target_compile_definitions(${_p}_replay PRIVATE LQRDOB_REPLAY_PREFIX=${_p} LQRDOB_REPLAY_PREFIX_UC=${_P})
  target_link_libraries(${_p}_replay PRIVATE ${_p}_controller)
  if(EXISTS "${_gen}/vectors.csv")
    enable_testing()
    add_test(NAME ${_p}_replay COMMAND ${_p}_replay "${_gen}/vectors.csv" "${LQRDOB_REPLAY_TOL}")
  endif()
endif()
