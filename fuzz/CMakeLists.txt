# libFuzzer harnesses for the loaders and the scene / TF / PNG parsers (docs/RELIABILITY.md).
# A project of its own so that the main build stays as it is: it compiles the core and io
# sources of ../src with clang's -fsanitize=fuzzer-no-link,address,undefined and links each
# harness with -fsanitize=fuzzer,address,undefined. No GL, viewer or Python.
# Configure it on its own or through the top-level option VOXRAY_FUZZ (OFF by default):
#   cmake -S fuzz -B build-fuzz -DCMAKE_CXX_COMPILER=clang++ -DCMAKE_C_COMPILER=clang
#   cmake -S . -B build-fuzz -DVOXRAY_FUZZ=ON -DCMAKE_CXX_COMPILER=clang++ -DCMAKE_C_COMPILER=clang
# (scripts/fuzz does the first, builds the seed corpora and runs every harness).
cmake_minimum_required(VERSION 3.25)
project(voxray_fuzz LANGUAGES C CXX)
if(NOT CMAKE_CXX_COMPILER_ID MATCHES "Clang")
  message(FATAL_ERROR "VOXRAY_FUZZ needs clang (libFuzzer): configure with -DCMAKE_CXX_COMPILER=clang++")
endif()

set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
if(NOT CMAKE_BUILD_TYPE)
  set(CMAKE_BUILD_TYPE RelWithDebInfo)
endif()
get_filename_component(VOXRAY_ROOT ${CMAKE_CURRENT_SOURCE_DIR}/.. ABSOLUTE)

include(${VOXRAY_ROOT}/cmake/IoDependencies.cmake)

# Sanitizer flags: the libraries get coverage instrumentation without libFuzzer's main,
# UBSan findings abort (so that libFuzzer records them as crashes).
set(VOXRAY_SAN_FLAGS -fsanitize=address,undefined -fno-sanitize-recover=all -fno-omit-frame-pointer)

# The blue-noise table generator runs at build time: no sanitizers needed.
add_executable(voxray_blue_noise_generator ${VOXRAY_ROOT}/src/core/blue_noise_generator.cpp)
target_include_directories(voxray_blue_noise_generator PRIVATE ${VOXRAY_ROOT}/src)
add_custom_command(
  OUTPUT ${CMAKE_CURRENT_BINARY_DIR}/generated/core/blue_noise_table.h
  COMMAND ${CMAKE_COMMAND} -E make_directory ${CMAKE_CURRENT_BINARY_DIR}/generated/core
  COMMAND voxray_blue_noise_generator ${CMAKE_CURRENT_BINARY_DIR}/generated/core/blue_noise_table.h
  DEPENDS voxray_blue_noise_generator)

add_library(voxray_core_fuzz STATIC ${CMAKE_CURRENT_BINARY_DIR}/generated/core/blue_noise_table.h ${VOXRAY_CORE_SOURCES})
target_include_directories(voxray_core_fuzz PUBLIC ${VOXRAY_ROOT}/src PRIVATE ${CMAKE_CURRENT_BINARY_DIR}/generated)
target_link_libraries(voxray_core_fuzz PUBLIC glm::glm nlohmann_json::nlohmann_json)

add_library(voxray_io_fuzz STATIC ${VOXRAY_IO_SOURCES})
target_include_directories(voxray_io_fuzz PRIVATE ${TEEM_INCLUDE_DIR} ${NIFTI_INCLUDE_DIR})
target_link_libraries(voxray_io_fuzz PUBLIC voxray_core_fuzz PRIVATE ${VOXRAY_IO_LIBRARIES})
target_compile_definitions(voxray_io_fuzz PUBLIC VOXRAY_PRESET_DIR="${VOXRAY_ROOT}/presets")

foreach(lib voxray_core_fuzz voxray_io_fuzz)
  target_compile_options(${lib} PRIVATE -fsanitize=fuzzer-no-link ${VOXRAY_SAN_FLAGS})
endforeach()

set(VOXRAY_HARNESSES nifti nrrd metaimage vtk_legacy vtkjs raw dicom tiff scene tf png)
foreach(name ${VOXRAY_HARNESSES})
  add_executable(fuzz_${name} fuzz_${name}.cpp)
  target_include_directories(fuzz_${name} PRIVATE ${CMAKE_CURRENT_SOURCE_DIR})
  target_compile_options(fuzz_${name} PRIVATE -fsanitize=fuzzer ${VOXRAY_SAN_FLAGS})
  target_link_options(fuzz_${name} PRIVATE -fsanitize=fuzzer ${VOXRAY_SAN_FLAGS})
  target_link_libraries(fuzz_${name} PRIVATE voxray_io_fuzz ZLIB::ZLIB)
  target_compile_definitions(fuzz_${name} PRIVATE VOXRAY_SOURCE_DIR="${VOXRAY_ROOT}")
endforeach()
