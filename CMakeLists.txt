# Builds the generated C of every model in generated/ into libraries that C and
# C++ programs link, and installs them as a CMake package:
#     find_package(hapgen REQUIRED)
#     target_link_libraries(app PRIVATE hapgen::torus)
# Per model M: hapgen::M (our generated C) and hapgen::M_casadi (CasADi's C).
cmake_minimum_required(VERSION 3.18)   # file(ARCHIVE_EXTRACT)
project(hapgen VERSION 0.1.0 LANGUAGES C CXX)

option(BUILD_SHARED_LIBS "Build shared libraries (the Python handle needs them)" ON)
option(HAPGEN_BUILD_EXAMPLES "Build the programs in runtime/examples" ON)
if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()

include(GNUInstallDirs)
include(CMakePackageConfigHelpers)
include(${CMAKE_CURRENT_SOURCE_DIR}/generated/models.cmake)

# CasADi's artefacts of each model, the saved Functions (<model>_<f>_ca.casadi) and
# CasADi's C of them (<model>_casadi.c/.h): generated/ holds them in one archive per model
# (CasADi renders both from the spec; they compress 5-12x); expanded here into
# <build>/casadi/<model>/ at configure time, and again whenever the archive changes (a
# configure dependency: `cmake --build` re-runs the configure step).  archive.sha256
# records which archive the files came from (the Python readers,
# codegen/casadi_archive.py, use them only if it matches).
set(HAPGEN_CASADI_DIR ${CMAKE_CURRENT_BINARY_DIR}/casadi)
function(hapgen_expand_casadi_archive model archive)
  set(dest ${HAPGEN_CASADI_DIR}/${model})
  if(NOT EXISTS ${archive})
    message(FATAL_ERROR "${archive} is missing (run `hapgen regenerate`): it holds "
      "${model}'s CasADi C and saved Functions")
  endif()
  set_property(DIRECTORY APPEND PROPERTY CMAKE_CONFIGURE_DEPENDS ${archive})
  file(SHA256 ${archive} digest)
  set(expanded "")
  if(EXISTS ${dest}/archive.sha256)
    file(READ ${dest}/archive.sha256 expanded)
  endif()
  if(NOT expanded STREQUAL digest)
    file(REMOVE_RECURSE ${dest})
    file(ARCHIVE_EXTRACT INPUT ${archive} DESTINATION ${dest})
    # the members carry mtime 0 (a deterministic archive): stamp them now, or the build
    # would keep objects compiled from an older expansion
    file(GLOB expanded_files ${dest}/*)
    file(TOUCH ${expanded_files})
    file(WRITE ${dest}/archive.sha256 ${digest})
  endif()
endfunction()

find_library(MATH_LIBRARY m)
set(HAPGEN_TARGETS)
foreach(model IN LISTS HAPGEN_MODELS)
  set(dir ${CMAKE_CURRENT_SOURCE_DIR}/generated/${model})
  hapgen_expand_casadi_archive(${model} ${dir}/casadi/${model}_functions.casadi.tar.gz)
  foreach(variant IN ITEMS "" "_casadi")
    set(target hapgen_${model}${variant})
    if(variant STREQUAL "")
      add_library(${target} ${dir}/${model}.c)
      set(include_dir ${dir})
      set(header ${dir}/${model}.h)
      target_compile_options(${target} PRIVATE
        $<$<C_COMPILER_ID:GNU,Clang>:-Wall -Wextra -Wpedantic>)
    else()
      add_library(${target} ${HAPGEN_CASADI_DIR}/${model}/${model}_casadi.c)
      set(include_dir ${HAPGEN_CASADI_DIR}/${model})
      set(header ${HAPGEN_CASADI_DIR}/${model}/${model}_casadi.h)
    endif()
    target_include_directories(${target} PUBLIC
      $<BUILD_INTERFACE:${include_dir}>
      $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}/hapgen>)
    if(MATH_LIBRARY)
      target_link_libraries(${target} PUBLIC ${MATH_LIBRARY})
    endif()
    set_target_properties(${target} PROPERTIES
      C_STANDARD 99 C_STANDARD_REQUIRED ON
      POSITION_INDEPENDENT_CODE ON
      EXPORT_NAME ${model}${variant}
      PUBLIC_HEADER ${header})
    add_library(hapgen::${model}${variant} ALIAS ${target})
    list(APPEND HAPGEN_TARGETS ${target})
  endforeach()
  # our C against CasADi's C, same flags, same run (`hapgen bench`); not installed
  add_executable(bench_${model} ${dir}/bench/${model}_bench.c)
  target_link_libraries(bench_${model} PRIVATE hapgen::${model} hapgen::${model}_casadi)
endforeach()

# The dumbbell's hybrid system (contacts, impacts, releases) on its generated functions.
if("dumbbell" IN_LIST HAPGEN_MODELS)
  add_library(hapgen_dumbbell_hybrid runtime/hybrid/dumbbell_hybrid.c
    runtime/hybrid/dumbbell_model_c.c)
  target_include_directories(hapgen_dumbbell_hybrid PUBLIC
    $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/runtime/hybrid>
    $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}/hapgen>)
  target_link_libraries(hapgen_dumbbell_hybrid PUBLIC hapgen::dumbbell)
  target_compile_options(hapgen_dumbbell_hybrid PRIVATE
    $<$<C_COMPILER_ID:GNU,Clang>:-Wall -Wextra -Wpedantic>)
  set_target_properties(hapgen_dumbbell_hybrid PROPERTIES
    C_STANDARD 99 C_STANDARD_REQUIRED ON POSITION_INDEPENDENT_CODE ON
    EXPORT_NAME dumbbell_hybrid
    PUBLIC_HEADER ${CMAKE_CURRENT_SOURCE_DIR}/runtime/hybrid/dumbbell_hybrid.h)
  add_library(hapgen::dumbbell_hybrid ALIAS hapgen_dumbbell_hybrid)
  list(APPEND HAPGEN_TARGETS hapgen_dumbbell_hybrid)
endif()

# The servo loop (runtime/servo): controller, simulated PUMA and user; C++17 with Eigen.
# `hapgen run SCENE` builds only this target, so only the models it links.
find_package(Eigen3 3.3 QUIET NO_MODULE)
# The loop's model backends (runtime/servo/backends.hpp): our C, CasADi's generated C
# (always built) and the saved .casadi Functions (expanded into <build>/casadi/<model>
# above) through CasADi's C++ library, which the
# casadi wheel ships (libcasadi.so, include/, cmake/casadi-config.cmake): found from the
# installed Python package unless casadi_DIR is given.  Without it the servo still builds,
# and a scene asking for backend "casadi" fails naming what is missing.
option(HAPGEN_WITH_CASADI "Link CasADi's C++ library into the servo loop if found" ON)
if(HAPGEN_WITH_CASADI AND NOT casadi_DIR)
  find_package(Python3 COMPONENTS Interpreter QUIET)
  if(Python3_Interpreter_FOUND)
    execute_process(COMMAND ${Python3_EXECUTABLE} -c
      "import casadi, os; print(os.path.join(os.path.dirname(casadi.__file__), 'cmake'))"
      OUTPUT_VARIABLE _hapgen_casadi_dir RESULT_VARIABLE _hapgen_casadi_rc
      OUTPUT_STRIP_TRAILING_WHITESPACE ERROR_QUIET)
    if(_hapgen_casadi_rc EQUAL 0 AND EXISTS "${_hapgen_casadi_dir}/casadi-config.cmake")
      set(casadi_DIR "${_hapgen_casadi_dir}" CACHE PATH "CasADi's CMake config (casadi wheel)")
    endif()
  endif()
endif()
if(HAPGEN_WITH_CASADI)
  find_package(casadi CONFIG QUIET)
endif()
if(casadi_FOUND)
  message(STATUS "CasADi C++ library: ${casadi_DIR} (servo backend \"casadi\" available)")
else()
  message(STATUS "CasADi C++ library not found: the servo loop's \"casadi\" backend is off")
endif()

# The loop's parts (servo.cpp: controllers, plant, hand) with the model seam and its three
# backends, compiled once for the three executables that share them (no source of theirs
# depends on which executable it is in: HAPGEN_ADMITTANCE is read by servo_main.cpp only).
function(hapgen_loop_objects)
  add_library(hapgen_loop OBJECT runtime/servo/servo.cpp runtime/servo/backends.cpp)
  target_link_libraries(hapgen_loop PUBLIC hapgen::puma560 hapgen::torus
    hapgen::puma560_casadi hapgen::torus_casadi Eigen3::Eigen)
  target_include_directories(hapgen_loop PUBLIC ${CMAKE_CURRENT_BINARY_DIR}/servo_generated)
  target_compile_definitions(hapgen_loop PUBLIC HAPGEN_CASADI_DIR="${HAPGEN_CASADI_DIR}")
  if(casadi_FOUND)
    target_sources(hapgen_loop PRIVATE runtime/servo/backends_casadi.cpp)
    target_link_libraries(hapgen_loop PUBLIC casadi::casadi)
    target_compile_definitions(hapgen_loop PUBLIC HAPGEN_WITH_CASADI)
  endif()
  set_target_properties(hapgen_loop PROPERTIES CXX_STANDARD 17 CXX_STANDARD_REQUIRED ON)
  target_compile_options(hapgen_loop PRIVATE $<$<CXX_COMPILER_ID:GNU,Clang>:-Wall -Wextra>)
endfunction()

# One executable of the loop: the shared parts and ARGN (its main and other sources).
function(hapgen_loop_executable target)
  add_executable(${target} ${ARGN})
  target_link_libraries(${target} PRIVATE hapgen_loop)
  set_target_properties(${target} PROPERTIES CXX_STANDARD 17 CXX_STANDARD_REQUIRED ON)
  target_compile_options(${target} PRIVATE $<$<CXX_COMPILER_ID:GNU,Clang>:-Wall -Wextra>)
endfunction()

if(Eigen3_FOUND AND "puma560" IN_LIST HAPGEN_MODELS AND "torus" IN_LIST HAPGEN_MODELS)
  include(${CMAKE_CURRENT_SOURCE_DIR}/runtime/servo/guard_codes.cmake)
  set(_hapgen_guarded puma560 torus)
  if("dumbbell" IN_LIST HAPGEN_MODELS)
    list(APPEND _hapgen_guarded dumbbell)
  endif()
  hapgen_write_guard_codes(${CMAKE_CURRENT_BINARY_DIR}/servo_generated/hapgen_guard_codes.h
    ${_hapgen_guarded})
  hapgen_loop_objects()
  hapgen_loop_executable(hapgen_servo runtime/servo/servo_main.cpp)
  # the admittance display of the dumbbell (4.1): the same loop, linking the dumbbell too,
  # its hybrid module on the dumbbell's backends (backend.dumbbell)
  if("dumbbell" IN_LIST HAPGEN_MODELS)
    hapgen_loop_executable(hapgen_admittance runtime/servo/servo_main.cpp
      runtime/servo/admittance.cpp runtime/servo/backends_dumbbell.cpp)
    target_compile_definitions(hapgen_admittance PRIVATE HAPGEN_ADMITTANCE)
    target_link_libraries(hapgen_admittance PRIVATE hapgen::dumbbell_hybrid
      hapgen::dumbbell_casadi)
  endif()
  # --realtime: the robot process, the wall-clock loop and the allocation counter
  # (runtime/servo/realtime*.{hpp,cpp}, robot_link.*, alloc_count.cpp)
  find_package(Threads REQUIRED)
  add_library(hapgen_realtime OBJECT runtime/servo/realtime.cpp runtime/servo/robot_link.cpp
    runtime/servo/alloc_count.cpp)
  target_link_libraries(hapgen_realtime PUBLIC hapgen_loop Threads::Threads)
  set_target_properties(hapgen_realtime PROPERTIES CXX_STANDARD 17 CXX_STANDARD_REQUIRED ON)
  target_compile_options(hapgen_realtime PRIVATE $<$<CXX_COMPILER_ID:GNU,Clang>:-Wall -Wextra>)
  # the robot process steps the same plant, on the scene's backends
  hapgen_loop_executable(hapgen_robot_sim runtime/servo/robot_sim_main.cpp)
  foreach(exe IN ITEMS hapgen_servo hapgen_admittance hapgen_robot_sim)
    if(TARGET ${exe})
      target_link_libraries(${exe} PRIVATE hapgen_realtime)
      if(NOT exe STREQUAL "hapgen_robot_sim")
        # building the loop builds the robot process it starts (--realtime).  With Ninja a
        # dependency of the link step only: add_dependencies holds back every compile of
        # ${exe} until hapgen_robot_sim is linked (admittance.cpp, the longest compile,
        # then ran alone at the end of a build: 129 -> 108 s on 2 cores); Make needs the
        # target dependency to know how to make the file
        if(CMAKE_GENERATOR MATCHES "Ninja")
          set_property(TARGET ${exe} APPEND PROPERTY LINK_DEPENDS
            $<TARGET_FILE:hapgen_robot_sim>)
        else()
          add_dependencies(${exe} hapgen_robot_sim)
        endif()
      endif()
    endif()
  endforeach()
elseif(NOT Eigen3_FOUND)
  message(STATUS "Eigen3 not found: the servo loop (runtime/servo) is not built")
endif()

install(TARGETS ${HAPGEN_TARGETS} EXPORT hapgenTargets
  ARCHIVE DESTINATION ${CMAKE_INSTALL_LIBDIR}
  LIBRARY DESTINATION ${CMAKE_INSTALL_LIBDIR}
  RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR}
  PUBLIC_HEADER DESTINATION ${CMAKE_INSTALL_INCLUDEDIR}/hapgen)
install(EXPORT hapgenTargets NAMESPACE hapgen::
  DESTINATION ${CMAKE_INSTALL_LIBDIR}/cmake/hapgen)
file(WRITE ${CMAKE_CURRENT_BINARY_DIR}/hapgenConfig.cmake
  "include(\"\${CMAKE_CURRENT_LIST_DIR}/hapgenTargets.cmake\")\n")
write_basic_package_version_file(${CMAKE_CURRENT_BINARY_DIR}/hapgenConfigVersion.cmake
  COMPATIBILITY SameMinorVersion)
install(FILES ${CMAKE_CURRENT_BINARY_DIR}/hapgenConfig.cmake
  ${CMAKE_CURRENT_BINARY_DIR}/hapgenConfigVersion.cmake
  DESTINATION ${CMAKE_INSTALL_LIBDIR}/cmake/hapgen)

if(HAPGEN_BUILD_EXAMPLES AND "torus" IN_LIST HAPGEN_MODELS)
  add_executable(torus_demo runtime/examples/torus_demo.c)
  target_link_libraries(torus_demo PRIVATE hapgen::torus)
  add_executable(torus_demo_cpp runtime/examples/torus_demo.cpp)
  target_link_libraries(torus_demo_cpp PRIVATE hapgen::torus)
  set_target_properties(torus_demo_cpp PROPERTIES CXX_STANDARD 17)
endif()
