# lqrdob_generate(<target> CONFIG <axis.toml> OUTPUT <dir> [PREFIX <p>] [DESIGN_SHA256 <hex>]
#                 [LQRDOB <path to lqrdob>] [OPTIONS <codegen options>...])
#
# Runs `lqrdob codegen CONFIG -o OUTPUT --prefix PREFIX --no-vectors OPTIONS...` at build time (again
# whenever CONFIG changes) and makes <target>, a static library of the generated <p>.c with <p>.h on
# its include path. With DESIGN_SHA256 the build fails unless the generated header's
# <P>_DESIGN_SHA256 is that hash: a design that changed (the config, the generator, the options) is
# not built into the firmware until someone has reviewed it and updated the hash.
#
# Include this file, or find_package(<p>_controller) of an installed controller, which includes it.
# The same file checks the hash when run as a script (cmake -P, by the build step above).

if(CMAKE_SCRIPT_MODE_FILE AND DEFINED LQRDOB_CHECK_HEADER)
  file(STRINGS "${LQRDOB_CHECK_HEADER}" _line REGEX "^#define ${LQRDOB_CHECK_MACRO} ")
  string(REGEX REPLACE ".*\"([0-9a-f]+)\".*" "\\1" _got "${_line}")
  if(NOT _got STREQUAL LQRDOB_CHECK_EXPECTED)
    # Remove what was generated, so that the next build runs the generator and this check again.
    string(REGEX REPLACE "\\.h$" ".c" _src "${LQRDOB_CHECK_HEADER}")
    file(REMOVE "${LQRDOB_CHECK_HEADER}" "${_src}")
    message(FATAL_ERROR "lqrdob_generate: ${LQRDOB_CHECK_HEADER}: design sha256 ${_got}, expected "
                        "${LQRDOB_CHECK_EXPECTED} (DESIGN_SHA256): the design changed; review the generated "
                        "code, then update DESIGN_SHA256")
  endif()
  return()
endif()

set(_LQRDOB_GENERATE_FILE "${CMAKE_CURRENT_LIST_FILE}")

function(lqrdob_generate name)
  cmake_parse_arguments(PARSE_ARGV 1 G "" "CONFIG;OUTPUT;PREFIX;DESIGN_SHA256;LQRDOB" "OPTIONS")
  if(NOT G_CONFIG OR NOT G_OUTPUT)
    message(FATAL_ERROR "lqrdob_generate(${name}): CONFIG <axis.toml> and OUTPUT <dir> are required")
  endif()
  if(NOT G_PREFIX)
    set(G_PREFIX lqrdob)
  endif()
  if(NOT G_LQRDOB)
    find_program(LQRDOB_EXECUTABLE lqrdob)
    if(NOT LQRDOB_EXECUTABLE)
      message(FATAL_ERROR "lqrdob_generate(${name}): no `lqrdob` on PATH; set LQRDOB_EXECUTABLE or pass LQRDOB")
    endif()
    set(G_LQRDOB "${LQRDOB_EXECUTABLE}")
  endif()
  get_filename_component(cfg "${G_CONFIG}" ABSOLUTE BASE_DIR "${CMAKE_CURRENT_SOURCE_DIR}")
  get_filename_component(out "${G_OUTPUT}" ABSOLUTE BASE_DIR "${CMAKE_CURRENT_BINARY_DIR}")
  string(TOUPPER "${G_PREFIX}" P)
  set(src "${out}/${G_PREFIX}.c")
  set(hdr "${out}/${G_PREFIX}.h")
  set(check "")
  if(G_DESIGN_SHA256)
    set(check COMMAND "${CMAKE_COMMAND}" "-DLQRDOB_CHECK_HEADER=${hdr}" "-DLQRDOB_CHECK_MACRO=${P}_DESIGN_SHA256"
              "-DLQRDOB_CHECK_EXPECTED=${G_DESIGN_SHA256}" -P "${_LQRDOB_GENERATE_FILE}")
  endif()
  add_custom_command(
    OUTPUT "${src}" "${hdr}"
    COMMAND "${G_LQRDOB}" codegen "${cfg}" -o "${out}" --prefix "${G_PREFIX}" --no-vectors ${G_OPTIONS}
    ${check}
    DEPENDS "${cfg}"
    COMMENT "lqrdob codegen ${G_CONFIG} -> ${G_OUTPUT}"
    VERBATIM)
  add_library(${name} STATIC "${src}")
  target_include_directories(${name} PUBLIC "${out}")
  set_target_properties(${name} PROPERTIES C_STANDARD 99 C_STANDARD_REQUIRED ON C_EXTENSIONS OFF)
endfunction()
