cmake_minimum_required(VERSION 3.22)
project(getup_native LANGUAGES CXX)

# Pinocchio's C++ CasADi backend, compiled against the pip wheels only:
# libpinocchio (and its cmeel dependencies) and casadi ship headers and CMake configs.
set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
if(NOT CMAKE_BUILD_TYPE)
  set(CMAKE_BUILD_TYPE Release)
endif()

find_package(Python COMPONENTS Interpreter Development.Module REQUIRED)
execute_process(
  COMMAND "${Python_EXECUTABLE}" -c
    "import casadi, os, importlib.metadata as m; print(os.path.dirname(casadi.__file__)); print(m.distribution('libpinocchio').locate_file('cmeel.prefix'))"
  OUTPUT_VARIABLE _prefixes OUTPUT_STRIP_TRAILING_WHITESPACE COMMAND_ERROR_IS_FATAL ANY)
string(REPLACE "\n" ";" _prefixes "${_prefixes}")
list(GET _prefixes 0 CASADI_DIR)
list(GET _prefixes 1 CMEEL_PREFIX)
list(APPEND CMAKE_PREFIX_PATH "${CASADI_DIR}" "${CMEEL_PREFIX}")
message(STATUS "casadi from ${CASADI_DIR}; pinocchio from ${CMEEL_PREFIX}")

find_package(casadi REQUIRED)
find_package(pinocchio REQUIRED)
find_package(pybind11 CONFIG REQUIRED)

# pip builds in a fresh isolated environment every time, so an incremental build never applies
# and this file would take ~2 minutes to compile on every install. Keep the compiled module in a
# per-user cache keyed by its source and every version it is compiled or linked against.
if(DEFINED ENV{GETUP_NATIVE_CACHE})
  set(_cache_root "$ENV{GETUP_NATIVE_CACHE}")
elseif(DEFINED ENV{XDG_CACHE_HOME})
  set(_cache_root "$ENV{XDG_CACHE_HOME}/getup/native")
else()
  set(_cache_root "$ENV{HOME}/.cache/getup/native")
endif()
set(_source "${CMAKE_CURRENT_SOURCE_DIR}/robot/native/pinocchio_casadi.cpp")
file(SHA256 "${_source}" _source_hash)
file(SHA256 "${CMAKE_CURRENT_LIST_FILE}" _cmake_hash)
string(SHA256 _key "${_source_hash};${_cmake_hash};casadi-${casadi_VERSION};pinocchio-${pinocchio_VERSION};\
boost-${Boost_VERSION};eigen-${Eigen3_VERSION};urdfdom-${urdfdom_VERSION};pybind11-${pybind11_VERSION};\
${Python_SOABI};${CMAKE_CXX_COMPILER_ID}-${CMAKE_CXX_COMPILER_VERSION};${CMAKE_BUILD_TYPE}")
string(SUBSTRING "${_key}" 0 16 _key)
set(_module "_pinocchio_casadi.${Python_SOABI}${CMAKE_SHARED_MODULE_SUFFIX}")
set(_cached "${_cache_root}/${_key}/${_module}")

if(EXISTS "${_cached}" AND NOT GETUP_NATIVE_REBUILD)
  message(STATUS "getup: reusing the compiled module ${_cached}")
  install(FILES "${_cached}" DESTINATION robot)
else()
  message(STATUS "getup: compiling Pinocchio's CasADi backend (about 2 minutes); cached as ${_cached}")
  # NO_EXTRAS: link-time optimisation of this template-heavy file costs minutes and buys nothing
  # (the module runs once per model to record expression graphs).
  pybind11_add_module(_pinocchio_casadi MODULE NO_EXTRAS "${_source}")
  target_link_libraries(_pinocchio_casadi PRIVATE casadi::casadi pinocchio::pinocchio_parsers pinocchio::pinocchio_headers)
  # The module is installed as site-packages/robot/_pinocchio_casadi*.so, beside the casadi package
  # and the cmeel prefix that `pin` installs: find their shared libraries there at run time. The
  # build-tree file carries the same relative rpath, so the cached copy works once installed.
  set_target_properties(_pinocchio_casadi PROPERTIES
    INSTALL_RPATH "$ORIGIN/../casadi;$ORIGIN/../cmeel.prefix/lib"
    BUILD_WITH_INSTALL_RPATH ON)
  add_custom_command(TARGET _pinocchio_casadi POST_BUILD
    COMMAND "${CMAKE_COMMAND}" -E make_directory "${_cache_root}/${_key}"
    COMMAND "${CMAKE_COMMAND}" -E copy "$<TARGET_FILE:_pinocchio_casadi>" "${_cached}")
  install(TARGETS _pinocchio_casadi LIBRARY DESTINATION robot)
endif()
