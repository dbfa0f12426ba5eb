# The packages the core and io libraries need, shared by the main build and fuzz/.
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
