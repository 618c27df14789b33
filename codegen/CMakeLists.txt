# The generated LQR-DOB controller as a static library.
#
# From a firmware project:
#   set(LQRDOB_GENERATED_DIR ${CMAKE_SOURCE_DIR}/generated/lqrdob CACHE PATH "" FORCE)
#   add_subdirectory(path/to/lqrdob-casadi/codegen lqrdob)
#   target_link_libraries(firmware PRIVATE lqrdob::controller)
#
# Cross-compiled (-DCMAKE_SYSTEM_NAME=Generic -DCMAKE_C_COMPILER=arm-none-eabi-gcc
# "-DCMAKE_C_FLAGS=$(cat generated/lqrdob.flags)", or a toolchain file): the library and its install,
# no option of this project needed.
# On its own (host): builds the replay harness too, and `ctest` replays vectors.csv:
#   cmake -S codegen -B codegen/build -DLQRDOB_GENERATED_DIR=$PWD/generated && cmake --build codegen/build
#   ctest --test-dir codegen/build
cmake_minimum_required(VERSION 3.13)
# A bare-metal toolchain (CMAKE_SYSTEM_NAME Generic) has no C runtime to link a test program
# against: CMake's compiler check then compiles a static library instead of linking an executable.
if(CMAKE_SYSTEM_NAME STREQUAL "Generic" AND NOT DEFINED CMAKE_TRY_COMPILE_TARGET_TYPE)
  set(CMAKE_TRY_COMPILE_TARGET_TYPE STATIC_LIBRARY)
endif()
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
# The replay harness is a host program (stdio, a file, an exit code): cross-compiled for a bare-metal
# target it does not link, so it defaults OFF when CMAKE_CROSSCOMPILING (the target-side replay is the
# PIL run, codegen/PIL.md); the library and its install cross-compile with no extra flag.
if(_lqrdob_top AND NOT CMAKE_CROSSCOMPILING)
  set(_lqrdob_replay_default ON)
else()
  set(_lqrdob_replay_default OFF)
endif()
option(LQRDOB_BUILD_REPLAY "build the host replay harness and its test (default OFF when cross-compiling)"
       ${_lqrdob_replay_default})
option(LQRDOB_INSTALL "install the library, its header and the CMake package <prefix>_controller" ${_lqrdob_top})

get_filename_component(_gen "${LQRDOB_GENERATED_DIR}" ABSOLUTE BASE_DIR "${CMAKE_CURRENT_SOURCE_DIR}")
set(_p "${LQRDOB_PREFIX}")
foreach(_f "${_p}.h" "${_p}.c")
  if(NOT EXISTS "${_gen}/${_f}")
    message(FATAL_ERROR "${_gen}/${_f} is missing: run `lqrdob codegen -o ${_gen} --prefix ${_p}` "
                        "or set LQRDOB_GENERATED_DIR / LQRDOB_PREFIX")
  endif()
endforeach()

include(GNUInstallDirs)
add_library(${_p}_controller STATIC "${_gen}/${_p}.c")
add_library(${_p}::controller ALIAS ${_p}_controller)
target_include_directories(${_p}_controller PUBLIC $<BUILD_INTERFACE:${_gen}> $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}>)
set_target_properties(${_p}_controller PROPERTIES C_STANDARD 99 C_STANDARD_REQUIRED ON C_EXTENSIONS OFF
                      EXPORT_NAME controller PUBLIC_HEADER "${_gen}/${_p}.h")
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

# `cmake --install` puts lib<prefix>_controller.a, <prefix>.h and a CMake package in the prefix; a firmware
# project then does find_package(<prefix>_controller) and links <prefix>::controller. The package also
# brings lqrdob_generate() (lqrdob_generate.cmake) and <prefix>_controller_DESIGN_SHA256, the hash of
# the design that was installed.
if(LQRDOB_INSTALL)
  include(CMakePackageConfigHelpers)
  string(TOUPPER "${_p}" _P)
  file(STRINGS "${_gen}/${_p}.h" _hash_line REGEX "^#define ${_P}_DESIGN_SHA256 ")
  string(REGEX REPLACE ".*\"([0-9a-f]+)\".*" "\\1" LQRDOB_INSTALLED_SHA256 "${_hash_line}")
  file(STRINGS "${_gen}/${_p}.h" _version_line REGEX "^#define ${_P}_GENERATOR_VERSION ")
  string(REGEX REPLACE ".*\"([0-9.]+)[^\"]*\".*" "\\1" _version "${_version_line}")
  set(_pkg ${_p}_controller)
  set(_dest "${CMAKE_INSTALL_LIBDIR}/cmake/${_pkg}")
  install(TARGETS ${_p}_controller EXPORT ${_pkg}Targets
          ARCHIVE DESTINATION "${CMAKE_INSTALL_LIBDIR}"
          PUBLIC_HEADER DESTINATION "${CMAKE_INSTALL_INCLUDEDIR}")
  install(EXPORT ${_pkg}Targets NAMESPACE ${_p}:: DESTINATION "${_dest}")
  configure_package_config_file("${CMAKE_CURRENT_SOURCE_DIR}/cmake/lqrdob_controllerConfig.cmake.in"
                                "${CMAKE_CURRENT_BINARY_DIR}/${_pkg}Config.cmake" INSTALL_DESTINATION "${_dest}")
  write_basic_package_version_file("${CMAKE_CURRENT_BINARY_DIR}/${_pkg}ConfigVersion.cmake"
                                   VERSION "${_version}" COMPATIBILITY SameMajorVersion)
  install(FILES "${CMAKE_CURRENT_BINARY_DIR}/${_pkg}Config.cmake" "${CMAKE_CURRENT_BINARY_DIR}/${_pkg}ConfigVersion.cmake"
                "${CMAKE_CURRENT_SOURCE_DIR}/cmake/lqrdob_generate.cmake" DESTINATION "${_dest}")
endif()
