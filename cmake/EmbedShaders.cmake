# Turns each GLSL file into a C++ string constant, so the executable needs no shader
# files at run time. Usage: cmake -DOUTPUT=... -DSOURCES="a.glsl;b.frag" -P EmbedShaders.cmake
string(REPLACE "," ";" SOURCES "${SOURCES}")
set(text "// Generated from src/gl/shaders by cmake/EmbedShaders.cmake. Do not edit.\n#pragma once\n")
string(APPEND text "namespace voxray::shaders {\n")
foreach(source ${SOURCES})
  file(READ "${source}" body)
  get_filename_component(name "${source}" NAME)
  string(MAKE_C_IDENTIFIER "${name}" identifier)
  string(APPEND text "inline constexpr const char* ${identifier} = R\"glsl(${body})glsl\";\n")
endforeach()
string(APPEND text "}  // namespace voxray::shaders\n")
file(WRITE "${OUTPUT}.tmp" "${text}")
file(COPY_FILE "${OUTPUT}.tmp" "${OUTPUT}" ONLY_IF_DIFFERENT)
