cmake_minimum_required(VERSION 3.18)
project(shaft VERSION 0.1.0 LANGUAGES CXX)

# Release by default: the tools are numerical and slow without optimisation.
if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()

option(SHAFT_BUILD_TESTS "Build the test suite" ON)
option(SHAFT_BUILD_BENCH "Build the benchmarks in bench/" ON)
option(SHAFT_SANITIZE "Build with AddressSanitizer and UndefinedBehaviorSanitizer" OFF)
option(SHAFT_WERROR "Treat warnings as errors" OFF)
option(SHAFT_FUZZ "Build the libFuzzer targets in tests/fuzz (needs clang)" OFF)

set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)

# ---- dependencies (Debian 12 packages, imported targets only) --------------
list(APPEND CMAKE_MODULE_PATH "/usr/lib/x86_64-linux-gnu/cmake/OpenVDB" "/usr/lib/cmake/OpenVDB"
     "/usr/local/lib/cmake/OpenVDB")
find_package(TBB REQUIRED)
find_package(OpenVDB REQUIRED COMPONENTS openvdb)
find_package(OpenEXR REQUIRED)
find_package(embree 3 REQUIRED)
find_package(glm REQUIRED)
find_package(nlohmann_json 3 REQUIRED)
find_package(CLI11 REQUIRED)
find_package(PNG REQUIRED)
find_package(Threads REQUIRED)

# ---- warnings and sanitizers: one interface target -------------------------
add_library(shaft_warnings INTERFACE)
target_compile_options(shaft_warnings INTERFACE -Wall -Wextra)
if(SHAFT_WERROR)
  target_compile_options(shaft_warnings INTERFACE -Werror)
endif()
if(SHAFT_SANITIZE)
  target_compile_options(shaft_warnings INTERFACE -fsanitize=address,undefined -fno-omit-frame-pointer
                         -fno-sanitize-recover=undefined)
  target_link_options(shaft_warnings INTERFACE -fsanitize=address,undefined)
endif()

if(SHAFT_FUZZ)
  if(NOT CMAKE_CXX_COMPILER_ID STREQUAL "Clang")
    message(FATAL_ERROR "SHAFT_FUZZ needs clang: configure with -DCMAKE_CXX_COMPILER=clang++")
  endif()
  target_compile_options(shaft_warnings INTERFACE -fsanitize=fuzzer-no-link,address,undefined -g)
  target_link_options(shaft_warnings INTERFACE -fsanitize=address,undefined)
endif()

# ---- the library -------------------------------------------------------------
# The library is grouped by pipeline stage (docs/architecture.md): each module is one header
# under include/shaft/<stage>/ and one source under src/<stage>/. A stage includes its own
# and lower stages only: core < sun05, io < bake, render.
set(SHAFT_STAGES core sun05 io bake render)
set(SHAFT_SOURCES)
foreach(stage ${SHAFT_STAGES})
  file(GLOB _stage_src CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/libshaft/src/${stage}/*.cpp)
  list(APPEND SHAFT_SOURCES ${_stage_src})
endforeach()
add_library(shaft STATIC ${SHAFT_SOURCES})
target_include_directories(shaft PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/libshaft/include
                           PRIVATE ${CMAKE_CURRENT_SOURCE_DIR}/libshaft/src)
target_link_libraries(shaft
  PUBLIC TBB::tbb glm::glm nlohmann_json::nlohmann_json OpenVDB::openvdb
  PRIVATE shaft_warnings OpenEXR::OpenEXR embree PNG::PNG Threads::Threads)
target_compile_definitions(shaft PRIVATE SHAFT_VERSION="${PROJECT_VERSION}")
set_target_properties(shaft PROPERTIES POSITION_INDEPENDENT_CODE ON)

# ---- tools ---------------------------------------------------------------------
add_library(shaft_tool_common STATIC tools/common/tool_common.cpp)
target_include_directories(shaft_tool_common PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/tools/common)
target_link_libraries(shaft_tool_common PUBLIC shaft CLI11::CLI11 PRIVATE shaft_warnings)

foreach(tool shaft-bake shaft-render shaft-diff shaft-merge)
  file(GLOB _tool_src CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/tools/${tool}/*.cpp)
  if(_tool_src)
    add_executable(${tool} ${_tool_src})
    target_link_libraries(${tool} PRIVATE shaft_tool_common shaft_warnings)
  endif()
endforeach()

# ---- tests ---------------------------------------------------------------------
if(SHAFT_BUILD_TESTS)
  enable_testing()
  find_package(GTest REQUIRED)
  include(GoogleTest)
  # One test executable; tests/<stage>/ mirrors the library's modules, one file each, and
  # tests/tools/ drives the built tools end to end.
  file(GLOB SHAFT_TEST_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/tests/*/test_*.cpp)
  add_executable(shaft_tests ${SHAFT_TEST_SOURCES} tests/render_fixtures.cpp)
  target_include_directories(shaft_tests PRIVATE ${CMAKE_CURRENT_SOURCE_DIR}/tests)
  target_link_libraries(shaft_tests PRIVATE shaft OpenVDB::openvdb OpenEXR::OpenEXR embree
                        GTest::gtest GTest::gtest_main shaft_warnings)
  target_compile_definitions(shaft_tests PRIVATE
    SHAFT_SOURCE_DIR="${CMAKE_CURRENT_SOURCE_DIR}"
    SHAFT_BUILD_DIR="${CMAKE_CURRENT_BINARY_DIR}")
  foreach(tool shaft-bake shaft-render shaft-diff shaft-merge)
    if(TARGET ${tool})
      string(TOUPPER ${tool} _up)
      string(REPLACE "-" "_" _up ${_up})
      target_compile_definitions(shaft_tests PRIVATE ${_up}_EXE="$<TARGET_FILE:${tool}>")
      add_dependencies(shaft_tests ${tool})
    endif()
  endforeach()
  gtest_discover_tests(shaft_tests DISCOVERY_TIMEOUT 60 PROPERTIES TIMEOUT 600)
  # The stage rule of docs/architecture.md: no file includes a header of a higher stage.
  find_package(Python3 REQUIRED COMPONENTS Interpreter)
  add_test(NAME layering COMMAND Python3::Interpreter ${CMAKE_CURRENT_SOURCE_DIR}/scripts/check_layers.py
           ${CMAKE_CURRENT_SOURCE_DIR})
  add_test(NAME layering_self_test COMMAND Python3::Interpreter
           ${CMAKE_CURRENT_SOURCE_DIR}/scripts/check_layers.py --self-test)
  # Blender tests (docs/blender.md): scripts run headless by Blender 3.4, each its own CTest
  # test, outside the gtest binary (so the ASan pass does not run them again).
  find_program(SHAFT_BLENDER blender)
  file(GLOB SHAFT_BLENDER_TESTS CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/tests/blender/test_*.py)
  foreach(script ${SHAFT_BLENDER_TESTS})
    get_filename_component(name ${script} NAME_WE)
    string(REPLACE "test_" "blender_" name ${name})
    if(SHAFT_BLENDER)
      add_test(NAME ${name} COMMAND ${SHAFT_BLENDER} -b --factory-startup -noaudio --python ${script} --
               --build ${CMAKE_CURRENT_BINARY_DIR} --out ${CMAKE_CURRENT_BINARY_DIR}/test_output/${name})
    else()
      add_test(NAME ${name} COMMAND ${CMAKE_COMMAND} -E echo
               "${name}: blender not found; install it with scripts/setup-debian.sh")
      set_tests_properties(${name} PROPERTIES WILL_FAIL ON)
    endif()
    set_tests_properties(${name} PROPERTIES TIMEOUT 600 ENVIRONMENT "OMP_NUM_THREADS=2")
  endforeach()
  # The farm path (docs/farm.md): the submit tool without a cluster, then a throwaway Slurm
  # cluster in a network + PID namespace (needs root and the Slurm packages of setup-debian.sh).
  add_test(NAME farm_tool COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/scripts/farm/farm_tool_test.sh
           ${CMAKE_CURRENT_BINARY_DIR} ${CMAKE_CURRENT_BINARY_DIR}/farm-tool-test)
  add_test(NAME farm_cluster COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/scripts/farm/cluster_test.sh
           ${CMAKE_CURRENT_BINARY_DIR} ${CMAKE_CURRENT_BINARY_DIR}/farm-cluster-test)
  set_tests_properties(farm_tool farm_cluster PROPERTIES TIMEOUT 600)
endif()

# ---- fuzz targets (scripts/fuzz.sh) ---------------------------------------------
if(SHAFT_FUZZ)
  # A target compiles only the modules it drives (instrumenting the whole library under
  # ASan takes long, and coverage outside them only dilutes the fuzzer's feedback); a
  # target without a list links the whole library.
  set(SHAFT_FUZZ_MODULES_fuzz_scene render/scene core/params)
  set(SHAFT_FUZZ_MODULES_fuzz_recipe bake/recipe core/params)
  set(SHAFT_FUZZ_MODULES_fuzz_vdb io/vdb_io core/output_file core/progress)
  file(GLOB SHAFT_FUZZ_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/tests/fuzz/fuzz_*.cpp)
  foreach(src ${SHAFT_FUZZ_SOURCES})
    get_filename_component(name ${src} NAME_WE)
    if(DEFINED SHAFT_FUZZ_MODULES_${name})
      set(_mods ${SHAFT_FUZZ_MODULES_${name}})
      list(TRANSFORM _mods PREPEND ${CMAKE_CURRENT_SOURCE_DIR}/libshaft/src/)
      list(TRANSFORM _mods APPEND .cpp)
      add_executable(${name} ${src} ${_mods})
      target_include_directories(${name} PRIVATE ${CMAKE_CURRENT_SOURCE_DIR}/libshaft/include
                                 ${CMAKE_CURRENT_SOURCE_DIR}/libshaft/src)
      target_compile_definitions(${name} PRIVATE SHAFT_VERSION="${PROJECT_VERSION}")
      target_link_libraries(${name} PRIVATE TBB::tbb glm::glm nlohmann_json::nlohmann_json OpenVDB::openvdb
                            shaft_warnings)
    else()
      add_executable(${name} ${src})
      target_link_libraries(${name} PRIVATE shaft shaft_warnings)
    endif()
    target_link_options(${name} PRIVATE -fsanitize=fuzzer)
  endforeach()
endif()

# ---- benchmarks ----------------------------------------------------------------
if(SHAFT_BUILD_BENCH)
  file(GLOB SHAFT_BENCH_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/bench/bench_*.cpp)
  foreach(src ${SHAFT_BENCH_SOURCES})
    get_filename_component(name ${src} NAME_WE)
    add_executable(${name} ${src})
    target_link_libraries(${name} PRIVATE shaft OpenVDB::openvdb shaft_warnings)
  endforeach()
endif()
