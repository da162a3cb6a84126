#include "headless_context.hpp"

#include <EGL/egl.h>
#include <EGL/eglext.h>

#include <cstring>
#include <vector>

#include "gl.hpp"

namespace irvol::viewer {

namespace {

bool has_extension(const char* list, const char* name) {
  if (list == nullptr) return false;
  const std::size_t length = std::strlen(name);
  for (const char* p = std::strstr(list, name); p != nullptr; p = std::strstr(p + 1, name)) {
    if ((p == list || p[-1] == ' ') && (p[length] == ' ' || p[length] == '\0')) return true;
  }
  return false;
}

std::string egl_error_text() {
  const EGLint code = eglGetError();
  switch (code) {
    case EGL_NOT_INITIALIZED:
      return "EGL_NOT_INITIALIZED";
    case EGL_BAD_ALLOC:
      return "EGL_BAD_ALLOC";
    case EGL_BAD_CONFIG:
      return "EGL_BAD_CONFIG";
    case EGL_BAD_MATCH:
      return "EGL_BAD_MATCH";
    case EGL_BAD_DISPLAY:
      return "EGL_BAD_DISPLAY";
    case EGL_BAD_ATTRIBUTE:
      return "EGL_BAD_ATTRIBUTE";
    default:
      return "EGL error 0x" + [code] {
        char buffer[16];
        std::snprintf(buffer, sizeof(buffer), "%x", static_cast<unsigned>(code));
        return std::string(buffer);
      }();
  }
}

}  // namespace

struct HeadlessContext::State {
  EGLDisplay display = EGL_NO_DISPLAY;
  EGLContext context = EGL_NO_CONTEXT;
  std::string platform;
};

HeadlessContext::HeadlessContext() : state_(std::make_unique<State>()) {
  State& s = *state_;
  const char* client_extensions = eglQueryString(EGL_NO_DISPLAY, EGL_EXTENSIONS);
  auto get_platform_display =
      reinterpret_cast<PFNEGLGETPLATFORMDISPLAYEXTPROC>(eglGetProcAddress("eglGetPlatformDisplayEXT"));
  std::string tried;

  // Each candidate display is initialised in turn; the first that initialises and gives a context wins.
  std::vector<std::pair<EGLDisplay, std::string>> candidates;
  if (get_platform_display != nullptr && has_extension(client_extensions, "EGL_MESA_platform_surfaceless")) {
    candidates.emplace_back(get_platform_display(EGL_PLATFORM_SURFACELESS_MESA, EGL_DEFAULT_DISPLAY, nullptr),
                            "EGL surfaceless (Mesa)");
  }
  if (get_platform_display != nullptr && has_extension(client_extensions, "EGL_EXT_platform_device")) {
    auto query_devices = reinterpret_cast<PFNEGLQUERYDEVICESEXTPROC>(eglGetProcAddress("eglQueryDevicesEXT"));
    EGLDeviceEXT devices[8];
    EGLint count = 0;
    if (query_devices != nullptr && query_devices(8, devices, &count) == EGL_TRUE) {
      for (EGLint d = 0; d < count; ++d) {
        candidates.emplace_back(get_platform_display(EGL_PLATFORM_DEVICE_EXT, devices[d], nullptr),
                                "EGL device " + std::to_string(d));
      }
    }
  }
  candidates.emplace_back(eglGetDisplay(EGL_DEFAULT_DISPLAY), "EGL default display");

  for (const auto& [display, name] : candidates) {
    if (display == EGL_NO_DISPLAY) {
      tried += name + ": no display; ";
      continue;
    }
    EGLint major = 0, minor = 0;
    if (eglInitialize(display, &major, &minor) != EGL_TRUE) {
      tried += name + ": eglInitialize " + egl_error_text() + "; ";
      continue;
    }
    if (!has_extension(eglQueryString(display, EGL_EXTENSIONS), "EGL_KHR_surfaceless_context") ||
        eglBindAPI(EGL_OPENGL_API) != EGL_TRUE) {
      tried += name + ": no surfaceless desktop OpenGL; ";
      eglTerminate(display);
      continue;
    }
    // No surface is ever made, but EGL_SURFACE_TYPE defaults to windows, which surfaceless displays lack.
    const EGLint config_attributes[] = {EGL_SURFACE_TYPE, EGL_PBUFFER_BIT, EGL_RENDERABLE_TYPE, EGL_OPENGL_BIT,
                                        EGL_NONE};
    EGLConfig config = nullptr;
    EGLint configs = 0;
    if (eglChooseConfig(display, config_attributes, &config, 1, &configs) != EGL_TRUE || configs < 1) {
      if (has_extension(eglQueryString(display, EGL_EXTENSIONS), "EGL_KHR_no_config_context")) {
        config = EGL_NO_CONFIG_KHR;
      } else {
        tried += name + ": no OpenGL config; ";
        eglTerminate(display);
        continue;
      }
    }
    EGLContext context = EGL_NO_CONTEXT;
    for (const auto& [want_major, want_minor] : {std::pair{4, 5}, std::pair{3, 3}}) {
      const EGLint context_attributes[] = {EGL_CONTEXT_MAJOR_VERSION,
                                           want_major,
                                           EGL_CONTEXT_MINOR_VERSION,
                                           want_minor,
                                           EGL_CONTEXT_OPENGL_PROFILE_MASK,
                                           EGL_CONTEXT_OPENGL_CORE_PROFILE_BIT,
                                           EGL_NONE};
      context = eglCreateContext(display, config, EGL_NO_CONTEXT, context_attributes);
      if (context != EGL_NO_CONTEXT) break;
    }
    if (context == EGL_NO_CONTEXT) {
      tried += name + ": no OpenGL 3.3 core context (" + egl_error_text() + "); ";
      eglTerminate(display);
      continue;
    }
    if (eglMakeCurrent(display, EGL_NO_SURFACE, EGL_NO_SURFACE, context) != EGL_TRUE) {
      tried += name + ": eglMakeCurrent " + egl_error_text() + "; ";
      eglDestroyContext(display, context);
      eglTerminate(display);
      continue;
    }
    s.display = display;
    s.context = context;
    s.platform = name;
    return;
  }
  throw GraphicsError("no headless OpenGL context: " + (tried.empty() ? std::string("no EGL display") : tried) +
                      "(scripts/setup.sh installs Mesa's EGL and llvmpipe)");
}

HeadlessContext::~HeadlessContext() {
  if (state_ && state_->display != EGL_NO_DISPLAY) {
    eglMakeCurrent(state_->display, EGL_NO_SURFACE, EGL_NO_SURFACE, EGL_NO_CONTEXT);
    eglDestroyContext(state_->display, state_->context);
    eglTerminate(state_->display);
  }
}

const std::string& HeadlessContext::platform() const { return state_->platform; }

}  // namespace irvol::viewer
