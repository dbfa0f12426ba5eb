#include "gl/gl_program.h"

#include <epoxy/gl.h>

#include "core/error.h"

namespace voxray {

namespace {

// The info log of a shader or program on one line, for an Error message.
template <typename GetLog>
std::string infoLog(GLuint object, GetLog get_log) {
  char log[4096] = {};
  get_log(object, GLsizei(sizeof log), nullptr, log);
  std::string text(log);
  for (char& c : text)
    if (c == '\n') c = ' ';
  return text;
}

GLuint compileShader(GLenum kind, const char* source, const std::string& name) {
  GLuint shader = glCreateShader(kind);
  glShaderSource(shader, 1, &source, nullptr);
  glCompileShader(shader);
  GLint ok = 0;
  glGetShaderiv(shader, GL_COMPILE_STATUS, &ok);
  if (!ok) {
    std::string log = infoLog(shader, glGetShaderInfoLog);
    glDeleteShader(shader);
    throw Error("OpenGL: the " + name + (kind == GL_VERTEX_SHADER ? " vertex" : " fragment") +
                " shader does not compile: " + log);
  }
  return shader;
}

}  // namespace

unsigned linkGlProgram(const char* vertex_source, const char* fragment_source, const std::string& name) {
  GLuint vs = compileShader(GL_VERTEX_SHADER, vertex_source, name);
  GLuint fs = 0;
  try {
    fs = compileShader(GL_FRAGMENT_SHADER, fragment_source, name);
  } catch (...) {
    glDeleteShader(vs);
    throw;
  }
  GLuint program = glCreateProgram();
  glAttachShader(program, vs);
  glAttachShader(program, fs);
  glLinkProgram(program);
  glDeleteShader(vs);
  glDeleteShader(fs);
  GLint ok = 0;
  glGetProgramiv(program, GL_LINK_STATUS, &ok);
  if (!ok) {
    std::string log = infoLog(program, glGetProgramInfoLog);
    glDeleteProgram(program);
    throw Error("OpenGL: the " + name + " program does not link: " + log);
  }
  return program;
}

}  // namespace voxray
