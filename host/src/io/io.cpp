#include "irvol/io.hpp"

#include <cerrno>
#include <cstdio>
#include <cstring>
#include <fstream>
#include <random>
#include <sstream>

#include <unistd.h>

#include "irvol/error.hpp"

namespace irvol {

namespace fs = std::filesystem;

void write_file_atomic(const fs::path& path, const std::string& bytes) {
  // A unique temporary name beside the target, so the final rename stays within one file system.
  std::random_device entropy;
  const fs::path temp = path.parent_path() / ("." + path.filename().string() + ".tmp-" + std::to_string(::getpid()) +
                                              "-" + std::to_string(entropy()));
  {
    std::ofstream out(temp, std::ios::binary | std::ios::trunc);
    if (!out) throw IoError("cannot create " + temp.string() + ": " + std::strerror(errno));
    out.write(bytes.data(), static_cast<std::streamsize>(bytes.size()));
    out.flush();
    if (!out) {
      const std::string reason = std::strerror(errno);
      out.close();
      std::error_code ignored;
      fs::remove(temp, ignored);
      throw IoError("cannot write " + temp.string() + ": " + reason);
    }
  }
  std::error_code ec;
  fs::rename(temp, path, ec);
  if (ec) {
    std::error_code ignored;
    fs::remove(temp, ignored);
    throw IoError("cannot rename " + temp.string() + " to " + path.string() + ": " + ec.message());
  }
}

namespace {

/// Version 1.0 .npy header: magic, version, little-endian header length, then a Python dict literal padded
/// with spaces and a newline so that the data starts at a multiple of 64 bytes.
std::string npy_header(const std::string& descr, const std::vector<std::size_t>& shape) {
  std::ostringstream dict;
  dict << "{'descr': '" << descr << "', 'fortran_order': False, 'shape': (";
  for (std::size_t i = 0; i < shape.size(); ++i) {
    dict << shape[i];
    if (shape.size() == 1 || i + 1 < shape.size()) dict << ",";
    if (i + 1 < shape.size()) dict << " ";
  }
  dict << "), }";
  std::string text = dict.str();
  const std::size_t preamble = 10;  // magic (6) + version (2) + header length (2)
  const std::size_t total = ((preamble + text.size() + 1 + 63) / 64) * 64;
  text.append(total - preamble - text.size() - 1, ' ');
  text.push_back('\n');
  std::string header("\x93NUMPY\x01\x00", 8);
  header.push_back(static_cast<char>(text.size() & 0xff));
  header.push_back(static_cast<char>((text.size() >> 8) & 0xff));
  return header + text;
}

template <class T>
std::string npy_of(const std::string& descr, const std::vector<T>& data, const std::vector<std::size_t>& shape) {
  std::size_t elements = 1;
  for (std::size_t n : shape) elements *= n;
  if (elements != data.size()) {
    throw IoError("npy: shape holds " + std::to_string(elements) + " elements but the data has " +
                  std::to_string(data.size()));
  }
  std::string bytes = npy_header(descr, shape);
  const std::size_t offset = bytes.size();
  bytes.resize(offset + data.size() * sizeof(T));
  if (!data.empty()) std::memcpy(&bytes[offset], data.data(), data.size() * sizeof(T));  // x86/ARM: little endian
  return bytes;
}

}  // namespace

std::string npy_bytes(const std::vector<float>& data, const std::vector<std::size_t>& shape) {
  return npy_of("<f4", data, shape);
}
std::string npy_bytes(const std::vector<std::uint8_t>& data, const std::vector<std::size_t>& shape) {
  return npy_of("|u1", data, shape);
}
std::string npy_bytes(const std::vector<std::int32_t>& data, const std::vector<std::size_t>& shape) {
  return npy_of("<i4", data, shape);
}

void ensure_writable_directory(const fs::path& dir) {
  std::error_code ec;
  if (fs::exists(dir, ec) && !fs::is_directory(dir, ec)) {
    throw IoError("output directory " + dir.string() + " exists and is not a directory");
  }
  fs::create_directories(dir, ec);
  if (ec) throw IoError("cannot create output directory " + dir.string() + ": " + ec.message());
  if (::access(dir.c_str(), W_OK | X_OK) != 0) {
    throw IoError("output directory " + dir.string() + " is not writable: " + std::strerror(errno));
  }
}

}  // namespace irvol
