// An OpenGL context without a window or X server, for `irvol render` and the tests: EGL on Mesa's
// surfaceless platform, else the EGL device platform (NVIDIA), else the default display.
#pragma once
#include <memory>
#include <string>

namespace irvol::viewer {

/// Owns an EGL display and a current OpenGL core context (4.5 where available, 3.3 at least) with no
/// surface: rendering goes to framebuffer objects. Throws GraphicsError, saying what was tried, when none
/// can be made.
class HeadlessContext {
 public:
  HeadlessContext();
  ~HeadlessContext();
  HeadlessContext(const HeadlessContext&) = delete;
  HeadlessContext& operator=(const HeadlessContext&) = delete;
  /// Which EGL platform gave the context, e.g. "EGL surfaceless (Mesa)".
  const std::string& platform() const;

 private:
  struct State;
  std::unique_ptr<State> state_;
};

}  // namespace irvol::viewer
