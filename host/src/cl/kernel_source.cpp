#include <fstream>
#include <set>
#include <sstream>
#include <string>

#include "cl/device_impl.hpp"

namespace irvol {
namespace embedded {
struct KernelFile {
  const char* name;
  const char* text;
  std::size_t size;
};
extern const KernelFile kernel_files[];
}  // namespace embedded

namespace {

/// Raw text of one kernel file, from `kernel_dir` when it is set (for iterating on kernels without a rebuild).
std::string raw_kernel_file(const std::string& name, const std::string& kernel_dir) {
  if (!kernel_dir.empty()) {
    const std::string path = kernel_dir + "/" + name;
    std::ifstream in(path, std::ios::binary);
    if (!in) throw DeviceError("the kernel folder is set to " + kernel_dir + " but " + path + " cannot be read");
    std::ostringstream text;
    text << in.rdbuf();
    return text.str();
  }
  for (const embedded::KernelFile* f = embedded::kernel_files; f->name != nullptr; ++f) {
    if (name == f->name) return std::string(f->text, f->size);
  }
  throw DeviceError("no embedded kernel source named " + name);
}

/// Expands `#include "x.clh"` from the same source as the including file, so embedded and on-disk
/// kernels behave alike and no -I path is needed at build time.
std::string expand_includes(const std::string& name, const std::string& kernel_dir, std::set<std::string>& seen) {
  if (!seen.insert(name).second) return {};  // include each header once
  std::istringstream in(raw_kernel_file(name, kernel_dir));
  std::ostringstream out;
  std::string line;
  int line_number = 0;
  while (std::getline(in, line)) {
    ++line_number;
    const auto first = line.find_first_not_of(" \t");
    if (first != std::string::npos && line.compare(first, 8, "#include") == 0) {
      const auto open = line.find('"', first);
      const auto close = open == std::string::npos ? open : line.find('"', open + 1);
      if (open != std::string::npos && close != std::string::npos) {
        out << expand_includes(line.substr(open + 1, close - open - 1), kernel_dir, seen);
        out << "#line " << (line_number + 1) << "\n";
        continue;
      }
    }
    out << line << '\n';
  }
  return out.str();
}

}  // namespace

std::string kernel_source(const std::string& name, const std::string& kernel_dir) {
  std::set<std::string> seen;
  return expand_includes(name, kernel_dir, seen);
}

}  // namespace irvol
