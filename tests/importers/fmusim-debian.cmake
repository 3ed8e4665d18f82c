# Builds Reference-FMUs' fmusim (0.0.39, c8d4e6d) against Debian's packages instead of the
# CVODE, libxml2 and zlib that its build/*.py scripts download. Passed as
#   cmake -S <Reference-FMUs>/fmusim -DCMAKE_PROJECT_FMUSim_INCLUDE=<this file>
#         -DEKA_DEPS_DIR=<an empty folder under target/>
# CMake runs it right after fmusim's project(), so it replaces the four *_DIR variables that
# fmusim/CMakeLists.txt sets to its download folders. fmusim links fixed file names under them
# (lib/libxml2.a, lib/libz.a, lib/libsundials_{cvode,core}.a, contrib/minizip/{ioapi,unzip}.c);
# the folder built here holds those names as links to Debian's files:
#   libsundials-dev 6.4  libsundials_cvode.a, and libsundials_generic.a for SUNDIALS 7's _core;
#   libxml2-dev          libxml2.a (its static dependencies go in CMAKE_C_STANDARD_LIBRARIES);
#   zlib1g-dev           libz.a;
#   libminizip-dev       minizip's headers, linked as -lminizip: the two minizip sources fmusim
#                        compiles from zlib's contrib folder are empty files here.
# SUNDIALS 6 has no SUN_COMM_NULL (SUNContext_Create takes a void* there): the recipe defines it
# as NULL on the command line. Nothing in the source folder is changed.
if(NOT EKA_DEPS_DIR)
  message(FATAL_ERROR "set EKA_DEPS_DIR to a folder for the links to Debian's libraries")
endif()
set(_multiarch "/usr/lib/${CMAKE_LIBRARY_ARCHITECTURE}")
if(NOT CMAKE_LIBRARY_ARCHITECTURE)
  set(_multiarch "/usr/lib/x86_64-linux-gnu")
endif()

# _eka_link(<link> <target> [<file that must exist>]): the file defaults to the target.
function(_eka_link target source)
  set(_needed "${source}")
  if(ARGC GREATER 2)
    set(_needed "${ARGV2}")
  endif()
  if(NOT EXISTS "${_needed}")
    message(FATAL_ERROR "${_needed} not found: install the Debian package that provides it")
  endif()
  get_filename_component(_dir "${target}" DIRECTORY)
  file(MAKE_DIRECTORY "${_dir}")
  file(CREATE_LINK "${source}" "${target}" SYMBOLIC)
endfunction()

set(CVODE_DIR   "${EKA_DEPS_DIR}/cvode")
set(LIBXML2_DIR "${EKA_DEPS_DIR}/libxml2")
set(ZLIB_DIR    "${EKA_DEPS_DIR}/zlib/")   # fmusim appends "lib/libz.a" without a slash
set(ZLIB_SRC_DIR "${EKA_DEPS_DIR}/zlib-src")

_eka_link("${CVODE_DIR}/include"                  "/usr/include" "/usr/include/cvode/cvode.h")
_eka_link("${CVODE_DIR}/lib/libsundials_cvode.a"  "${_multiarch}/libsundials_cvode.a")
_eka_link("${CVODE_DIR}/lib/libsundials_core.a"   "${_multiarch}/libsundials_generic.a")
_eka_link("${LIBXML2_DIR}/include/libxml2"        "/usr/include/libxml2")
_eka_link("${LIBXML2_DIR}/lib/libxml2.a"          "${_multiarch}/libxml2.a")
_eka_link("${ZLIB_DIR}include"                    "/usr/include" "/usr/include/zlib.h")
_eka_link("${ZLIB_DIR}lib/libz.a"                 "${_multiarch}/libz.a")
foreach(_h ioapi.h unzip.h)
  _eka_link("${ZLIB_SRC_DIR}/contrib/minizip/${_h}" "/usr/include/minizip/${_h}")
endforeach()
foreach(_c ioapi.c unzip.c)
  file(WRITE "${ZLIB_SRC_DIR}/contrib/minizip/${_c}"
       "/* minizip comes from Debian's libminizip (-lminizip) */\ntypedef int eka_minizip_from_debian;\n")
endforeach()
