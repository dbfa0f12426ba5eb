#include "gl/egl_context.h"

#include <string>

#include <epoxy/egl.h>
#include <epoxy/gl.h>

#include "core/error.h"

namespace voxray {

namespace {
std::string eglErrorText() {
  char buf[32];
  std::snprintf(buf, sizeof buf, "0x%04x", unsigned(eglGetError()));
  return buf;
}
}  // namespace

std::unique_ptr<EglContext> EglContext::createHeadless() {
  EGLDisplay display = EGL_NO_DISPLAY;
  if (epoxy_has_egl_extension(EGL_NO_DISPLAY, "EGL_MESA_platform_surfaceless"))
    display = eglGetPlatformDisplayEXT(EGL_PLATFORM_SURFACELESS_MESA, EGL_DEFAULT_DISPLAY, nullptr);
  if (display == EGL_NO_DISPLAY && epoxy_has_egl_extension(EGL_NO_DISPLAY, "EGL_EXT_platform_device")) {
    // NVIDIA's driver offers devices rather than the surfaceless platform.
    EGLDeviceEXT devices[8];
    EGLint count = 0;
    if (eglQueryDevicesEXT(8, devices, &count) && count > 0)
      display = eglGetPlatformDisplayEXT(EGL_PLATFORM_DEVICE_EXT, devices[0], nullptr);
  }
  if (display == EGL_NO_DISPLAY) display = eglGetDisplay(EGL_DEFAULT_DISPLAY);
  if (display == EGL_NO_DISPLAY) throw Error("OpenGL: no EGL display (install libegl-mesa0 for software rendering)");
  EGLint major = 0, minor = 0;
  if (!eglInitialize(display, &major, &minor)) throw Error("OpenGL: eglInitialize failed (" + eglErrorText() + ")");
  if (!eglBindAPI(EGL_OPENGL_API)) throw Error("OpenGL: the EGL display offers no desktop OpenGL");
  const EGLint attributes[] = {EGL_CONTEXT_MAJOR_VERSION, 4, EGL_CONTEXT_MINOR_VERSION, 5,
                               EGL_CONTEXT_OPENGL_PROFILE_MASK, EGL_CONTEXT_OPENGL_CORE_PROFILE_BIT, EGL_NONE};
  EGLContext context = eglCreateContext(display, EGL_NO_CONFIG_KHR, EGL_NO_CONTEXT, attributes);
  if (context == EGL_NO_CONTEXT) {
    eglTerminate(display);
    throw Error("OpenGL: no OpenGL 4.5 core context through EGL (" + eglErrorText() + ")");
  }
  if (!eglMakeCurrent(display, EGL_NO_SURFACE, EGL_NO_SURFACE, context)) {
    eglDestroyContext(display, context);
    eglTerminate(display);
    throw Error("OpenGL: cannot make the EGL context current without a surface (" + eglErrorText() + ")");
  }
  std::unique_ptr<EglContext> out(new EglContext());
  out->display_ = display;
  out->context_ = context;
  return out;
}

EglContext::~EglContext() {
  auto display = static_cast<EGLDisplay>(display_);
  eglMakeCurrent(display, EGL_NO_SURFACE, EGL_NO_SURFACE, EGL_NO_CONTEXT);
  eglDestroyContext(display, static_cast<EGLContext>(context_));
  eglTerminate(display);
}

}  // namespace voxray
