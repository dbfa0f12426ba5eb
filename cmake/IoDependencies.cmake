# The packages, sources and link libraries of the core and io libraries (the fuzz harnesses of
# fuzz/ link the same voxray_io, so that a new loader enters both).
get_filename_component(VOXRAY_ROOT ${CMAKE_CURRENT_LIST_DIR}/.. ABSOLUTE)
find_package(glm REQUIRED)
find_package(nlohmann_json REQUIRED)
find_package(ZLIB REQUIRED)
find_package(pugixml REQUIRED)
# Debian's NIFTIConfig.cmake names /usr/lib/libznz.so.* paths that the package does not
# install, so the nifti2 library is located directly.
find_path(NIFTI_INCLUDE_DIR nifti2_io.h PATH_SUFFIXES nifti REQUIRED)
find_library(NIFTI2_LIBRARY nifti2 REQUIRED)
find_library(ZNZ_LIBRARY znz REQUIRED)
# Debian's TeemConfig.cmake points at the package's build folder; locate teem directly.
find_path(TEEM_INCLUDE_DIR teem/nrrd.h REQUIRED)
find_library(TEEM_LIBRARY teem REQUIRED)
find_package(PkgConfig REQUIRED)
pkg_check_modules(STB REQUIRED IMPORTED_TARGET stb)
# Debian's GDCMConfig.cmake defines imported targets (gdcmMSFF: images and codecs).
find_package(GDCM REQUIRED)
find_package(TIFF REQUIRED)
find_package(PNG REQUIRED)
find_package(OpenEXR REQUIRED CONFIG)

set(VOXRAY_CORE_SOURCES volume.cpp scene.cpp transfer_function.cpp render_params.cpp blue_noise.cpp image.cpp
                        empty_space.cpp)
list(TRANSFORM VOXRAY_CORE_SOURCES PREPEND ${VOXRAY_ROOT}/src/core/)
set(VOXRAY_IO_SOURCES compression.cpp load_volume.cpp nifti_loader.cpp nrrd_loader.cpp metaimage_loader.cpp
                      vtk_legacy_loader.cpp vtkjs_loader.cpp raw_loader.cpp dicom_loader.cpp tiff_loader.cpp png_io.cpp
                      image_io.cpp scene_file.cpp tf_formats.cpp)
list(TRANSFORM VOXRAY_IO_SOURCES PREPEND ${VOXRAY_ROOT}/src/io/)
set(VOXRAY_IO_LIBRARIES ${NIFTI2_LIBRARY} ${ZNZ_LIBRARY} ${TEEM_LIBRARY} ZLIB::ZLIB PkgConfig::STB TIFF::TIFF
                        pugixml::pugixml PNG::PNG OpenEXR::OpenEXR gdcmMSFF)
