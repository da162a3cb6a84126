// OpenGL access for the renderer: core-profile prototypes resolved through glvnd's libOpenGL, which
// dispatches to whichever context is current (EGL for `irvol render`, GLX under GLFW for `irvol view`), plus
// small RAII owners for GL objects and a shader-program builder.
#pragma once
#define GL_GLEXT_PROTOTYPES 1
#include <GL/glcorearb.h>

#include <string>
#include <utility>

#include "irvol/error.hpp"

namespace irvol::viewer {

/// An OpenGL failure (no context, a shader that does not compile, an incomplete framebuffer).
class GraphicsError : public Error {
 public:
  using Error::Error;
};

/// Text of an embedded shader file (viewer/shaders/NAME), or of `shader_dir`/NAME when `shader_dir` is set.
std::string shader_source(const std::string& name, const std::string& shader_dir = {});

/// Throws GraphicsError naming `what` when glGetError() reports an error.
void check_gl(const char* what);

/// "4.5 (Core Profile) Mesa 22.3.6" etc.: GL_VERSION and GL_RENDERER of the current context.
std::string gl_description();

/// Owns one GL object name; `Deleter` frees it.
template <void (*Deleter)(GLuint)>
class GlName {
 public:
  GlName() = default;
  explicit GlName(GLuint name) : name_(name) {}
  ~GlName() { reset(); }
  GlName(GlName&& other) noexcept : name_(std::exchange(other.name_, 0)) {}
  GlName& operator=(GlName&& other) noexcept {
    if (this != &other) {
      reset();
      name_ = std::exchange(other.name_, 0);
    }
    return *this;
  }
  GlName(const GlName&) = delete;
  GlName& operator=(const GlName&) = delete;
  GLuint get() const { return name_; }
  void reset() {
    if (name_ != 0) Deleter(name_);
    name_ = 0;
  }

 private:
  GLuint name_ = 0;
};

void delete_texture(GLuint name);
void delete_buffer(GLuint name);
void delete_vertex_array(GLuint name);
void delete_framebuffer(GLuint name);
void delete_renderbuffer(GLuint name);
void delete_program(GLuint name);

using Texture = GlName<delete_texture>;
using BufferObject = GlName<delete_buffer>;
using VertexArray = GlName<delete_vertex_array>;
using Framebuffer = GlName<delete_framebuffer>;
using Renderbuffer = GlName<delete_renderbuffer>;

Texture make_texture();
BufferObject make_buffer();
VertexArray make_vertex_array();
Framebuffer make_framebuffer();
Renderbuffer make_renderbuffer();

/// A linked program from embedded vertex and fragment shader files; throws GraphicsError with the info log.
class Program {
 public:
  Program() = default;
  /// Compiles and links the two shader files (shader_source(), from `shader_dir` when it is set).
  Program(const std::string& vertex_file, const std::string& fragment_file, const std::string& shader_dir = {});
  GLuint get() const { return program_.get(); }
  void use() const;
  /// Location of a uniform; -1 (ignored by glUniform*) when the compiler removed it.
  GLint uniform(const char* name) const;

 private:
  GlName<delete_program> program_;
};

}  // namespace irvol::viewer
