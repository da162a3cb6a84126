// Errors thrown by the irvol library. The library never exits; the command line catches these,
// prints what() on one line and exits non-zero.
#pragma once
#include <stdexcept>
#include <string>

namespace irvol {

/// Base of every error irvol throws; what() is a complete, user-facing sentence with context.
class Error : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

/// A scene file (or built-in scene name) that cannot be read; what() names the file and JSON path.
class SceneError : public Error {
 public:
  using Error::Error;
};

/// A request that cannot be satisfied as given (bad option value, grid too large for the device).
class UsageError : public Error {
 public:
  using Error::Error;
};

/// An OpenCL failure; what() names the call and the error code's name (and the build log for builds).
class DeviceError : public Error {
 public:
  using Error::Error;
};

/// A file that cannot be written.
class IoError : public Error {
 public:
  using Error::Error;
};

}  // namespace irvol
