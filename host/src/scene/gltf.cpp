// glTF 2.0 loading. tinygltf parses the JSON and fetches buffers; irvol trusts none of the numbers it
// hands back: every index and byte range is checked here, in 64-bit arithmetic, before anything is read.
#include <tiny_gltf.h>

#include <algorithm>
#include <cctype>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <limits>
#include <map>
#include <new>
#include <optional>
#include <set>
#include <sstream>
#include <string>
#include <system_error>
#include <utility>
#include <vector>

#include <glm/gtc/quaternion.hpp>
#include <glm/gtc/type_ptr.hpp>
#include <glm/mat4x4.hpp>
#include <glm/vec3.hpp>
#include <glm/vec4.hpp>

#include "irvol/error.hpp"
#include "irvol/scene.hpp"

namespace irvol {
namespace {

namespace fs = std::filesystem;

// tinygltf takes file sizes as unsigned int and hands image sizes on as int.
constexpr std::uint64_t kMaxFileBytes = std::numeric_limits<std::int32_t>::max();
// tinygltf converts "extras" and "extensions" to tinygltf::Value recursively; deeper JSON could overflow
// the stack. Real assets nest a dozen levels at most.
constexpr int kMaxJsonDepth = 128;
constexpr int kMaxNodeDepth = 1024;
// Instancing can multiply geometry far beyond the file size; these bound memory (and keep uint32 indices).
constexpr std::uint64_t kMaxSceneVertices = std::uint64_t{1} << 26;
constexpr std::uint64_t kMaxSceneTriangles = std::uint64_t{1} << 26;
// An accessor without bufferView is all zeros: degenerate geometry that only a tiny file could inflate.
constexpr std::uint64_t kMaxZeroFilledCount = std::uint64_t{1} << 20;
// Any transform entry beyond this is an exporter bug or an attack; float positions lose all precision there.
constexpr double kMaxTransformEntry = 1e12;
// World coordinates beyond this are refused: fitting a grid (extent, centre, corners with padding) and mapping
// vertices into it must stay finite in single precision, and float's range ends at 3.4e38.
constexpr double kMaxWorldCoordinate = 1e30;
constexpr double kUnitQuaternionTolerance = 1e-3;
// The glTF spec's bounds for bufferView.byteStride.
constexpr std::uint64_t kMaxByteStride = 252;

constexpr std::uint32_t kGlbMagic = 0x46546C67;      // "glTF"
constexpr std::uint32_t kGlbChunkJson = 0x4E4F534A;  // "JSON"

// Required extensions that change where or how geometry is stored; ignoring them would read wrong data.
const char* const kUnsupportedGeometryExtensions[] = {
    "KHR_draco_mesh_compression", "EXT_meshopt_compression", "KHR_meshopt_compression",
    "KHR_mesh_quantization",      "EXT_mesh_gpu_instancing",
};

std::string index_path(const std::string& array, std::uint64_t index) {
  return array + "[" + std::to_string(index) + "]";
}

std::string to_lower(std::string text) {
  std::transform(text.begin(), text.end(), text.begin(),
                 [](unsigned char c) { return static_cast<char>(std::tolower(c)); });
  return text;
}

/// tinygltf messages are newline-separated and may quote whole data URIs: one line, bounded length.
std::string one_line(const std::string& text, std::size_t max_chars = 600) {
  std::string line;
  for (char c : text) {
    if (c == '\n' || c == '\r') {
      if (!line.empty() && line.back() != ' ') line += "; ";
    } else {
      line += c;
    }
  }
  while (!line.empty() && (line.back() == ' ' || line.back() == ';')) line.pop_back();
  if (line.size() > max_chars) line = line.substr(0, max_chars) + "...";
  return line;
}

std::uint32_t read_u32_le(const unsigned char* bytes) {
  return std::uint32_t{bytes[0]} | std::uint32_t{bytes[1]} << 8 | std::uint32_t{bytes[2]} << 16 |
         std::uint32_t{bytes[3]} << 24;
}

/// The directory tinygltf may read external files from, and what its last lookup there found (tinygltf's
/// own messages do not say which buffer failed or why).
struct FileSandbox {
  enum class Outcome { none, found, missing, escapes, too_large, unreadable };

  fs::path root;            ///< weakly canonical directory of the scene file
  std::string root_prefix;  ///< root as tinygltf joins it to URIs: with one trailing '/'
  std::string last_uri;     ///< URI (URL-decoded, relative to root) of the last lookup
  Outcome last_outcome = Outcome::none;

  /// Resolves a path tinygltf built from root_prefix and a URI; nullopt (with last_outcome saying why)
  /// unless it names a regular file inside root. Paths not under root_prefix are tinygltf's extra search
  /// of the current directory, which irvol does not allow: they are silently absent.
  std::optional<fs::path> resolve(const std::string& candidate) {
    if (candidate.compare(0, root_prefix.size(), root_prefix) != 0) return std::nullopt;
    last_uri = candidate.substr(root_prefix.size());
    std::error_code ec;
    const fs::path resolved = fs::weakly_canonical(fs::path(candidate), ec);
    if (ec) {
      last_outcome = Outcome::missing;
      return std::nullopt;
    }
    // weakly_canonical has resolved "..", "." and symbolic links, so a component-wise prefix test is exact.
    const auto mismatch = std::mismatch(root.begin(), root.end(), resolved.begin(), resolved.end());
    if (mismatch.first != root.end()) {
      last_outcome = Outcome::escapes;
      return std::nullopt;
    }
    if (!fs::is_regular_file(resolved, ec) || ec) {
      last_outcome = Outcome::missing;
      return std::nullopt;
    }
    last_outcome = Outcome::found;
    return resolved;
  }
};

bool sandbox_file_exists(const std::string& path, void* user) {
  return static_cast<FileSandbox*>(user)->resolve(path).has_value();
}

std::string sandbox_expand_path(const std::string& path, void*) {
  // tinygltf's default expands "~" and environment variables with wordexp(); a URI is taken literally.
  return path;
}

bool sandbox_read_file(std::vector<unsigned char>* out, std::string* err, const std::string& path, void* user) {
  FileSandbox& sandbox = *static_cast<FileSandbox*>(user);
  const std::optional<fs::path> resolved = sandbox.resolve(path);
  if (!resolved) {
    if (err) *err += "refused or missing: " + path;
    return false;
  }
  std::error_code ec;
  const std::uintmax_t size = fs::file_size(*resolved, ec);
  if (ec || size > kMaxFileBytes) {
    sandbox.last_outcome = ec ? FileSandbox::Outcome::unreadable : FileSandbox::Outcome::too_large;
    if (err) *err += ec ? "cannot read file size" : "file too large";
    return false;
  }
  std::ifstream stream(*resolved, std::ios::binary);
  out->resize(static_cast<std::size_t>(size));
  if (!stream || (size > 0 && !stream.read(reinterpret_cast<char*>(out->data()), static_cast<std::streamsize>(size)))) {
    sandbox.last_outcome = FileSandbox::Outcome::unreadable;
    if (err) *err += "read failed";
    return false;
  }
  return true;
}

bool sandbox_refuse_write(std::string* err, const std::string&, const std::vector<unsigned char>&, void*) {
  if (err) *err += "irvol never writes glTF files";
  return false;
}

/// Accepts every image without decoding it: irvol uses no textures, and image decoders are attack surface.
bool ignore_image(tinygltf::Image*, const int, std::string*, std::string*, int, int, const unsigned char*, int, void*) {
  return true;
}

/// Reads a whole file, refusing directories and files too large for tinygltf's 32-bit sizes.
std::vector<unsigned char> read_scene_file(const fs::path& path, const std::string& label) {
  std::error_code ec;
  const fs::file_status status = fs::status(path, ec);
  if (ec || !fs::exists(status)) throw SceneError(label + ": cannot open glTF file: no such file");
  if (!fs::is_regular_file(status)) throw SceneError(label + ": cannot open glTF file: not a regular file");
  const std::uintmax_t size = fs::file_size(path, ec);
  if (ec) throw SceneError(label + ": cannot read glTF file size: " + ec.message());
  if (size > kMaxFileBytes) {
    throw SceneError(label + ": file of " + std::to_string(size) + " bytes exceeds the " +
                     std::to_string(kMaxFileBytes) + "-byte limit");
  }
  std::vector<unsigned char> bytes(static_cast<std::size_t>(size));
  std::ifstream stream(path, std::ios::binary);
  if (!stream ||
      (size > 0 && !stream.read(reinterpret_cast<char*>(bytes.data()), static_cast<std::streamsize>(size)))) {
    throw SceneError(label + ": cannot read glTF file");
  }
  return bytes;
}

/// Checks a GLB container's header and the bounds of its first two chunks, and returns the JSON chunk's
/// byte range. tinygltf 2.7 checks the BIN chunk's length without its 8-byte header, so a truncated file
/// could make it read past the end; irvol refuses such files first.
std::pair<std::uint64_t, std::uint64_t> check_glb_container(const std::vector<unsigned char>& bytes,
                                                            const std::string& label) {
  const std::uint64_t size = bytes.size();
  auto fail = [&](const std::string& what) { throw SceneError(label + ": GLB container: " + what); };
  if (size < 12) fail("truncated: " + std::to_string(size) + " bytes, shorter than the 12-byte header");
  if (read_u32_le(&bytes[0]) != kGlbMagic) fail("magic is not 'glTF'");
  const std::uint32_t version = read_u32_le(&bytes[4]);
  if (version != 2) fail("version " + std::to_string(version) + " is not supported (expected 2)");
  const std::uint64_t length = read_u32_le(&bytes[8]);
  if (length > size) {
    fail("truncated: header declares " + std::to_string(length) + " bytes but the file has " + std::to_string(size));
  }
  if (length < 20) fail("length " + std::to_string(length) + " leaves no room for the JSON chunk header");
  const std::uint64_t json_length = read_u32_le(&bytes[12]);
  if (read_u32_le(&bytes[16]) != kGlbChunkJson) fail("first chunk is not JSON");
  if (json_length == 0) fail("JSON chunk is empty");
  if (20 + json_length > length) {
    fail("JSON chunk of " + std::to_string(json_length) + " bytes exceeds the declared length " +
         std::to_string(length));
  }
  const std::uint64_t next_chunk = 20 + json_length;
  if (next_chunk < length) {
    if (next_chunk + 8 > length) fail("chunk header at byte " + std::to_string(next_chunk) + " is cut off");
    const std::uint64_t chunk_length = read_u32_le(&bytes[static_cast<std::size_t>(next_chunk)]);
    if (next_chunk + 8 + chunk_length > length) {
      fail("chunk at byte " + std::to_string(next_chunk) + " of " + std::to_string(chunk_length) +
           " bytes exceeds the declared length " + std::to_string(length));
    }
  }
  return {20, json_length};
}

/// Refuses JSON nested deeper than kMaxJsonDepth (brackets inside strings do not count).
void check_json_depth(const unsigned char* text, std::uint64_t size, const std::string& label) {
  int depth = 0;
  bool in_string = false;
  bool escaped = false;
  for (std::uint64_t i = 0; i < size; ++i) {
    const unsigned char c = text[i];
    if (in_string) {
      if (escaped) {
        escaped = false;
      } else if (c == '\\') {
        escaped = true;
      } else if (c == '"') {
        in_string = false;
      }
    } else if (c == '"') {
      in_string = true;
    } else if (c == '{' || c == '[') {
      if (++depth > kMaxJsonDepth) {
        throw SceneError(label + ": JSON nests deeper than " + std::to_string(kMaxJsonDepth) + " levels");
      }
    } else if (c == '}' || c == ']') {
      --depth;
    }
  }
}

/// tinygltf 2.7 reports a required file (a buffer) it could not load with one of these in err; an image it
/// could not load only produces a warning.
bool is_buffer_file_failure(const std::string& err) {
  return err.find("File not found") != std::string::npos || err.find("File read error") != std::string::npos ||
         err.find("File size mismatch") != std::string::npos || err.find("File is empty") != std::string::npos;
}

void append_lines(std::vector<std::string>& out, const std::string& prefix, const std::string& text) {
  std::istringstream lines(text);
  std::string line;
  while (std::getline(lines, line)) {
    if (!line.empty() && line.back() == '\r') line.pop_back();
    if (!line.empty()) out.push_back(prefix + one_line(line));
  }
}

/// Runs tinygltf on the file's bytes with the sandboxed file system and the no-op image loader.
tinygltf::Model parse_model(const fs::path& path, const std::string& label, Scene& scene) {
  const std::vector<unsigned char> bytes = read_scene_file(path, label);
  const bool is_glb =
      to_lower(path.extension().string()) == ".glb" || (bytes.size() >= 4 && read_u32_le(bytes.data()) == kGlbMagic);
  if (is_glb) {
    const auto [json_offset, json_length] = check_glb_container(bytes, label);
    check_json_depth(bytes.data() + json_offset, json_length, label);
  } else {
    check_json_depth(bytes.data(), bytes.size(), label);
  }

  FileSandbox sandbox;
  std::error_code ec;
  fs::path directory = fs::absolute(path, ec).parent_path();
  if (ec) throw SceneError(label + ": cannot resolve the file's directory: " + ec.message());
  sandbox.root = fs::weakly_canonical(directory, ec);
  if (ec) throw SceneError(label + ": cannot resolve the file's directory: " + ec.message());
  const std::string base_dir = sandbox.root.string();
  sandbox.root_prefix = base_dir;
  if (sandbox.root_prefix.empty() || sandbox.root_prefix.back() != '/') sandbox.root_prefix += '/';

  tinygltf::TinyGLTF loader;
  loader.SetImageLoader(ignore_image, nullptr);
  loader.SetFsCallbacks(tinygltf::FsCallbacks{sandbox_file_exists, sandbox_expand_path, sandbox_read_file,
                                              sandbox_refuse_write, &sandbox});
  tinygltf::Model model;
  std::string err;
  std::string warn;
  bool parsed = false;
  try {
    const auto size = static_cast<unsigned int>(bytes.size());
    parsed = is_glb ? loader.LoadBinaryFromMemory(&model, &err, &warn, bytes.data(), size, base_dir)
                    : loader.LoadASCIIFromString(&model, &err, &warn, reinterpret_cast<const char*>(bytes.data()), size,
                                                 base_dir);
  } catch (const std::bad_alloc&) {
    throw SceneError(label + ": out of memory while parsing");
  } catch (const std::exception& e) {
    // tinygltf 2.7 itself throws on some malformed input (e.g. vector::at on an empty GLB buffer).
    throw SceneError(label + ": glTF parse error (tinygltf): " + one_line(e.what()));
  }

  if (!parsed) {
    if (is_buffer_file_failure(err)) {
      // tinygltf stores each buffer as soon as it is parsed and stops at the first that fails.
      const std::string where = index_path("buffers", model.buffers.size());
      const std::string uri = "URI '" + one_line(sandbox.last_uri, 200) + "'";
      if (sandbox.last_uri.empty()) {
        throw SceneError(label + ": " + where +
                         ": has no uri (only a GLB's own BIN chunk may be referenced without one)");
      }
      if (sandbox.last_uri.compare(0, 5, "data:") == 0) {
        throw SceneError(label + ": " + where + ": " + uri.substr(0, 60) +
                         "... is a data URI tinygltf cannot decode (it supports base64 data URIs only)");
      }
      if (sandbox.last_uri.find("://") != std::string::npos) {
        throw SceneError(label + ": " + where + ": " + uri +
                         " is not a relative file path; irvol reads only files in " + sandbox.root.string());
      }
      switch (sandbox.last_outcome) {
        case FileSandbox::Outcome::escapes:
          throw SceneError(label + ": " + where + ": " + uri + " refused: it resolves outside the scene directory " +
                           sandbox.root.string());
        case FileSandbox::Outcome::missing:
          throw SceneError(label + ": " + where + ": " + uri + ": buffer file not found in " + sandbox.root.string());
        case FileSandbox::Outcome::too_large:
          throw SceneError(label + ": " + where + ": " + uri + ": buffer file exceeds the " +
                           std::to_string(kMaxFileBytes) + "-byte limit");
        default:
          throw SceneError(label + ": " + where + ": " + uri + ": " + one_line(err));
      }
    }
    throw SceneError(label + ": glTF parse error (tinygltf): " + (err.empty() ? "unknown error" : one_line(err)));
  }
  append_lines(scene.warnings, "tinygltf: ", warn);
  append_lines(scene.warnings, "tinygltf: ", err);
  return model;
}

/// A checked view of an accessor's elements; data is null for an accessor without bufferView (all zeros).
struct ElementRange {
  const unsigned char* data = nullptr;
  std::uint64_t count = 0;
  std::uint64_t stride = 0;

  /// Copies element i's first `size` bytes (zeros for a zero-filled accessor); i < count.
  void copy(std::uint64_t i, void* out, std::size_t size) const {
    if (data) {
      std::memcpy(out, data + i * stride, size);
    } else {
      std::memset(out, 0, size);
    }
  }
};

const char* mode_name(int mode) {
  switch (mode) {
    case TINYGLTF_MODE_POINTS:
      return "POINTS";
    case TINYGLTF_MODE_LINE:
      return "LINES";
    case TINYGLTF_MODE_LINE_LOOP:
      return "LINE_LOOP";
    case TINYGLTF_MODE_LINE_STRIP:
      return "LINE_STRIP";
    case TINYGLTF_MODE_TRIANGLE_STRIP:
      return "TRIANGLE_STRIP";
    case TINYGLTF_MODE_TRIANGLE_FAN:
      return "TRIANGLE_FAN";
    default:
      return "unknown";
  }
}

bool is_finite_and_sane(double value) { return std::isfinite(value) && std::fabs(value) <= kMaxTransformEntry; }

/// Flattens the default scene of a parsed model into a Scene, checking everything it reads.
class SceneBuilder {
 public:
  SceneBuilder(std::string label, const tinygltf::Model& model, Scene& scene)
      : label_(std::move(label)),
        model_(model),
        scene_(scene),
        node_state_(model.nodes.size(), NodeState::unvisited),
        material_slots_(model.materials.size()) {}

  /// Visits the default scene's node trees (or every root node when the file has no scenes).
  void build() {
    check_asset_version();
    check_required_extensions();
    const bool has_scenes = !model_.scenes.empty() || model_.defaultScene != -1;
    if (has_scenes) {
      const int scene_index = model_.defaultScene == -1 ? 0 : model_.defaultScene;
      if (scene_index < 0 || static_cast<std::size_t>(scene_index) >= model_.scenes.size()) {
        fail("scene", "default scene " + std::to_string(scene_index) + " does not exist (" +
                          std::to_string(model_.scenes.size()) + " scenes)");
      }
      const std::vector<int>& roots = model_.scenes[static_cast<std::size_t>(scene_index)].nodes;
      for (std::size_t k = 0; k < roots.size(); ++k) {
        const std::string where =
            index_path(index_path("scenes", static_cast<std::uint64_t>(scene_index)) + ".nodes", k);
        visit_node(checked_node_index(roots[k], where), glm::dmat4(1.0), 0);
      }
    } else {
      // Without scenes, glTF leaves the choice to the loader: every node that is nobody's child.
      std::vector<bool> is_child(model_.nodes.size(), false);
      for (const tinygltf::Node& node : model_.nodes) {
        for (int child : node.children) {
          if (child >= 0 && static_cast<std::size_t>(child) < is_child.size()) {
            is_child[static_cast<std::size_t>(child)] = true;
          }
        }
      }
      for (std::size_t i = 0; i < model_.nodes.size(); ++i) {
        if (!is_child[i]) visit_node(i, glm::dmat4(1.0), 0);
      }
      // Every acyclic node descends from a root, so whatever was not reached hangs in a cycle.
      for (std::size_t i = 0; i < model_.nodes.size(); ++i) {
        if (node_state_[i] == NodeState::unvisited) {
          fail(index_path("nodes", i), "is part of a node cycle (it is not reachable from any root node)");
        }
      }
    }
    if (scene_.materials.empty()) default_material_slot();
  }

 private:
  enum class NodeState { unvisited, on_path, done };

  [[noreturn]] void fail(const std::string& where, const std::string& what) const {
    throw SceneError(label_ + ": " + where + ": " + what);
  }

  /// glTF 1.x (or a future 3.x) has a different structure; the same numbers would mean something else.
  void check_asset_version() const {
    const std::string& version = model_.asset.version;
    if (version.compare(0, 2, "2.") != 0 || version.size() < 3 ||
        !std::all_of(version.begin() + 2, version.end(),
                     [](char c) { return std::isdigit(static_cast<unsigned char>(c)); })) {
      fail("asset.version", "\"" + one_line(version, 40) + "\" is not a glTF 2.x version");
    }
  }

  void check_required_extensions() const {
    for (std::size_t i = 0; i < model_.extensionsRequired.size(); ++i) {
      const std::string& name = model_.extensionsRequired[i];
      for (const char* unsupported : kUnsupportedGeometryExtensions) {
        if (name == unsupported) {
          fail(index_path("extensionsRequired", i),
               "extension " + name + " changes how geometry is stored and is not supported");
        }
      }
    }
  }

  std::size_t checked_node_index(int index, const std::string& where) const {
    if (index < 0 || static_cast<std::size_t>(index) >= model_.nodes.size()) {
      fail(where,
           "node " + std::to_string(index) + " does not exist (" + std::to_string(model_.nodes.size()) + " nodes)");
    }
    return static_cast<std::size_t>(index);
  }

  /// Node i's local transform from its matrix or its translation, rotation (xyzw) and scale.
  [[gnu::noinline]] glm::dmat4 local_transform(std::size_t index) const {
    const tinygltf::Node& node = model_.nodes[index];
    const std::string where = index_path("nodes", index);
    auto check_values = [&](const std::vector<double>& values, const char* property, std::size_t expected) {
      if (values.size() != expected) {
        fail(where + "." + property,
             "has " + std::to_string(values.size()) + " elements, expected " + std::to_string(expected));
      }
      for (double value : values) {
        if (!is_finite_and_sane(value)) {
          fail(where + "." + property, "has a non-finite or absurd value (magnitude above 1e12)");
        }
      }
    };
    if (!node.matrix.empty()) {
      check_values(node.matrix, "matrix", 16);
      glm::dmat4 matrix = glm::make_mat4(node.matrix.data());  // both column-major
      // A projective last row has no meaning for a triangle soup; exporters' rounding noise is tolerated.
      constexpr double kTolerance = 1e-6;
      if (std::fabs(matrix[0][3]) > kTolerance || std::fabs(matrix[1][3]) > kTolerance ||
          std::fabs(matrix[2][3]) > kTolerance || std::fabs(matrix[3][3] - 1.0) > kTolerance) {
        fail(where + ".matrix", "is not affine (its last row must be 0 0 0 1)");
      }
      matrix[0][3] = matrix[1][3] = matrix[2][3] = 0.0;
      matrix[3][3] = 1.0;
      return matrix;
    }
    glm::dmat4 transform(1.0);
    if (!node.translation.empty()) {
      check_values(node.translation, "translation", 3);
      transform[3] = glm::dvec4(node.translation[0], node.translation[1], node.translation[2], 1.0);
    }
    if (!node.rotation.empty()) {
      check_values(node.rotation, "rotation", 4);
      glm::dquat rotation;
      rotation.x = node.rotation[0];
      rotation.y = node.rotation[1];
      rotation.z = node.rotation[2];
      rotation.w = node.rotation[3];
      const double length = glm::length(rotation);
      if (std::fabs(length - 1.0) > kUnitQuaternionTolerance) {
        fail(where + ".rotation", "is not a unit quaternion (length " + std::to_string(length) + ")");
      }
      transform = transform * glm::mat4_cast(rotation / length);
    }
    if (!node.scale.empty()) {
      check_values(node.scale, "scale", 3);
      transform = transform * glm::dmat4(glm::dvec4(node.scale[0], 0, 0, 0), glm::dvec4(0, node.scale[1], 0, 0),
                                         glm::dvec4(0, 0, node.scale[2], 0), glm::dvec4(0, 0, 0, 1));
    }
    return transform;
  }

  /// Adds node i's geometry and light with its world transform, then its children's. It recurses once per level
  /// (at most kMaxNodeDepth), so what it calls is kept out of line (noinline): its frame must stay small enough
  /// for 1024 levels under AddressSanitizer.
  void visit_node(std::size_t index, const glm::dmat4& parent, int depth) {
    const std::string where = index_path("nodes", index);
    if (node_state_[index] == NodeState::on_path) fail(where, "node cycle: the node is its own ancestor");
    if (node_state_[index] == NodeState::done) {
      // glTF allows one parent per node; a node reached twice would also let a small file expand exponentially.
      fail(where, "is reached twice in the scene (a node may have only one parent and be listed once)");
    }
    if (depth > kMaxNodeDepth) {
      fail(where, "node hierarchy is deeper than " + std::to_string(kMaxNodeDepth) + " levels");
    }
    node_state_[index] = NodeState::on_path;

    const tinygltf::Node& node = model_.nodes[index];
    const glm::dmat4 world = parent * local_transform(index);
    for (int column = 0; column < 4; ++column) {
      for (int row = 0; row < 4; ++row) {
        if (!is_finite_and_sane(world[column][row])) fail(where, "world transform is non-finite or absurd");
      }
    }
    if (node.mesh != -1) {
      if (node.mesh < 0 || static_cast<std::size_t>(node.mesh) >= model_.meshes.size()) {
        fail(where + ".mesh", "mesh " + std::to_string(node.mesh) + " does not exist (" +
                                  std::to_string(model_.meshes.size()) + " meshes)");
      }
      add_mesh(static_cast<std::size_t>(node.mesh), world);
    }
    const auto light = node.extensions.find("KHR_lights_punctual");
    if (light != node.extensions.end()) add_light(index, light->second, world);

    for (std::size_t k = 0; k < node.children.size(); ++k) {
      const std::size_t child = checked_node_index(node.children[k], index_path(where + ".children", k));
      visit_node(child, world, depth + 1);
    }
    node_state_[index] = NodeState::done;
  }

  [[gnu::noinline]] void add_mesh(std::size_t mesh_index, const glm::dmat4& world) {
    const tinygltf::Mesh& mesh = model_.meshes[mesh_index];
    for (std::size_t p = 0; p < mesh.primitives.size(); ++p) {
      const std::string where = index_path(index_path("meshes", mesh_index) + ".primitives", p);
      const tinygltf::Primitive& primitive = mesh.primitives[p];
      // tinygltf fills in TRIANGLES for an absent mode; -1 is its constructor's "unset".
      if (primitive.mode != TINYGLTF_MODE_TRIANGLES && primitive.mode != -1) {
        warn_once(where, "mode " + std::to_string(primitive.mode) + " (" + mode_name(primitive.mode) +
                             ") is not a triangle list; skipped");
        continue;
      }
      const auto position = primitive.attributes.find("POSITION");
      if (position == primitive.attributes.end()) {
        warn_once(where, "has no POSITION attribute; skipped");
        continue;
      }
      add_primitive(where, primitive, position->second, world);
    }
  }

  void add_primitive(const std::string& where, const tinygltf::Primitive& primitive, int position_accessor,
                     const glm::dmat4& world) {
    const std::string position_where = where + ".attributes.POSITION";
    const tinygltf::Accessor& positions = checked_accessor(position_accessor, position_where);
    if (positions.type != TINYGLTF_TYPE_VEC3 || positions.componentType != TINYGLTF_COMPONENT_TYPE_FLOAT) {
      fail(position_where, index_path("accessors", static_cast<std::uint64_t>(position_accessor)) +
                               " must be VEC3 FLOAT (componentType 5126), got type " + std::to_string(positions.type) +
                               " componentType " + std::to_string(positions.componentType));
    }
    const ElementRange position_range =
        element_range(static_cast<std::size_t>(position_accessor), 3 * sizeof(float), false);
    const std::uint64_t vertex_count = position_range.count;

    std::vector<std::uint32_t> local_indices;
    if (primitive.indices != -1) {
      const std::string index_where = where + ".indices";
      const tinygltf::Accessor& indices = checked_accessor(primitive.indices, index_where);
      std::uint64_t index_size = 0;
      switch (indices.componentType) {
        case TINYGLTF_COMPONENT_TYPE_UNSIGNED_BYTE:
          index_size = 1;
          break;
        case TINYGLTF_COMPONENT_TYPE_UNSIGNED_SHORT:
          index_size = 2;
          break;
        case TINYGLTF_COMPONENT_TYPE_UNSIGNED_INT:
          index_size = 4;
          break;
        default:
          break;
      }
      if (indices.type != TINYGLTF_TYPE_SCALAR || index_size == 0) {
        fail(index_where, index_path("accessors", static_cast<std::uint64_t>(primitive.indices)) +
                              " must be SCALAR UNSIGNED_BYTE/SHORT/INT, got type " + std::to_string(indices.type) +
                              " componentType " + std::to_string(indices.componentType));
      }
      const ElementRange index_range = element_range(static_cast<std::size_t>(primitive.indices), index_size, true);
      // The validator only warns about this (MESH_PRIMITIVE_INCOMPATIBLE_MODE): keep the whole triangles.
      if (index_range.count % 3 != 0) {
        warn_once(index_where, std::to_string(index_range.count) + " indices is not a multiple of 3; the last " +
                                   std::to_string(index_range.count % 3) + " are ignored");
      }
      check_triangle_budget(index_range.count / 3, where);
      local_indices.resize(static_cast<std::size_t>(index_range.count));
      for (std::uint64_t k = 0; k < index_range.count; ++k) {
        std::uint32_t value = 0;
        if (index_size == 1) {
          std::uint8_t narrow = 0;
          index_range.copy(k, &narrow, 1);
          value = narrow;
        } else if (index_size == 2) {
          std::uint16_t narrow = 0;
          index_range.copy(k, &narrow, 2);
          value = narrow;
        } else {
          index_range.copy(k, &value, 4);
        }
        if (value >= vertex_count) {
          fail(index_where, index_path("accessors", static_cast<std::uint64_t>(primitive.indices)) + " element " +
                                std::to_string(k) + " is vertex " + std::to_string(value) + ", but POSITION has " +
                                std::to_string(vertex_count) + " vertices");
        }
        local_indices[static_cast<std::size_t>(k)] = value;
      }
    } else {
      if (vertex_count % 3 != 0) {
        warn_once(position_where, std::to_string(vertex_count) +
                                      " vertices without indices is not a multiple of 3; the last " +
                                      std::to_string(vertex_count % 3) + " are ignored");
      }
      check_triangle_budget(vertex_count / 3, where);
      local_indices.resize(static_cast<std::size_t>(vertex_count));
      for (std::uint64_t k = 0; k < vertex_count; ++k) {
        local_indices[static_cast<std::size_t>(k)] = static_cast<std::uint32_t>(k);
      }
    }

    const std::uint32_t material = material_slot(primitive.material, where);
    if (scene_.positions.size() + vertex_count > kMaxSceneVertices) {
      fail(where, "the scene would exceed " + std::to_string(kMaxSceneVertices) + " vertices");
    }
    const auto base = static_cast<std::uint32_t>(scene_.positions.size());
    for (std::uint64_t v = 0; v < vertex_count; ++v) {
      float xyz[3];
      position_range.copy(v, xyz, sizeof xyz);
      if (!std::isfinite(xyz[0]) || !std::isfinite(xyz[1]) || !std::isfinite(xyz[2])) {
        fail(position_where, index_path("accessors", static_cast<std::uint64_t>(position_accessor)) + " element " +
                                 std::to_string(v) + " is not finite");
      }
      const glm::dvec4 transformed = world * glm::dvec4(xyz[0], xyz[1], xyz[2], 1.0);
      const glm::vec3 p(transformed);
      if (!std::isfinite(p.x) || !std::isfinite(p.y) || !std::isfinite(p.z)) {
        fail(position_where, "vertex " + std::to_string(v) + " is not finite after the node transform");
      }
      if (std::fabs(transformed.x) > kMaxWorldCoordinate || std::fabs(transformed.y) > kMaxWorldCoordinate ||
          std::fabs(transformed.z) > kMaxWorldCoordinate) {
        std::ostringstream at;
        at.precision(9);
        at << "(" << transformed.x << ", " << transformed.y << ", " << transformed.z << ")";
        fail(position_where, "vertex " + std::to_string(v) + " lies at " + at.str() +
                                 " in world space, beyond 1e30: single-precision grid arithmetic cannot hold "
                                 "the scene's extent there");
      }
      scene_.positions.push_back(p);
    }
    local_indices.resize(local_indices.size() - local_indices.size() % 3);
    for (std::uint32_t local : local_indices) scene_.indices.push_back(base + local);
    scene_.triangle_material.insert(scene_.triangle_material.end(), local_indices.size() / 3, material);
  }

  void check_triangle_budget(std::uint64_t triangles, const std::string& where) const {
    if (scene_.triangle_count() + triangles > kMaxSceneTriangles) {
      fail(where, "the scene would exceed " + std::to_string(kMaxSceneTriangles) + " triangles");
    }
  }

  const tinygltf::Accessor& checked_accessor(int index, const std::string& where) const {
    if (index < 0 || static_cast<std::size_t>(index) >= model_.accessors.size()) {
      fail(where, "accessor " + std::to_string(index) + " does not exist (" + std::to_string(model_.accessors.size()) +
                      " accessors)");
    }
    return model_.accessors[static_cast<std::size_t>(index)];
  }

  /// Checks that accessor a's `count` elements of `element_size` bytes lie inside its bufferView and that
  /// the bufferView lies inside its buffer. Index data must be tightly packed (the spec forbids byteStride).
  ElementRange element_range(std::size_t a, std::uint64_t element_size, bool is_index_data) const {
    const tinygltf::Accessor& accessor = model_.accessors[a];
    const std::string where = index_path("accessors", a);
    if (accessor.sparse.isSparse) fail(where, "sparse accessors are not supported");
    ElementRange range;
    range.count = accessor.count;
    range.stride = element_size;
    if (accessor.bufferView == -1) {
      // The spec defines an accessor without bufferView as all zeros; bound it, since no data bounds it.
      if (accessor.count > kMaxZeroFilledCount) {
        fail(where, "count " + std::to_string(accessor.count) + " without a bufferView exceeds " +
                        std::to_string(kMaxZeroFilledCount));
      }
      return range;
    }
    if (accessor.bufferView < 0 || static_cast<std::size_t>(accessor.bufferView) >= model_.bufferViews.size()) {
      fail(where + ".bufferView", "bufferView " + std::to_string(accessor.bufferView) + " does not exist (" +
                                      std::to_string(model_.bufferViews.size()) + " bufferViews)");
    }
    const auto view_index = static_cast<std::size_t>(accessor.bufferView);
    const tinygltf::BufferView& view = model_.bufferViews[view_index];
    const std::string view_where = index_path("bufferViews", view_index);
    if (view.buffer < 0 || static_cast<std::size_t>(view.buffer) >= model_.buffers.size()) {
      fail(view_where + ".buffer", "buffer " + std::to_string(view.buffer) + " does not exist (" +
                                       std::to_string(model_.buffers.size()) + " buffers)");
    }
    if (view.extensions.count("EXT_meshopt_compression") || view.extensions.count("KHR_meshopt_compression")) {
      fail(view_where, "meshopt-compressed bufferViews are not supported");
    }
    const tinygltf::Buffer& buffer = model_.buffers[static_cast<std::size_t>(view.buffer)];
    const std::uint64_t buffer_size = buffer.data.size();
    const std::uint64_t view_offset = view.byteOffset;
    const std::uint64_t view_length = view.byteLength;
    if (view_offset > buffer_size || view_length > buffer_size - view_offset) {
      fail(view_where, "byteOffset " + std::to_string(view_offset) + " + byteLength " + std::to_string(view_length) +
                           " exceeds buffer " + std::to_string(view.buffer) + " (" + std::to_string(buffer_size) +
                           " bytes)");
    }
    if (view.byteStride != 0) {
      const std::uint64_t stride = view.byteStride;
      if (is_index_data) {
        fail(view_where + ".byteStride", "must not be defined for index data (" + where + ")");
      }
      if (stride < element_size || stride > kMaxByteStride || stride % 4 != 0) {
        fail(view_where + ".byteStride", "byteStride " + std::to_string(stride) +
                                             " must be a multiple of 4 between the element size " +
                                             std::to_string(element_size) + " of " + where + " and 252");
      }
      range.stride = stride;
    }
    if (accessor.count == 0) return range;
    // Last byte read: byteOffset + (count - 1) * stride + element_size, each step checked for overflow.
    const std::uint64_t accessor_offset = accessor.byteOffset;
    std::uint64_t end = 0;
    if (__builtin_mul_overflow(range.count - 1, range.stride, &end) ||
        __builtin_add_overflow(end, element_size, &end) || __builtin_add_overflow(end, accessor_offset, &end)) {
      fail(where, "count " + std::to_string(accessor.count) + " x " + std::to_string(range.stride) +
                      " bytes overflows 64-bit arithmetic");
    }
    if (end > view_length) {
      fail(where, "count " + std::to_string(accessor.count) + " x " + std::to_string(range.stride) +
                      " bytes (byteOffset " + std::to_string(accessor_offset) + ") exceeds bufferView " +
                      std::to_string(view_index) + " (" + std::to_string(view_length) + " bytes)");
    }
    range.data = buffer.data.data() + view_offset + accessor_offset;
    return range;
  }

  std::uint32_t default_material_slot() {
    if (!default_slot_) {
      default_slot_ = static_cast<std::uint32_t>(scene_.materials.size());
      scene_.materials.push_back(Material{"default", glm::vec3(1.0f)});
    }
    return *default_slot_;
  }

  /// Index in Scene::materials of glTF material m (-1: the default white one), converted on first use.
  std::uint32_t material_slot(int m, const std::string& primitive_where) {
    if (m == -1) return default_material_slot();
    if (m < 0 || static_cast<std::size_t>(m) >= model_.materials.size()) {
      fail(primitive_where + ".material", "material " + std::to_string(m) + " does not exist (" +
                                              std::to_string(model_.materials.size()) + " materials)");
    }
    std::optional<std::uint32_t>& slot = material_slots_[static_cast<std::size_t>(m)];
    if (!slot) {
      const tinygltf::Material& source = model_.materials[static_cast<std::size_t>(m)];
      const std::string where = index_path("materials", static_cast<std::uint64_t>(m));
      const std::vector<double>& factor = source.pbrMetallicRoughness.baseColorFactor;
      glm::vec3 color(1.0f);
      if (!factor.empty()) {
        if (factor.size() != 4) {
          fail(where + ".pbrMetallicRoughness.baseColorFactor",
               "has " + std::to_string(factor.size()) + " elements, expected 4");
        }
        for (int c = 0; c < 3; ++c) {
          const double value = factor[static_cast<std::size_t>(c)];
          if (!std::isfinite(value) || value < 0.0 || value > 1e6) {
            fail(where + ".pbrMetallicRoughness.baseColorFactor", "must be finite, non-negative and at most 1e6");
          }
          color[c] = static_cast<float>(value);
        }
      }
      Material material;
      material.name = source.name.empty() ? where : source.name;
      material.base_color = color;
      material.emission = emission(source, where);
      material.double_sided = source.doubleSided;
      slot = static_cast<std::uint32_t>(scene_.materials.size());
      scene_.materials.push_back(material);
    }
    return *slot;
  }

  /// glTF material m's emitted radiance: emissiveFactor (each in [0, 1], the spec's range) times
  /// KHR_materials_emissive_strength's emissiveStrength (finite, >= 0; absent: 1).
  glm::vec3 emission(const tinygltf::Material& source, const std::string& where) {
    const std::vector<double>& factor = source.emissiveFactor;
    // tinygltf refuses any other length itself and fills in the default [0, 0, 0] when absent.
    if (factor.size() != 3) {
      fail(where + ".emissiveFactor", "has " + std::to_string(factor.size()) + " elements, expected 3");
    }
    for (double value : factor) {
      if (!std::isfinite(value) || value < 0.0 || value > 1.0) {
        fail(where + ".emissiveFactor", "must be three finite numbers from 0 to 1");
      }
    }
    double strength = 1.0;
    const auto extension = source.extensions.find("KHR_materials_emissive_strength");
    if (extension != source.extensions.end() && extension->second.Has("emissiveStrength")) {
      const std::string strength_where = where + ".extensions.KHR_materials_emissive_strength.emissiveStrength";
      const tinygltf::Value& value = extension->second.Get("emissiveStrength");
      if (!value.IsNumber()) fail(strength_where, "must be a number");
      strength = value.GetNumberAsDouble();
      if (!std::isfinite(strength) || strength < 0.0) fail(strength_where, "must be finite and non-negative");
    }
    const glm::vec3 emission(glm::dvec3(factor[0], factor[1], factor[2]) * strength);
    for (int c = 0; c < 3; ++c) {
      if (!std::isfinite(emission[c])) {
        fail(where, "emissiveFactor x emissiveStrength overflows single precision");
      }
    }
    // Images are never decoded (attack surface, and irvol has no texture coordinates): the factor stands alone.
    if (source.emissiveTexture.index >= 0 && !warned_emissive_texture_) {
      warned_emissive_texture_ = true;
      warn_once(where + ".emissiveTexture",
                "textures are not decoded; emission is emissiveFactor x emissiveStrength alone, as if the texture "
                "were white (this and any other material's emissiveTexture)");
    }
    return emission;
  }

  /// Adds the KHR_lights_punctual light node i refers to: at the node's origin, shining along the node's -Z axis.
  [[gnu::noinline]] void add_light(std::size_t node_index, const tinygltf::Value& reference, const glm::dmat4& world) {
    const std::string where = index_path("nodes", node_index) + ".extensions.KHR_lights_punctual";
    if (!reference.IsObject() || !reference.Has("light") || !reference.Get("light").IsInt()) {
      fail(where, "needs an integer \"light\"");
    }
    const int light_index = reference.Get("light").GetNumberAsInt();
    if (light_index < 0 || static_cast<std::size_t>(light_index) >= model_.lights.size()) {
      fail(where + ".light", "light " + std::to_string(light_index) + " does not exist (" +
                                 std::to_string(model_.lights.size()) + " lights in extensions.KHR_lights_punctual)");
    }
    const tinygltf::Light& light = model_.lights[static_cast<std::size_t>(light_index)];
    const std::string light_where =
        index_path("extensions.KHR_lights_punctual.lights", static_cast<std::uint64_t>(light_index));
    // The same light as JSON: tinygltf silently keeps its defaults for a property of the wrong type, and
    // cannot tell an explicit "range": 0 from an absent one.
    const tinygltf::Value& raw = raw_light(static_cast<std::size_t>(light_index));
    Light out;
    if (light.type == "point") {
      out.type = LightType::Point;
    } else if (light.type == "spot") {
      out.type = LightType::Spot;
    } else if (light.type == "directional") {
      out.type = LightType::Directional;
    } else {
      // A light whose meaning irvol does not know would light the scene wrongly, or not at all.
      fail(light_where + ".type",
           "\"" + one_line(light.type, 40) + "\" is not a light type irvol knows (point, spot or directional)");
    }
    glm::dvec3 color(1.0);
    if (!light.color.empty()) {
      if (light.color.size() != 3) {
        fail(light_where + ".color", "has " + std::to_string(light.color.size()) + " elements, expected 3");
      }
      color = glm::dvec3(light.color[0], light.color[1], light.color[2]);
    }
    for (int c = 0; c < 3; ++c) {
      if (!std::isfinite(color[c]) || color[c] < 0.0) fail(light_where + ".color", "must be finite and non-negative");
    }
    check_number_if_present(raw, "intensity", light_where + ".intensity");
    if (!std::isfinite(light.intensity) || light.intensity < 0.0) {
      fail(light_where + ".intensity", "must be finite and non-negative");
    }
    out.name = light.name;
    if (out.name.empty()) out.name = model_.nodes[node_index].name;
    if (out.name.empty()) out.name = light_where;
    out.position = glm::vec3(world[3]);  // the node's origin; visit_node bounded the transform
    out.color = glm::vec3(color * light.intensity);
    for (int c = 0; c < 3; ++c) {
      if (!std::isfinite(out.color[c])) fail(light_where, "colour x intensity overflows single precision");
    }
    // The spec gives directional lights no range ("infinitely far"); the validator only notes one as unused.
    if (out.type != LightType::Directional && (raw.Has("range") || light.range != 0.0)) {
      check_number_if_present(raw, "range", light_where + ".range");
      const auto range = static_cast<float>(light.range);
      if (!(light.range > 0.0) || !(range > 0.0f) || !std::isfinite(range)) {
        fail(light_where + ".range", "must be positive and finite (leave it out for an unlimited range)");
      }
      out.range = range;
    }
    if (out.type == LightType::Spot) {
      const std::string spot_where = light_where + ".spot";
      const tinygltf::Value& spot = raw.Has("spot") ? raw.Get("spot") : empty_object();
      check_number_if_present(spot, "innerConeAngle", spot_where + ".innerConeAngle");
      check_number_if_present(spot, "outerConeAngle", spot_where + ".outerConeAngle");
      const double inner = light.spot.innerConeAngle;
      double outer = light.spot.outerConeAngle;
      // Exporters writing pi/2 in single precision overshoot it by 4e-8; that much is taken as pi/2.
      constexpr double kHalfPi = 1.5707963267948966;
      if (outer > kHalfPi && outer <= kHalfPi + 1e-6) outer = kHalfPi;
      if (!std::isfinite(inner) || inner < 0.0) {
        fail(spot_where + ".innerConeAngle", "must be finite and at least 0");
      }
      if (!std::isfinite(outer) || outer <= inner || outer > kHalfPi) {
        std::ostringstream angles;
        angles.precision(9);
        angles << "is " << outer << "; it must be greater than innerConeAngle (" << inner
               << ") and at most pi/2 (the spec's 0 <= inner < outer <= pi/2)";
        fail(spot_where + ".outerConeAngle", angles.str());
      }
      out.inner_cone = static_cast<float>(inner);
      out.outer_cone = static_cast<float>(outer);
    }
    if (out.type != LightType::Point) {
      // glTF lights shine along their node's local -Z axis; a transform that collapses it leaves no direction.
      const glm::dvec3 axis(world * glm::dvec4(0.0, 0.0, -1.0, 0.0));
      const double length = glm::length(axis);
      if (!(length > 0.0) || !std::isfinite(length)) {
        fail(index_path("nodes", node_index),
             "the transform collapses the -Z axis, the " + to_string(out.type) + " light's direction, to zero");
      }
      out.direction = glm::vec3(axis / length);
    }
    scene_.lights.push_back(out);
  }

  static const tinygltf::Value& empty_object() {
    static const tinygltf::Value empty{tinygltf::Value::Object{}};
    return empty;
  }

  /// extensions.KHR_lights_punctual.lights[i] as JSON (an empty object when tinygltf kept none).
  const tinygltf::Value& raw_light(std::size_t i) const {
    const auto extension = model_.extensions.find("KHR_lights_punctual");
    if (extension == model_.extensions.end() || !extension->second.Has("lights")) return empty_object();
    const tinygltf::Value& lights = extension->second.Get("lights");
    if (!lights.IsArray() || i >= lights.ArrayLen()) return empty_object();
    const tinygltf::Value& light = lights.Get(static_cast<int>(i));
    return light.IsObject() ? light : empty_object();
  }

  /// Refuses object[key] when present and not a number (tinygltf would keep its default instead).
  void check_number_if_present(const tinygltf::Value& object, const std::string& key, const std::string& where) const {
    if (object.IsObject() && object.Has(key) && !object.Get(key).IsNumber()) fail(where, "must be a number");
  }

  void warn_once(const std::string& where, const std::string& what) {
    std::string warning = where + ": " + what;
    if (warned_.insert(warning).second) scene_.warnings.push_back(std::move(warning));
  }

  std::string label_;
  const tinygltf::Model& model_;
  Scene& scene_;
  std::vector<NodeState> node_state_;
  std::vector<std::optional<std::uint32_t>> material_slots_;
  std::optional<std::uint32_t> default_slot_;
  std::set<std::string> warned_;
  bool warned_emissive_texture_ = false;
};

}  // namespace

Scene load_gltf(const std::filesystem::path& path) {
  const std::string label = path.string();
  Scene scene;
  scene.name = label;
  try {
    const tinygltf::Model model = parse_model(path, label, scene);
    SceneBuilder(label, model, scene).build();
    const std::string facing = lights_facing_report(scene);
    if (!facing.empty()) scene.warnings.push_back(facing);
  } catch (const SceneError&) {
    throw;
  } catch (const std::bad_alloc&) {
    throw SceneError(label + ": out of memory while loading");
  } catch (const std::exception& e) {
    // Nothing above should throw anything else; if it does, callers still get the one documented type.
    throw SceneError(label + ": " + e.what());
  }
  return scene;
}

}  // namespace irvol
