// The current OpenGL context's native handles, for CL/GL sharing. Its own file: <GL/glx.h> brings <GL/gl.h>,
// which must not meet the <GL/glcorearb.h> the rest of the renderer includes. irvol's header comes first: Xlib's
// macros (None, ...) would break its declarations.
#include "irvol/gl_sharing.hpp"

#define EGL_NO_X11 1
#include <EGL/egl.h>
#ifdef IRVOL_HAVE_GLX
#include <GL/glx.h>
#endif

namespace irvol::viewer {

GlContextHandles current_gl_context() {
  GlContextHandles handles;
  // EGL first: a HeadlessContext is EGL's; GLFW's window on X11 is GLX's, where EGL has no current context.
  if (const EGLContext egl = eglGetCurrentContext(); egl != EGL_NO_CONTEXT) {
    handles.api = GlContextHandles::Api::Egl;
    handles.context = egl;
    handles.display = eglGetCurrentDisplay();
    return handles;
  }
#ifdef IRVOL_HAVE_GLX
  if (const GLXContext glx = glXGetCurrentContext(); glx != nullptr) {
    handles.api = GlContextHandles::Api::Glx;
    handles.context = glx;
    handles.display = glXGetCurrentDisplay();
  }
#endif
  return handles;
}

}  // namespace irvol::viewer
