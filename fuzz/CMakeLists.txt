# libFuzzer harnesses for the loaders and the scene / TF / PNG parsers (docs/RELIABILITY.md).
# Added by the top-level CMakeLists.txt when VOXRAY_FUZZ is ON, in a clang ASan + UBSan build
# (VOXRAY_SANITIZE=address,undefined) whose voxray_core and voxray_io carry libFuzzer's coverage
# instrumentation (-fsanitize=fuzzer-no-link): the same libraries the test suite runs on under
# the sanitizers. Each harness links libFuzzer's main (-fsanitize=fuzzer). scripts/fuzz
# configures it into build-asan/ (scripts/lib/sanitizer_build.sh), builds the harnesses it runs, writes
# the seed corpora and runs them:
#   cmake -S . -B build-asan -DCMAKE_CXX_COMPILER=clang++ -DCMAKE_C_COMPILER=clang \
#         -DVOXRAY_SANITIZE=address,undefined -DVOXRAY_FUZZ=ON
set(VOXRAY_HARNESSES nifti nrrd metaimage vtk_legacy vtkjs raw dicom tiff scene tf png)
foreach(name ${VOXRAY_HARNESSES})
  add_executable(fuzz_${name} fuzz_${name}.cpp)
  target_include_directories(fuzz_${name} PRIVATE ${CMAKE_CURRENT_SOURCE_DIR})
  target_compile_options(fuzz_${name} PRIVATE -fsanitize=fuzzer)
  target_link_options(fuzz_${name} PRIVATE -fsanitize=fuzzer)
  target_link_libraries(fuzz_${name} PRIVATE voxray_io ZLIB::ZLIB)
  target_compile_definitions(fuzz_${name} PRIVATE VOXRAY_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
endforeach()
