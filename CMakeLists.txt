cmake_minimum_required(VERSION 3.25)
project(voxray VERSION 0.1.0 LANGUAGES C CXX)

set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_POSITION_INDEPENDENT_CODE ON)
if(NOT CMAKE_BUILD_TYPE)
  set(CMAKE_BUILD_TYPE Release)
endif()
add_compile_options(-Wall -Wextra)

# VOXRAY_SANITIZE: a sanitizer build for scripts/sanitize and scripts/fuzz (docs/RELIABILITY.md).
#   address,undefined  AddressSanitizer + UndefinedBehaviorSanitizer, a UBSan finding aborts
#   thread             ThreadSanitizer
# Every voxray target is instrumented; the system libraries (TBB, GDCM, teem, libtiff, Mesa...)
# are not. The Python module is left out of a sanitizer build: an instrumented extension cannot
# be loaded into Debian's uninstrumented interpreter without preloading the runtime.
set(VOXRAY_SANITIZE "" CACHE STRING "Sanitizers for every voxray target: address,undefined or thread (empty: none)")
# VOXRAY_FUZZ: also build the libFuzzer harnesses of fuzz/ (clang, VOXRAY_SANITIZE=address,undefined).
# voxray_core and voxray_io then get libFuzzer's coverage instrumentation (-fsanitize=fuzzer-no-link)
# as well, so that one build directory serves both the test suite under ASan + UBSan and the
# harnesses (scripts/sanitize address, scripts/fuzz: build-asan/).
option(VOXRAY_FUZZ "Also build the libFuzzer harnesses in fuzz/ (clang, VOXRAY_SANITIZE=address,undefined)" OFF)
if(VOXRAY_SANITIZE)
  if(NOT VOXRAY_SANITIZE MATCHES "^(address,undefined|undefined,address|address|undefined|thread)$")
    message(FATAL_ERROR "VOXRAY_SANITIZE must be address,undefined or thread, not '${VOXRAY_SANITIZE}'")
  endif()
  set(VOXRAY_SANITIZER_FLAGS -fsanitize=${VOXRAY_SANITIZE} -fno-omit-frame-pointer)
  if(VOXRAY_SANITIZE MATCHES "undefined")
    list(APPEND VOXRAY_SANITIZER_FLAGS -fno-sanitize-recover=undefined)
  endif()
  add_compile_options(${VOXRAY_SANITIZER_FLAGS})
  add_link_options(${VOXRAY_SANITIZER_FLAGS})
endif()
if(VOXRAY_FUZZ AND NOT (CMAKE_CXX_COMPILER_ID MATCHES "Clang" AND VOXRAY_SANITIZE MATCHES "address"
                        AND VOXRAY_SANITIZE MATCHES "undefined"))
  message(FATAL_ERROR "VOXRAY_FUZZ needs clang (libFuzzer) and VOXRAY_SANITIZE=address,undefined: "
                      "configure with -DCMAKE_CXX_COMPILER=clang++ -DVOXRAY_SANITIZE=address,undefined")
endif()

find_package(TBB REQUIRED)
find_package(CLI11 REQUIRED)
include(cmake/IoDependencies.cmake)

# The blue-noise table is computed at build time (see src/core/blue_noise_generator.cpp).
add_executable(voxray_blue_noise_generator src/core/blue_noise_generator.cpp)
target_include_directories(voxray_blue_noise_generator PRIVATE src)
add_custom_command(
  OUTPUT ${CMAKE_CURRENT_BINARY_DIR}/generated/core/blue_noise_table.h
  COMMAND ${CMAKE_COMMAND} -E make_directory ${CMAKE_CURRENT_BINARY_DIR}/generated/core
  COMMAND voxray_blue_noise_generator ${CMAKE_CURRENT_BINARY_DIR}/generated/core/blue_noise_table.h
  DEPENDS voxray_blue_noise_generator
  COMMENT "Generating the blue-noise table")

# core: volume, transfer function, camera, scene, image. No GL, no file formats.
add_library(voxray_core STATIC ${CMAKE_CURRENT_BINARY_DIR}/generated/core/blue_noise_table.h ${VOXRAY_CORE_SOURCES})
target_include_directories(voxray_core PUBLIC src PRIVATE ${CMAKE_CURRENT_BINARY_DIR}/generated)
target_link_libraries(voxray_core PUBLIC glm::glm nlohmann_json::nlohmann_json)

# io: volume loaders, PNG, scene and preset files.
add_library(voxray_io STATIC ${VOXRAY_IO_SOURCES})
target_include_directories(voxray_io PRIVATE ${TEEM_INCLUDE_DIR} ${NIFTI_INCLUDE_DIR})
target_link_libraries(voxray_io PUBLIC voxray_core PRIVATE ${VOXRAY_IO_LIBRARIES})
target_compile_definitions(voxray_io PUBLIC VOXRAY_PRESET_DIR="${CMAKE_CURRENT_SOURCE_DIR}/presets")

if(VOXRAY_FUZZ)
  target_compile_options(voxray_core PRIVATE -fsanitize=fuzzer-no-link)
  target_compile_options(voxray_io PRIVATE -fsanitize=fuzzer-no-link)
  add_subdirectory(fuzz)
endif()

# cpu: the multi-threaded CPU ray marcher.
# Highway: portable SIMD with runtime dispatch (libhwy-dev).
pkg_check_modules(HWY REQUIRED IMPORTED_TARGET libhwy)
add_library(voxray_cpu STATIC src/cpu/cpu_renderer.cpp src/cpu/cell_mask.cpp src/cpu/simd_sampler.cpp)
target_link_libraries(voxray_cpu PUBLIC voxray_core PRIVATE TBB::tbb PkgConfig::HWY)
if(VOXRAY_SANITIZE)
  # A sanitizer build compiles and tests the SIMD kernels for AVX-512 and the scalar fallback
  # only (on a processor without AVX-512, the fallback alone): each target is the same Highway
  # source, and each one added a fifth of simd_sampler.cpp's compile and of
  # Simd.CompositeKernelMatchesTheScalarMarcher under ASan (every target runs there), which is
  # CI's longest part. The Release build (scripts/test) still builds and tests all five.
  target_compile_definitions(voxray_cpu PRIVATE "HWY_DISABLED_TARGETS=(HWY_AVX2|HWY_SSE4|HWY_SSSE3)")
endif()

# gl: the OpenGL 4.5 ray marcher and a headless EGL context (no ImGui, no windows).
pkg_check_modules(EPOXY REQUIRED IMPORTED_TARGET epoxy)
set(VOXRAY_SHADERS ${CMAKE_CURRENT_SOURCE_DIR}/src/gl/shaders/fullscreen.vert
                   ${CMAKE_CURRENT_SOURCE_DIR}/src/gl/shaders/raymarch.frag)
string(JOIN "," VOXRAY_SHADER_LIST ${VOXRAY_SHADERS})  # one argument: ';' would split it
add_custom_command(
  OUTPUT ${CMAKE_CURRENT_BINARY_DIR}/generated/gl/shaders.h
  COMMAND ${CMAKE_COMMAND} -DOUTPUT=${CMAKE_CURRENT_BINARY_DIR}/generated/gl/shaders.h
          -DSOURCES=${VOXRAY_SHADER_LIST} -P ${CMAKE_CURRENT_SOURCE_DIR}/cmake/EmbedShaders.cmake
  DEPENDS ${VOXRAY_SHADERS} ${CMAKE_CURRENT_SOURCE_DIR}/cmake/EmbedShaders.cmake
  COMMENT "Embedding GLSL shaders")
add_library(voxray_gl STATIC src/gl/egl_context.cpp src/gl/gl_renderer.cpp src/gl/gl_program.cpp
                             ${CMAKE_CURRENT_BINARY_DIR}/generated/gl/shaders.h)
target_include_directories(voxray_gl PRIVATE ${CMAKE_CURRENT_BINARY_DIR}/generated)
target_link_libraries(voxray_gl PUBLIC voxray_core PRIVATE PkgConfig::EPOXY)

# viewer: GLFW + Dear ImGui (Debian's libimgui.a holds the GLFW and OpenGL3 backends).
pkg_check_modules(GLFW REQUIRED IMPORTED_TARGET glfw3)
pkg_check_modules(IMGUI REQUIRED IMPORTED_TARGET imgui)
# session: what the viewer shows and every edit's validation, GL-free (tests/test_session.cpp).
add_library(voxray_session STATIC src/viewer/session.cpp)
target_link_libraries(voxray_session PUBLIC voxray_io voxray_core)
file(GLOB VOXRAY_VIEWER_SOURCES CONFIGURE_DEPENDS src/viewer/*.cpp)
list(REMOVE_ITEM VOXRAY_VIEWER_SOURCES ${CMAKE_CURRENT_SOURCE_DIR}/src/viewer/session.cpp)
add_library(voxray_viewer STATIC ${VOXRAY_VIEWER_SOURCES})
target_link_libraries(voxray_viewer PUBLIC voxray_session voxray_gl voxray_cpu voxray_io voxray_core PRIVATE TBB::tbb PkgConfig::GLFW PkgConfig::IMGUI PkgConfig::EPOXY)

# cli: the voxray executable.
add_executable(voxray src/cli/main.cpp)
target_link_libraries(voxray PRIVATE voxray_render voxray_viewer CLI11::CLI11)

enable_testing()
find_package(GTest REQUIRED)
file(GLOB VOXRAY_TEST_SOURCES CONFIGURE_DEPENDS tests/*.cpp)
add_executable(voxray_tests ${VOXRAY_TEST_SOURCES})
# The tests write DICOM (re-encoded, multi-frame, edited) with GDCM and TIFFs with libtiff,
# and read 16-bit PNG and EXR back with libpng / OpenEXR.
target_link_libraries(voxray_tests PRIVATE voxray_render voxray_session voxray_io voxray_cpu voxray_gl GTest::gtest_main TBB::tbb
                      TIFF::TIFF PNG::PNG OpenEXR::OpenEXR gdcmMSFF)
target_compile_definitions(voxray_tests PRIVATE
  VOXRAY_SOURCE_DIR="${CMAKE_CURRENT_SOURCE_DIR}"
  VOXRAY_SHARED_DATA="${CMAKE_CURRENT_SOURCE_DIR}/../shared/data"
  VOXRAY_EXE="$<TARGET_FILE:voxray>")
add_dependencies(voxray_tests voxray)
if(VOXRAY_SANITIZE)
  # The test files and the CLI's main() only drive the libraries, which stay at -O1: at -O0 they
  # compile in about 40% of the time under the sanitizers (test_dicom.cpp 11 s for 26 s, main.cpp
  # 12 s for 31 s, clang 14 with ASan + UBSan).
  target_compile_options(voxray_tests PRIVATE -O0)
  target_compile_options(voxray PRIVATE -O0)
endif()
include(GoogleTest)
gtest_discover_tests(voxray_tests DISCOVERY_TIMEOUT 60)
set_property(DIRECTORY APPEND PROPERTY TEST_INCLUDE_FILES ${CMAKE_CURRENT_SOURCE_DIR}/tests/slow_tests.cmake)
if(VOXRAY_SANITIZE STREQUAL "thread")
  # The tests that render on several threads (oneTBB tiles), alone: what scripts/sanitize runs
  # under ThreadSanitizer, without building every other test and the CLI.
  add_executable(voxray_threaded_tests tests/test_render.cpp tests/test_simd.cpp tests/test_empty_space.cpp)
  target_link_libraries(voxray_threaded_tests PRIVATE voxray_cpu voxray_core GTest::gtest_main TBB::tbb
                        PNG::PNG OpenEXR::OpenEXR)
  target_compile_definitions(voxray_threaded_tests PRIVATE
    VOXRAY_SOURCE_DIR="${CMAKE_CURRENT_SOURCE_DIR}"
    VOXRAY_SHARED_DATA="${CMAKE_CURRENT_SOURCE_DIR}/../shared/data"
    VOXRAY_EXE="$<TARGET_FILE:voxray>")
endif()

# bench: repeated renders in one process (see bench/README.md). Not built by default (no test
# needs them): scripts/bench builds both with --target voxray_bench bare_loop.
add_executable(voxray_bench EXCLUDE_FROM_ALL bench/voxray_bench.cpp)
target_link_libraries(voxray_bench PRIVATE voxray_io voxray_cpu voxray_gl CLI11::CLI11 PkgConfig::EPOXY)
# The speed limit of the CPU marcher: the same rays and tiles, trilinear samples only.
add_executable(bare_loop EXCLUDE_FROM_ALL bench/bare_loop.cpp)
target_link_libraries(bare_loop PRIVATE voxray_io voxray_cpu CLI11::CLI11 TBB::tbb)

# render: one scene -> picture path (CPU or GL) shared by the CLI and the Python module.
add_library(voxray_render STATIC src/render/scene_renderer.cpp)
target_link_libraries(voxray_render PUBLIC voxray_cpu voxray_io voxray_core PRIVATE voxray_gl)

if(VOXRAY_SANITIZE)
  return()  # no Python module in a sanitizer build (see VOXRAY_SANITIZE above)
endif()

# python: the `voxray` module (pybind11 + numpy), written to build/python/.
# Debian's interpreter is the one with python3-numpy (scripts/setup installs it); an
# interpreter earlier on PATH (pyenv, conda) may lack numpy or differ in ABI.
if(NOT DEFINED Python_EXECUTABLE AND EXISTS /usr/bin/python3)
  set(Python_EXECUTABLE /usr/bin/python3)
endif()
set(PYBIND11_FINDPYTHON ON)
find_package(Python 3 COMPONENTS Interpreter Development.Module REQUIRED)
find_package(pybind11 CONFIG REQUIRED)
# NO_EXTRAS: no link-time optimisation (a slow, serial link step); the module is a thin front end.
pybind11_add_module(voxray_python NO_EXTRAS python/voxray_module.cpp)
set_target_properties(voxray_python PROPERTIES OUTPUT_NAME voxray LIBRARY_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/python)
target_link_libraries(voxray_python PRIVATE voxray_render)
add_test(NAME Python.Module COMMAND ${Python_EXECUTABLE} -m unittest -v test_voxray_module
         WORKING_DIRECTORY ${CMAKE_CURRENT_SOURCE_DIR}/tests/python)
set_tests_properties(Python.Module PROPERTIES ENVIRONMENT
  "PYTHONPATH=${CMAKE_BINARY_DIR}/python;VOXRAY_EXE=$<TARGET_FILE:voxray>;VOXRAY_SOURCE_DIR=${CMAKE_CURRENT_SOURCE_DIR};VOXRAY_SHARED_DATA=${CMAKE_CURRENT_SOURCE_DIR}/../shared/data;PYTHONDONTWRITEBYTECODE=1")
