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
# The instruction set the code may use (-march), e.g. x86-64-v2 (SSE4.2: a floor is one
# instruction; the default preview's march takes 8 % less time, docs/render.md "Speed");
# empty: the compiler's default (Debian's x86-64). Images are the same bits for any value:
# no multiply-add is fused (-ffp-contract=off, which ISO C++17 mode implies already).
set(SHAFT_ARCH "" CACHE STRING "-march for every target (empty: the compiler's default)")
if(SHAFT_ARCH)
  add_compile_options(-march=${SHAFT_ARCH} -ffp-contract=off)
endif()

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
find_package(JPEG REQUIRED)
find_package(OpenSSL REQUIRED)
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
# The Sun05 table cache keys its files by a hash of the sources that compute the tables
# (libshaft/src/sun05/sun05_cache.cpp): editing them re-configures and retires old files.
file(GLOB _sun05_files CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/libshaft/src/sun05/*)
list(SORT _sun05_files)
set(_sun05_hashes "")
foreach(_f ${_sun05_files})
  file(SHA256 ${_f} _h)
  string(APPEND _sun05_hashes "${_h}")
endforeach()
string(SHA256 SHAFT_SUN05_SOURCE_HASH "${_sun05_hashes}")
string(SUBSTRING ${SHAFT_SUN05_SOURCE_HASH} 0 16 SHAFT_SUN05_SOURCE_HASH)
set_property(DIRECTORY APPEND PROPERTY CMAKE_CONFIGURE_DEPENDS ${_sun05_files})
set_source_files_properties(${CMAKE_CURRENT_SOURCE_DIR}/libshaft/src/sun05/sun05_cache.cpp PROPERTIES
  COMPILE_DEFINITIONS SHAFT_SUN05_SOURCE_HASH="${SHAFT_SUN05_SOURCE_HASH}")
target_include_directories(shaft PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/libshaft/include
                           PRIVATE ${CMAKE_CURRENT_SOURCE_DIR}/libshaft/src)
target_link_libraries(shaft
  PUBLIC TBB::tbb glm::glm nlohmann_json::nlohmann_json OpenVDB::openvdb
  PRIVATE shaft_warnings OpenEXR::OpenEXR embree PNG::PNG JPEG::JPEG OpenSSL::Crypto Threads::Threads)
target_compile_definitions(shaft PRIVATE SHAFT_VERSION="${PROJECT_VERSION}")
set_target_properties(shaft PROPERTIES POSITION_INDEPENDENT_CODE ON)

# ---- tools ---------------------------------------------------------------------
add_library(shaft_tool_common STATIC tools/common/tool_common.cpp)
target_include_directories(shaft_tool_common PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/tools/common)
target_link_libraries(shaft_tool_common PUBLIC shaft CLI11::CLI11 PRIVATE shaft_warnings)
# PIC: the Python module links it too (tool::prefer_huge_pages, the heap policy of shaft-render).
set_target_properties(shaft_tool_common PROPERTIES POSITION_INDEPENDENT_CODE ON)

foreach(tool shaft-bake shaft-render shaft-diff shaft-merge)
  file(GLOB _tool_src CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/tools/${tool}/*.cpp)
  if(_tool_src)
    add_executable(${tool} ${_tool_src})
    target_link_libraries(${tool} PRIVATE shaft_tool_common shaft_warnings)
  endif()
endforeach()

# ---- the Python module (tools/python, docs/python.md) ----------------------------
# Against Debian's /usr/bin/python3 (3.11), the interpreter Debian's Blender embeds; not
# another python3 on PATH. On by default when pybind11 (pybind11-dev) is found.
set(SHAFT_PYTHON_EXECUTABLE /usr/bin/python3 CACHE FILEPATH "The Python the shaft module is built for")
set(_py_found OFF)
if(EXISTS ${SHAFT_PYTHON_EXECUTABLE} AND NOT SHAFT_SANITIZE AND NOT SHAFT_FUZZ)
  set(Python_EXECUTABLE ${SHAFT_PYTHON_EXECUTABLE})
  find_package(Python 3.11 EXACT QUIET COMPONENTS Interpreter Development.Module)
  if(Python_FOUND)
    find_package(pybind11 CONFIG QUIET)
    set(_py_found ${pybind11_FOUND})
  endif()
endif()
# AUTO (the default) looks again at every configure, so that a build tree configured before
# pybind11-dev was installed picks the module up.
set(SHAFT_BUILD_PYTHON AUTO CACHE STRING "Build the shaft Python module: ON, OFF or AUTO (on when pybind11-dev is found)")
set_property(CACHE SHAFT_BUILD_PYTHON PROPERTY STRINGS AUTO ON OFF)
if(SHAFT_BUILD_PYTHON STREQUAL "AUTO")
  set(_py_build ${_py_found})
else()
  set(_py_build ${SHAFT_BUILD_PYTHON})
endif()
if(_py_build)
  if(NOT pybind11_FOUND)
    find_package(pybind11 CONFIG REQUIRED)
  endif()
  add_subdirectory(tools/python)
endif()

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
  # The tests' tools and tables use a Sun05 table cache of the build tree's own, not the
  # user's (~/.cache/shaft): a test run neither reads nor rewrites the user's files.
  gtest_discover_tests(shaft_tests DISCOVERY_TIMEOUT 60 PROPERTIES TIMEOUT 600
                       ENVIRONMENT "SHAFT_CACHE_DIR=${CMAKE_CURRENT_BINARY_DIR}/test-cache")
  # The stage rule of docs/architecture.md: no file includes a header of a higher stage.
  find_package(Python3 REQUIRED COMPONENTS Interpreter)
  add_test(NAME layering COMMAND Python3::Interpreter ${CMAKE_CURRENT_SOURCE_DIR}/scripts/check_layers.py
           ${CMAKE_CURRENT_SOURCE_DIR})
  add_test(NAME layering_self_test COMMAND Python3::Interpreter
           ${CMAKE_CURRENT_SOURCE_DIR}/scripts/check_layers.py --self-test)
  # No tracked text file holds merge-conflict markers or cites a file the repository lacks.
  add_test(NAME no_conflict_markers COMMAND Python3::Interpreter ${CMAKE_CURRENT_SOURCE_DIR}/scripts/check_text.py
           ${CMAKE_CURRENT_SOURCE_DIR})
  add_test(NAME no_conflict_markers_self_test COMMAND Python3::Interpreter
           ${CMAKE_CURRENT_SOURCE_DIR}/scripts/check_text.py --self-test)
  # Every doc picture's command is still shown in its doc and still runs (small, coarse):
  # docs/make_pictures.py; its own CTest test, so the ASan pass does not repeat it.
  if(TARGET shaft-bake AND TARGET shaft-render)
    # /usr/bin/python3: the figures need Debian's python3-openvdb and matplotlib.
    add_test(NAME doc_pictures COMMAND /usr/bin/python3 ${CMAKE_CURRENT_SOURCE_DIR}/docs/make_pictures.py
             --check ${CMAKE_CURRENT_BINARY_DIR}/doc-pictures --bin $<TARGET_FILE_DIR:shaft-render>)
    set_tests_properties(doc_pictures PROPERTIES TIMEOUT 900)
  endif()
  # Faults of the real tools (issue 17): full disk, read-only and vanishing output
  # directories, SIGKILL mid-write, concurrent writers, hostile names; and grids written by
  # pyopenvdb. Scripts, so they run once (not again in the sanitizer pass); 77 = skipped.
  foreach(fault full readonly vanished killed concurrent names longrun renderlong)
    add_test(NAME faults.${fault} COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/tests/tools/faults.sh ${fault}
             $<TARGET_FILE_DIR:shaft-bake>)
    set_tests_properties(faults.${fault} PROPERTIES SKIP_RETURN_CODE 77 TIMEOUT 300)
  endforeach()
  # Debian's pyopenvdb is built for /usr/bin/python3, not for another python3 on PATH.
  find_program(SHAFT_SYSTEM_PYTHON NAMES python3 PATHS /usr/bin NO_DEFAULT_PATH)
  if(NOT SHAFT_SYSTEM_PYTHON)
    set(SHAFT_SYSTEM_PYTHON ${Python3_EXECUTABLE})
  endif()
  add_test(NAME foreign_grids COMMAND ${SHAFT_SYSTEM_PYTHON} ${CMAKE_CURRENT_SOURCE_DIR}/tests/tools/foreign_grids.py
           $<TARGET_FILE_DIR:shaft-bake>)
  set_tests_properties(foreign_grids PROPERTIES SKIP_RETURN_CODE 77 TIMEOUT 300)
  # The --schema dumps against an independent validator (python3-jsonschema): every bundled
  # scene and recipe is valid, what the tools refuse is refused.
  add_test(NAME schema_validates COMMAND ${SHAFT_SYSTEM_PYTHON} ${CMAKE_CURRENT_SOURCE_DIR}/tests/tools/schema_check.py
           $<TARGET_FILE_DIR:shaft-bake> ${CMAKE_CURRENT_SOURCE_DIR})
  set_tests_properties(schema_validates PROPERTIES SKIP_RETURN_CODE 77 TIMEOUT 300)
  # The Python module's tests (tests/python, docs/python.md): pytest on /usr/bin/python3 with
  # the build tree's module, one CTest test per file.
  if(TARGET _shaft)
    file(GLOB SHAFT_PYTHON_TESTS CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/tests/python/test_*.py)
    foreach(script ${SHAFT_PYTHON_TESTS})
      get_filename_component(name ${script} NAME_WE)
      string(REPLACE "test_" "python." name ${name})
      add_test(NAME ${name} COMMAND ${SHAFT_PYTHON_EXECUTABLE} -m pytest -q -p no:cacheprovider ${script})
      set_tests_properties(${name} PROPERTIES TIMEOUT 600 ENVIRONMENT
        "PYTHONPATH=${SHAFT_PYTHON_DIR};SHAFT_BUILD_DIR=${CMAKE_CURRENT_BINARY_DIR};SHAFT_CACHE_DIR=${CMAKE_CURRENT_BINARY_DIR}/test-cache")
    endforeach()
  endif()
  # Blender tests (docs/blender.md): scripts run headless by Blender 3.4, each its own CTest
  # test, outside the gtest binary (so the ASan pass does not run them again). An uncaught
  # exception in a script fails its test (--python-exit-code; without it Blender exits 0).
  find_program(SHAFT_BLENDER blender)
  file(GLOB SHAFT_BLENDER_TESTS CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/tests/blender/test_*.py)
  foreach(script ${SHAFT_BLENDER_TESTS})
    get_filename_component(name ${script} NAME_WE)
    string(REPLACE "test_" "blender_" name ${name})
    if(SHAFT_BLENDER)
      add_test(NAME ${name} COMMAND ${SHAFT_BLENDER} -b --factory-startup -noaudio --python-exit-code 1 --python ${script} --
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
  set(SHAFT_FUZZ_MODULES_fuzz_scene render/scene render/keys core/params core/schema)
  set(SHAFT_FUZZ_MODULES_fuzz_specs render/scene render/keys render/region core/frames core/params core/schema)
  set(SHAFT_FUZZ_MODULES_fuzz_recipe bake/recipe core/params core/schema)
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
