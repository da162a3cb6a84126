// glTF 2.0 loading. tinygltf parses the JSON and fetches buffers; irvol trusts none of the numbers it
// hands back: every index and byte range is checked here, in 64-bit arithmetic, before anything is read.
// Animations are read from the JSON directly (read_animations_json) and posed before the node tree is flattened.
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
#include <tuple>
#include <utility>
#include <vector>

#include <glm/gtc/quaternion.hpp>
#include <glm/gtc/type_ptr.hpp>
#include <glm/mat4x4.hpp>
#include <glm/vec3.hpp>
#include <glm/vec4.hpp>
#include <nlohmann/json.hpp>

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

// ---------------------------------------------------------------------------------------------------------------
// Animations, as JSON

/// What an animation channel sets. "pointer" is KHR_animation_pointer's, which irvol reads past but never applies.
enum class AnimatedPath { translation, rotation, scale, weights, pointer };

const char* path_name(AnimatedPath path) {
  switch (path) {
    case AnimatedPath::translation:
      return "translation";
    case AnimatedPath::rotation:
      return "rotation";
    case AnimatedPath::scale:
      return "scale";
    case AnimatedPath::weights:
      return "weights";
    case AnimatedPath::pointer:
      return "pointer";
  }
  return "unknown";
}

bool is_transform_path(AnimatedPath path) {
  return path == AnimatedPath::translation || path == AnimatedPath::rotation || path == AnimatedPath::scale;
}

enum class Interpolation { linear, step, cubic_spline };

/// An index as the JSON writes it; negative or beyond int64 (saturated) it names nothing.
using JsonIndex = std::int64_t;

struct ChannelJson {
  JsonIndex sampler = -1;
  std::optional<JsonIndex> node;  ///< absent: the spec says the channel is to be ignored
  AnimatedPath path = AnimatedPath::translation;
};

struct SamplerJson {
  JsonIndex input = -1;
  JsonIndex output = -1;
  Interpolation interpolation = Interpolation::linear;
};

struct AnimationJson {
  std::string name;  ///< empty when the file gives none
  std::vector<ChannelJson> channels;
  std::vector<SamplerJson> samplers;
};

/// The document's top-level "animations" as JSON (null when absent, or when the text is not a JSON object,
/// which tinygltf then reports). Everything else is discarded while parsing, so a large document costs no
/// second copy.
nlohmann::json animations_json(const unsigned char* text, std::uint64_t size) {
  const nlohmann::json::parser_callback_t keep_animations = [](int depth, nlohmann::json::parse_event_t event,
                                                               nlohmann::json& parsed) {
    return !(depth == 1 && event == nlohmann::json::parse_event_t::key && parsed != "animations");
  };
  const auto* first = reinterpret_cast<const char*>(text);
  const nlohmann::json root = nlohmann::json::parse(first, first + size, keep_animations, /*allow_exceptions=*/false);
  if (!root.is_object()) return nullptr;
  const auto animations = root.find("animations");
  return animations == root.end() ? nlohmann::json() : *animations;
}

[[noreturn]] void fail_at(const std::string& label, const std::string& where, const std::string& what) {
  throw SceneError(label + ": " + where + ": " + what);
}

/// object[key] as an index; nullopt when absent and not required.
std::optional<JsonIndex> json_index(const nlohmann::json& object, const char* key, const std::string& where,
                                    bool required, const std::string& label) {
  const auto it = object.find(key);
  if (it == object.end()) {
    if (required) fail_at(label, where, std::string("needs \"") + key + "\" (the spec requires it)");
    return std::nullopt;
  }
  if (it->is_number_unsigned()) {
    const auto value = it->get<std::uint64_t>();
    return value > static_cast<std::uint64_t>(std::numeric_limits<JsonIndex>::max())
               ? std::numeric_limits<JsonIndex>::max()
               : static_cast<JsonIndex>(value);
  }
  if (it->is_number_integer()) return it->get<JsonIndex>();
  fail_at(label, where + "." + key, "must be an integer index");
}

/// object[key] as a string; `fallback` when absent.
std::string json_string(const nlohmann::json& object, const char* key, const std::string& where,
                        const std::string& fallback, bool required, const std::string& label) {
  const auto it = object.find(key);
  if (it == object.end()) {
    if (required) fail_at(label, where, std::string("needs \"") + key + "\" (the spec requires it)");
    return fallback;
  }
  if (!it->is_string()) fail_at(label, where + "." + key, "must be a string");
  return it->get<std::string>();
}

/// Reads "animations" with every property's presence and JSON type checked. It is read here rather than from
/// tinygltf's model because tinygltf 2.7 silently drops a channel without sampler or target node (shifting the
/// indices of those after it), keeps LINEAR for an interpolation that is not a string, and fails without naming
/// the sampler that lacks an input.
std::vector<AnimationJson> read_animations_json(const nlohmann::json& animations, const std::string& label) {
  std::vector<AnimationJson> out;
  if (animations.is_null()) return out;
  if (!animations.is_array()) fail_at(label, "animations", "must be an array");
  for (std::size_t a = 0; a < animations.size(); ++a) {
    const nlohmann::json& animation = animations[a];
    const std::string where = index_path("animations", a);
    if (!animation.is_object()) fail_at(label, where, "must be an object");
    AnimationJson parsed;
    parsed.name = json_string(animation, "name", where, "", false, label);
    for (const char* key : {"channels", "samplers"}) {
      const auto it = animation.find(key);
      if (it == animation.end() || !it->is_array()) {
        fail_at(label, where, std::string("needs a \"") + key + "\" array (the spec requires it)");
      }
    }
    const nlohmann::json& channels = animation.at("channels");
    for (std::size_t c = 0; c < channels.size(); ++c) {
      const std::string channel_where = index_path(where + ".channels", c);
      const nlohmann::json& channel = channels[c];
      if (!channel.is_object()) fail_at(label, channel_where, "must be an object");
      ChannelJson out_channel;
      out_channel.sampler = *json_index(channel, "sampler", channel_where, true, label);
      const auto target = channel.find("target");
      if (target == channel.end() || !target->is_object()) {
        fail_at(label, channel_where, "needs a \"target\" object (the spec requires it)");
      }
      const std::string target_where = channel_where + ".target";
      out_channel.node = json_index(*target, "node", target_where, false, label);
      const std::string path = json_string(*target, "path", target_where, "", true, label);
      if (path == "translation") {
        out_channel.path = AnimatedPath::translation;
      } else if (path == "rotation") {
        out_channel.path = AnimatedPath::rotation;
      } else if (path == "scale") {
        out_channel.path = AnimatedPath::scale;
      } else if (path == "weights") {
        out_channel.path = AnimatedPath::weights;
      } else if (path == "pointer") {
        out_channel.path = AnimatedPath::pointer;
      } else {
        fail_at(label, target_where + ".path",
                "\"" + one_line(path, 40) + "\" is not translation, rotation, scale or weights");
      }
      parsed.channels.push_back(out_channel);
    }
    const nlohmann::json& samplers = animation.at("samplers");
    for (std::size_t s = 0; s < samplers.size(); ++s) {
      const std::string sampler_where = index_path(where + ".samplers", s);
      const nlohmann::json& sampler = samplers[s];
      if (!sampler.is_object()) fail_at(label, sampler_where, "must be an object");
      SamplerJson out_sampler;
      out_sampler.input = *json_index(sampler, "input", sampler_where, true, label);
      out_sampler.output = *json_index(sampler, "output", sampler_where, true, label);
      const std::string interpolation = json_string(sampler, "interpolation", sampler_where, "LINEAR", false, label);
      if (interpolation == "LINEAR") {
        out_sampler.interpolation = Interpolation::linear;
      } else if (interpolation == "STEP") {
        out_sampler.interpolation = Interpolation::step;
      } else if (interpolation == "CUBICSPLINE") {
        out_sampler.interpolation = Interpolation::cubic_spline;
      } else {
        fail_at(label, sampler_where + ".interpolation",
                "\"" + one_line(interpolation, 40) + "\" is not LINEAR, STEP or CUBICSPLINE");
      }
      parsed.samplers.push_back(out_sampler);
    }
    out.push_back(std::move(parsed));
  }
  return out;
}

/// Runs tinygltf on the file's bytes with the sandboxed file system and the no-op image loader. The animations
/// are read first, on their own (read_animations_json), since tinygltf's reading of them can fail vaguely.
tinygltf::Model parse_model(const fs::path& path, const std::string& label, Scene& scene,
                            std::vector<AnimationJson>& animations) {
  const std::vector<unsigned char> bytes = read_scene_file(path, label);
  const bool is_glb =
      to_lower(path.extension().string()) == ".glb" || (bytes.size() >= 4 && read_u32_le(bytes.data()) == kGlbMagic);
  std::uint64_t json_offset = 0;
  std::uint64_t json_length = bytes.size();
  if (is_glb) std::tie(json_offset, json_length) = check_glb_container(bytes, label);
  check_json_depth(bytes.data() + json_offset, json_length, label);
  animations = read_animations_json(animations_json(bytes.data() + json_offset, json_length), label);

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

// ---------------------------------------------------------------------------------------------------------------
// Animations, as keyframes

std::string format_number(double value) {
  std::ostringstream text;
  text.precision(9);
  text << value;
  return text.str();
}

const char* accessor_type_name(int type) {
  switch (type) {
    case TINYGLTF_TYPE_SCALAR:
      return "SCALAR";
    case TINYGLTF_TYPE_VEC2:
      return "VEC2";
    case TINYGLTF_TYPE_VEC3:
      return "VEC3";
    case TINYGLTF_TYPE_VEC4:
      return "VEC4";
    case TINYGLTF_TYPE_MAT2:
      return "MAT2";
    case TINYGLTF_TYPE_MAT3:
      return "MAT3";
    case TINYGLTF_TYPE_MAT4:
      return "MAT4";
    default:
      return "unknown";
  }
}

std::string accessor_format(const tinygltf::Accessor& accessor) {
  return std::string(accessor_type_name(accessor.type)) + " componentType " + std::to_string(accessor.componentType) +
         (accessor.normalized ? " normalized" : "");
}

/// A sampler's keyframe times: `count` floats, checked finite, non-negative and strictly increasing.
struct KeyframeTimes {
  ElementRange range;

  double at(std::uint64_t i) const {
    float time = 0.0f;
    range.copy(i, &time, sizeof time);
    return time;
  }
  /// The last keyframe at or before t, for time(0) <= t < time(count - 1).
  std::uint64_t interval(double t) const {
    std::uint64_t lo = 0, hi = range.count - 1;  // at(lo) <= t < at(hi)
    while (hi - lo > 1) {
      const std::uint64_t mid = lo + (hi - lo) / 2;
      (at(mid) <= t ? lo : hi) = mid;
    }
    return lo;
  }
};

/// An output accessor's elements as doubles: FLOAT as stored, normalized integers converted as the spec says
/// (max(c / 127, -1) for BYTE, c / 255 for UNSIGNED_BYTE, max(c / 32767, -1) for SHORT, c / 65535 for
/// UNSIGNED_SHORT). Components beyond `components` read as 0.
struct KeyframeValues {
  ElementRange range;
  int component_type = TINYGLTF_COMPONENT_TYPE_FLOAT;
  int components = 3;

  glm::dvec4 at(std::uint64_t i) const {
    unsigned char bytes[16] = {};
    const auto component_size =
        static_cast<std::size_t>(tinygltf::GetComponentSizeInBytes(static_cast<std::uint32_t>(component_type)));
    range.copy(i, bytes, component_size * static_cast<std::size_t>(components));
    glm::dvec4 value(0.0);
    for (int c = 0; c < components; ++c) {
      const unsigned char* raw = bytes + component_size * static_cast<std::size_t>(c);
      switch (component_type) {
        case TINYGLTF_COMPONENT_TYPE_BYTE: {
          std::int8_t v = 0;
          std::memcpy(&v, raw, 1);
          value[c] = std::max(v / 127.0, -1.0);
          break;
        }
        case TINYGLTF_COMPONENT_TYPE_UNSIGNED_BYTE:
          value[c] = raw[0] / 255.0;
          break;
        case TINYGLTF_COMPONENT_TYPE_SHORT: {
          std::int16_t v = 0;
          std::memcpy(&v, raw, 2);
          value[c] = std::max(v / 32767.0, -1.0);
          break;
        }
        case TINYGLTF_COMPONENT_TYPE_UNSIGNED_SHORT: {
          std::uint16_t v = 0;
          std::memcpy(&v, raw, 2);
          value[c] = v / 65535.0;
          break;
        }
        default: {
          float v = 0.0f;
          std::memcpy(&v, raw, 4);
          value[c] = v;
        }
      }
    }
    return value;
  }
};

/// Spherical linear interpolation of unit quaternions (x, y, z, w) along the shorter arc: q and -q are the
/// same rotation, so b is flipped when it lies more than 90 degrees from a on the 4-sphere.
glm::dvec4 slerp_shorter_arc(const glm::dvec4& a, glm::dvec4 b, double s) {
  double cos_angle = glm::dot(a, b);
  if (cos_angle < 0.0) {
    b = -b;
    cos_angle = -cos_angle;
  }
  // Nearly the same rotation: the chord is the arc to double precision, and sin(angle) would vanish.
  if (cos_angle > 1.0 - 1e-12) return a + (b - a) * s;
  const double angle = std::acos(cos_angle);
  return (std::sin((1.0 - s) * angle) * a + std::sin(s * angle) * b) / std::sin(angle);
}

/// The glTF cubic Hermite spline between keyframes k and k + 1, at s in [0, 1] of an interval `span` seconds
/// long: v_k with out-tangent b_k, v_k+1 with in-tangent a_k+1 (tangents are per second, hence the span).
glm::dvec4 hermite(const glm::dvec4& v0, const glm::dvec4& b0, const glm::dvec4& v1, const glm::dvec4& a1, double s,
                   double span) {
  const double s2 = s * s;
  const double s3 = s2 * s;
  return (2.0 * s3 - 3.0 * s2 + 1.0) * v0 + span * (s3 - 2.0 * s2 + s) * b0 + (-2.0 * s3 + 3.0 * s2) * v1 +
         span * (s3 - s2) * a1;
}

/// Flattens the default scene of a parsed model into a Scene, checking everything it reads.
class SceneBuilder {
 public:
  SceneBuilder(std::string label, const tinygltf::Model& model, Scene& scene,
               const std::vector<AnimationJson>& animations)
      : label_(std::move(label)),
        model_(model),
        scene_(scene),
        animations_json_(animations),
        node_state_(model.nodes.size(), NodeState::unvisited),
        material_slots_(model.materials.size()) {}

  /// Checks every animation, poses the nodes at `time` when given, then visits the default scene's node trees
  /// (or every root node when the file has no scenes).
  void build(std::optional<double> time) {
    check_asset_version();
    check_required_extensions();
    read_animations();
    if (time) pose(*time);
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

  // -------------------------------------------------------------------------------------------------------------
  // Animations

  struct SamplerKeys {
    Interpolation interpolation = Interpolation::linear;
    KeyframeTimes times;
  };

  struct ChannelKeys {
    std::size_t index = 0;            ///< in the animation's channels
    std::optional<std::size_t> node;  ///< checked to exist
    AnimatedPath path = AnimatedPath::translation;
    std::size_t sampler = 0;  ///< checked to exist
    KeyframeValues values;    ///< checked for this path: format, count, finite, unit rotations
  };

  struct AnimationKeys {
    std::string label;  ///< animations[a], with its name if it has one
    double start = 0.0;
    double end = 0.0;
    std::vector<SamplerKeys> samplers;
    std::vector<ChannelKeys> channels;
  };

  /// What the animations set on one node; `by` is the animation that set each (translation, rotation, scale).
  struct NodePose {
    std::optional<glm::dvec3> translation;
    std::optional<glm::dquat> rotation;
    std::optional<glm::dvec3> scale;
    std::size_t by[3] = {0, 0, 0};
  };

  std::size_t checked_json_index(JsonIndex index, std::size_t count, const std::string& where, const char* kind,
                                 const std::string& among) const {
    if (index < 0 || static_cast<std::uint64_t>(index) >= count) {
      fail(where, std::string(kind) + " " + std::to_string(index) + " does not exist (" + std::to_string(count) + " " +
                      among + ")");
    }
    return static_cast<std::size_t>(index);
  }

  /// Checks every animation (whether or not a time is given: a broken animation is a broken file) and
  /// describes each in Scene::animations.
  void read_animations() {
    for (std::size_t a = 0; a < animations_json_.size(); ++a) {
      const AnimationJson& source = animations_json_[a];
      const std::string where = index_path("animations", a);
      AnimationKeys animation;
      animation.label = where + (source.name.empty() ? "" : " (\"" + one_line(source.name, 80) + "\")");
      std::optional<double> start, end;
      for (std::size_t s = 0; s < source.samplers.size(); ++s) {
        const SamplerJson& sampler = source.samplers[s];
        const std::string sampler_where = index_path(where + ".samplers", s);
        SamplerKeys keys;
        keys.interpolation = sampler.interpolation;
        keys.times = keyframe_times(sampler, sampler_where);
        checked_json_index(sampler.output, model_.accessors.size(), sampler_where + ".output", "accessor", "accessors");
        const double first = keys.times.at(0);
        const double last = keys.times.at(keys.times.range.count - 1);
        start = start ? std::min(*start, first) : first;
        end = end ? std::max(*end, last) : last;
        animation.samplers.push_back(keys);
      }
      animation.start = start.value_or(0.0);
      animation.end = end.value_or(0.0);

      // Outputs are checked once per sampler and path: many channels may share one sampler.
      std::map<std::pair<std::size_t, AnimatedPath>, KeyframeValues> checked_outputs;
      std::map<std::pair<std::size_t, AnimatedPath>, std::size_t> targets;  // -> the channel animating it
      std::vector<bool> sampler_used(source.samplers.size(), false);
      for (std::size_t c = 0; c < source.channels.size(); ++c) {
        const ChannelJson& channel = source.channels[c];
        const std::string channel_where = index_path(where + ".channels", c);
        ChannelKeys keys;
        keys.index = c;
        keys.path = channel.path;
        keys.sampler = checked_json_index(channel.sampler, source.samplers.size(), channel_where + ".sampler",
                                          "sampler", "samplers in " + where);
        sampler_used[keys.sampler] = true;
        if (channel.node) {
          const std::string node_where = channel_where + ".target.node";
          keys.node = checked_json_index(*channel.node, model_.nodes.size(), node_where, "node", "nodes");
          // The spec forbids it: a channel replaces a translation, rotation or scale, which such a node lacks.
          if (is_transform_path(channel.path) && !model_.nodes[*keys.node].matrix.empty()) {
            fail(node_where, index_path("nodes", *keys.node) +
                                 " has a matrix; an animated node must use translation, "
                                 "rotation and scale instead (the spec forbids animating a matrix)");
          }
          if (channel.path != AnimatedPath::pointer) {
            const auto [previous, inserted] = targets.emplace(std::make_pair(*keys.node, channel.path), c);
            if (!inserted) {
              fail(channel_where, "animates " + index_path("nodes", *keys.node) + "." + path_name(channel.path) +
                                      " like " + index_path("channels", previous->second) +
                                      "; one animation may animate a node's property only once");
            }
          }
        }
        const auto key = std::make_pair(keys.sampler, channel.path);
        auto checked = checked_outputs.find(key);
        if (checked == checked_outputs.end()) {
          checked =
              checked_outputs
                  .emplace(key, keyframe_values(source.samplers[keys.sampler], animation.samplers[keys.sampler],
                                                index_path(where + ".samplers", keys.sampler), keys, channel_where))
                  .first;
        }
        keys.values = checked->second;
        animation.channels.push_back(keys);
      }
      // A sampler no channel uses is never evaluated, but its output must still lie inside its buffer.
      for (std::size_t s = 0; s < source.samplers.size(); ++s) {
        if (!sampler_used[s]) {
          any_output_range(source.samplers[s].output, index_path(where + ".samplers", s) + ".output");
        }
      }

      SceneAnimation description;
      description.name = source.name.empty() ? "animation " + std::to_string(a) : source.name;
      description.start = animation.start;
      description.end = animation.end;
      description.channel_count = source.channels.size();
      scene_.animations.push_back(description);
      animations_.push_back(std::move(animation));
    }
  }

  /// The sampler's input: SCALAR FLOAT times in seconds, at least one (two for CUBICSPLINE, which needs an
  /// interval), each finite, non-negative and greater than the one before.
  KeyframeTimes keyframe_times(const SamplerJson& sampler, const std::string& sampler_where) const {
    const std::string where = sampler_where + ".input";
    const std::size_t a = checked_json_index(sampler.input, model_.accessors.size(), where, "accessor", "accessors");
    const tinygltf::Accessor& accessor = model_.accessors[a];
    const std::string accessor_where = index_path("accessors", a);
    if (accessor.type != TINYGLTF_TYPE_SCALAR || accessor.componentType != TINYGLTF_COMPONENT_TYPE_FLOAT) {
      fail(where, accessor_where + " must be SCALAR FLOAT (componentType 5126), got " + accessor_format(accessor));
    }
    KeyframeTimes times;
    times.range = element_range(a, sizeof(float), "animation data");
    const std::uint64_t count = times.range.count;
    if (count == 0) fail(where, accessor_where + " has no elements; a sampler needs at least one keyframe");
    if (!times.range.data && count > 1) {
      // The spec's zeros (or data "supplied by external means", which irvol has no means to read).
      fail(where, accessor_where + " has no bufferView, so its " + std::to_string(count) +
                      " times are all 0; keyframe times must increase strictly");
    }
    if (sampler.interpolation == Interpolation::cubic_spline && count < 2) {
      fail(where, accessor_where + " has 1 element; CUBICSPLINE needs at least 2 keyframes");
    }
    double previous = 0.0;
    for (std::uint64_t i = 0; i < count; ++i) {
      const double time = times.at(i);
      const std::string element = accessor_where + " element " + std::to_string(i);
      if (!std::isfinite(time)) fail(where, element + " is not finite");
      if (time < 0.0) fail(where, element + " is " + format_number(time) + "; keyframe times must not be negative");
      if (i > 0 && !(time > previous)) {
        fail(where, element + " (" + format_number(time) + ") is not greater than element " + std::to_string(i - 1) +
                        " (" + format_number(previous) + "); keyframe times must increase strictly");
      }
      previous = time;
    }
    return times;
  }

  /// The sampler's output as `channel` reads it: VEC3 FLOAT for translation and scale, VEC4 FLOAT or normalized
  /// (UNSIGNED_)BYTE/SHORT for rotation; one element per keyframe, three (in-tangent, value, out-tangent) for
  /// CUBICSPLINE. Every value is finite and within 1e12 (as node transforms are), and rotations are unit
  /// quaternions. Weights and KHR_animation_pointer are never applied: their outputs are only range-checked.
  KeyframeValues keyframe_values(const SamplerJson& sampler, const SamplerKeys& keys, const std::string& sampler_where,
                                 const ChannelKeys& channel, const std::string& channel_where) const {
    const std::string where = sampler_where + ".output";
    if (!is_transform_path(channel.path)) return any_output_range(sampler.output, where);
    const std::size_t a = checked_json_index(sampler.output, model_.accessors.size(), where, "accessor", "accessors");
    const tinygltf::Accessor& accessor = model_.accessors[a];
    const std::string accessor_where = index_path("accessors", a);
    const std::string property =
        (channel.node ? index_path("nodes", *channel.node) + "." : std::string("the ")) + path_name(channel.path);
    const bool is_float = accessor.componentType == TINYGLTF_COMPONENT_TYPE_FLOAT;
    const bool is_normalized_integer =
        accessor.normalized && (accessor.componentType == TINYGLTF_COMPONENT_TYPE_BYTE ||
                                accessor.componentType == TINYGLTF_COMPONENT_TYPE_UNSIGNED_BYTE ||
                                accessor.componentType == TINYGLTF_COMPONENT_TYPE_SHORT ||
                                accessor.componentType == TINYGLTF_COMPONENT_TYPE_UNSIGNED_SHORT);
    const bool rotation = channel.path == AnimatedPath::rotation;
    KeyframeValues values;
    values.component_type = accessor.componentType;
    values.components = rotation ? 4 : 3;
    const char* expected = rotation ? "VEC4 FLOAT, or VEC4 normalized BYTE, UNSIGNED_BYTE, SHORT or UNSIGNED_SHORT"
                                    : "VEC3 FLOAT (componentType 5126)";
    const bool format_ok = rotation ? accessor.type == TINYGLTF_TYPE_VEC4 && (is_float || is_normalized_integer)
                                    : accessor.type == TINYGLTF_TYPE_VEC3 && is_float;
    if (!format_ok) {
      fail(where, accessor_where + " must be " + expected + " to animate " + property + " (" +
                      index_path("channels", channel.index) + "), got " + accessor_format(accessor));
    }
    const std::uint64_t element_size =
        static_cast<std::uint64_t>(values.components) * static_cast<std::uint64_t>(tinygltf::GetComponentSizeInBytes(
                                                            static_cast<std::uint32_t>(accessor.componentType)));
    values.range = element_range(a, element_size, "animation data");

    const std::uint64_t keyframes = keys.times.range.count;
    const bool cubic = keys.interpolation == Interpolation::cubic_spline;
    const std::uint64_t per_keyframe = cubic ? 3 : 1;
    const std::uint64_t count = values.range.count;
    if (count != keyframes * per_keyframe) {
      fail(where, accessor_where + " has " + std::to_string(count) + " elements, but the " + std::to_string(keyframes) +
                      " keyframes of its input need " + std::to_string(keyframes * per_keyframe) +
                      (cubic ? " (an in-tangent, a value and an out-tangent each: CUBICSPLINE)" : ""));
    }
    for (std::uint64_t i = 0; i < count; ++i) {
      const glm::dvec4 value = values.at(i);
      for (int c = 0; c < values.components; ++c) {
        if (!is_finite_and_sane(value[c])) {
          fail(where, accessor_where + " element " + std::to_string(i) +
                          " has a non-finite or absurd value (magnitude above 1e12)");
        }
      }
      // A CUBICSPLINE's tangents are not rotations; its values (the middle of each triple) are.
      const bool is_rotation_value = rotation && (!cubic || i % 3 == 1);
      if (is_rotation_value) {
        const double length = glm::length(value);
        if (std::fabs(length - 1.0) > kUnitQuaternionTolerance) {
          fail(channel_where, "keyframe " + std::to_string(i / per_keyframe) + " of " + property + " (" +
                                  accessor_where + " element " + std::to_string(i) +
                                  ") is not a unit quaternion (length " + format_number(length) +
                                  "); glTF requires unit rotations");
        }
      }
    }
    return values;
  }

  /// Checks that an output accessor irvol never evaluates exists and lies inside its buffer (a sparse one, whose
  /// data irvol would not read either, is left alone).
  KeyframeValues any_output_range(JsonIndex output, const std::string& where) const {
    const std::size_t a = checked_json_index(output, model_.accessors.size(), where, "accessor", "accessors");
    const tinygltf::Accessor& accessor = model_.accessors[a];
    if (accessor.sparse.isSparse) return KeyframeValues{};
    const int component_size = tinygltf::GetComponentSizeInBytes(static_cast<std::uint32_t>(accessor.componentType));
    const int components = tinygltf::GetNumComponentsInType(static_cast<std::uint32_t>(accessor.type));
    if (component_size <= 0 || components <= 0) {
      fail(where,
           index_path("accessors", a) + " has an unknown type or componentType (" + accessor_format(accessor) + ")");
    }
    KeyframeValues values;
    values.range = element_range(a, static_cast<std::uint64_t>(component_size) * static_cast<std::uint64_t>(components),
                                 "animation data");
    return values;
  }

  /// Poses the nodes: each animation at `time` clamped to its own [start, end], in file order, so that a later
  /// animation's value for a node's property replaces an earlier one's.
  void pose(double time) {
    // Skins (by index) that some node uses, for the warning that moving their joints deforms nothing here.
    std::vector<std::optional<std::size_t>> skin_user(model_.skins.size());
    for (std::size_t n = 0; n < model_.nodes.size(); ++n) {
      const int skin = model_.nodes[n].skin;
      if (skin >= 0 && static_cast<std::size_t>(skin) < skin_user.size() &&
          !skin_user[static_cast<std::size_t>(skin)]) {
        skin_user[static_cast<std::size_t>(skin)] = n;
      }
    }
    std::map<std::size_t, std::vector<std::size_t>> skins_of_joint;
    for (std::size_t s = 0; s < model_.skins.size(); ++s) {
      if (!skin_user[s]) continue;
      for (int joint : model_.skins[s].joints) {
        if (joint >= 0 && static_cast<std::size_t>(joint) < model_.nodes.size()) {
          std::vector<std::size_t>& skins = skins_of_joint[static_cast<std::size_t>(joint)];
          if (skins.empty() || skins.back() != s) skins.push_back(s);
        }
      }
    }

    for (std::size_t a = 0; a < animations_.size(); ++a) {
      const AnimationKeys& animation = animations_[a];
      const double t = std::clamp(time, animation.start, animation.end);
      for (const ChannelKeys& channel : animation.channels) {
        const std::string channel_name = index_path("channels", channel.index);
        if (channel.path == AnimatedPath::pointer) {
          warn_once(animation.label, channel_name +
                                         " animates through KHR_animation_pointer, which irvol does not support; "
                                         "ignored");
          continue;
        }
        if (!channel.node) continue;  // the spec: a channel without a target node is ignored
        const std::size_t n = *channel.node;
        const std::string node_name = index_path("nodes", n);
        if (channel.path == AnimatedPath::weights) {
          warn_once(animation.label, channel_name + " animates " + node_name +
                                         ".weights (morph targets), which irvol does not support; the mesh keeps "
                                         "its rest shape");
          continue;
        }
        if (model_.nodes[n].skin != -1) {
          warn_once(animation.label, channel_name + " animates " + node_name +
                                         ", which has a skin; skinning is not supported, so the channel is "
                                         "ignored and the mesh keeps its rest pose");
          continue;
        }
        const auto joint = skins_of_joint.find(n);
        if (joint != skins_of_joint.end()) {
          for (std::size_t s : joint->second) {
            warn_once(animation.label, "moves joints of " + index_path("skins", s) + ", the skin of " +
                                           index_path("nodes", *skin_user[s]) +
                                           "; skinning is not supported, so that mesh keeps its rest pose");
          }
        }
        const glm::dvec4 value = sample(animation.samplers[channel.sampler], channel, t);
        const std::string property = node_name + "." + path_name(channel.path);
        for (int c = 0; c < (channel.path == AnimatedPath::rotation ? 4 : 3); ++c) {
          if (!is_finite_and_sane(value[c])) {
            fail(index_path(index_path("animations", a) + ".channels", channel.index),
                 property + " at " + format_number(t) + " s is non-finite or absurd (magnitude above 1e12)");
          }
        }
        NodePose& pose = node_pose_[n];
        const auto slot = static_cast<std::size_t>(channel.path);  // translation, rotation, scale: 0, 1, 2
        const bool already = channel.path == AnimatedPath::translation ? pose.translation.has_value()
                             : channel.path == AnimatedPath::rotation  ? pose.rotation.has_value()
                                                                       : pose.scale.has_value();
        if (already) {
          warn_once(property, "animated by " + animations_[pose.by[slot]].label + " and by " + animation.label +
                                  "; the later in the file, " + index_path("animations", a) + ", is used");
        }
        pose.by[slot] = a;
        if (channel.path == AnimatedPath::translation) {
          pose.translation = glm::dvec3(value);
        } else if (channel.path == AnimatedPath::scale) {
          pose.scale = glm::dvec3(value);
        } else {
          const double length = glm::length(value);
          if (!(length > 0.0)) {
            fail(index_path(index_path("animations", a) + ".channels", channel.index),
                 property + " at " + format_number(t) + " s is a zero quaternion, which is no rotation");
          }
          glm::dquat q;
          q.x = value.x / length;
          q.y = value.y / length;
          q.z = value.z / length;
          q.w = value.w / length;
          pose.rotation = q;
        }
      }
    }
  }

  /// The channel's value at t (seconds): before the first keyframe the first value, after the last the last;
  /// in between STEP holds the last keyframe at or before t, LINEAR interpolates (slerp for rotations) and
  /// CUBICSPLINE follows the Hermite spline. Rotations come out unnormalized; pose() normalizes them.
  glm::dvec4 sample(const SamplerKeys& sampler, const ChannelKeys& channel, double t) const {
    const KeyframeTimes& times = sampler.times;
    const bool cubic = sampler.interpolation == Interpolation::cubic_spline;
    const bool rotation = channel.path == AnimatedPath::rotation;
    // Keyframe k's value; for CUBICSPLINE its in-tangent, value and out-tangent are elements 3k, 3k + 1, 3k + 2.
    auto value = [&](std::uint64_t k) {
      const glm::dvec4 v = channel.values.at(cubic ? 3 * k + 1 : k);
      return rotation && !cubic ? v / glm::length(v) : v;  // read_animations checked unit length within 1e-3
    };
    const std::uint64_t last = times.range.count - 1;
    if (t <= times.at(0)) return value(0);
    if (t >= times.at(last)) return value(last);
    const std::uint64_t k = times.interval(t);
    if (sampler.interpolation == Interpolation::step) return value(k);
    const double t0 = times.at(k);
    const double span = times.at(k + 1) - t0;
    const double s = (t - t0) / span;
    if (cubic) {
      const glm::dvec4 out_tangent = channel.values.at(3 * k + 2);
      const glm::dvec4 in_tangent = channel.values.at(3 * (k + 1));
      return hermite(value(k), out_tangent, value(k + 1), in_tangent, s, span);
    }
    if (rotation) return slerp_shorter_arc(value(k), value(k + 1), s);
    return value(k) + (value(k + 1) - value(k)) * s;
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
      // read_animations refuses a transform channel on a node with a matrix, so no pose applies here.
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
    // The node's own values are checked even where a pose replaces them: they are the file's rest pose.
    std::optional<glm::dvec3> translation;
    std::optional<glm::dquat> rotation;
    std::optional<glm::dvec3> scale;
    if (!node.translation.empty()) {
      check_values(node.translation, "translation", 3);
      translation = glm::dvec3(node.translation[0], node.translation[1], node.translation[2]);
    }
    if (!node.rotation.empty()) {
      check_values(node.rotation, "rotation", 4);
      glm::dquat q;
      q.x = node.rotation[0];
      q.y = node.rotation[1];
      q.z = node.rotation[2];
      q.w = node.rotation[3];
      const double length = glm::length(q);
      if (std::fabs(length - 1.0) > kUnitQuaternionTolerance) {
        fail(where + ".rotation", "is not a unit quaternion (length " + std::to_string(length) + ")");
      }
      rotation = q / length;
    }
    if (!node.scale.empty()) {
      check_values(node.scale, "scale", 3);
      scale = glm::dvec3(node.scale[0], node.scale[1], node.scale[2]);
    }
    const auto posed = node_pose_.find(index);
    if (posed != node_pose_.end()) {
      const NodePose& pose = posed->second;
      if (pose.translation) translation = pose.translation;
      if (pose.rotation) rotation = pose.rotation;
      if (pose.scale) scale = pose.scale;
    }
    glm::dmat4 transform(1.0);
    if (translation) transform[3] = glm::dvec4(*translation, 1.0);
    if (rotation) transform = transform * glm::mat4_cast(*rotation);
    if (scale) {
      transform = transform * glm::dmat4(glm::dvec4(scale->x, 0, 0, 0), glm::dvec4(0, scale->y, 0, 0),
                                         glm::dvec4(0, 0, scale->z, 0), glm::dvec4(0, 0, 0, 1));
    }
    return transform;
  }

  /// Adds node i's geometry and light with its world transform, then its children's. It recurses once per level
  /// (at most kMaxNodeDepth), so what it calls is kept out of line (noinline): its frame must stay small enough
  /// for 1024 levels under AddressSanitizer.
  void visit_node(std::size_t index, const glm::dmat4& parent, int depth, int parent_entry = -1) {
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
    const std::size_t entry = scene_.nodes.size();
    {
      SceneNode record;
      record.name = node.name.empty() ? "node " + std::to_string(index) : one_line(node.name, 80);
      record.parent = parent_entry;
      record.origin = glm::vec3(world[3]);
      record.first_vertex = scene_.positions.size();
      record.first_light = scene_.lights.size();
      scene_.nodes.push_back(record);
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
    scene_.nodes[entry].vertex_count = scene_.positions.size() - scene_.nodes[entry].first_vertex;
    scene_.nodes[entry].light_count = scene_.lights.size() - scene_.nodes[entry].first_light;

    for (std::size_t k = 0; k < node.children.size(); ++k) {
      const std::size_t child = checked_node_index(node.children[k], index_path(where + ".children", k));
      visit_node(child, world, depth + 1, static_cast<int>(entry));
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
        element_range(static_cast<std::size_t>(position_accessor), 3 * sizeof(float), nullptr);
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
      const ElementRange index_range =
          element_range(static_cast<std::size_t>(primitive.indices), index_size, "index data");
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
  /// the bufferView lies inside its buffer. Index and animation data (`packed_data` names which) must be
  /// tightly packed: the spec allows byteStride for vertex attributes only.
  ElementRange element_range(std::size_t a, std::uint64_t element_size, const char* packed_data) const {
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
      if (packed_data) {
        fail(view_where + ".byteStride", std::string("must not be defined for ") + packed_data + " (" + where + ")");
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
  const std::vector<AnimationJson>& animations_json_;
  std::vector<AnimationKeys> animations_;
  std::map<std::size_t, NodePose> node_pose_;  ///< the nodes an animation sets, when posing
  std::vector<NodeState> node_state_;
  std::vector<std::optional<std::uint32_t>> material_slots_;
  std::optional<std::uint32_t> default_slot_;
  std::set<std::string> warned_;
  bool warned_emissive_texture_ = false;
};

}  // namespace

namespace {

/// Runs `load` and turns whatever it throws but a SceneError into one naming the file: nothing in the loader should
/// throw anything else; if it does, callers still get the one documented type.
template <class Load>
auto with_scene_errors(const std::string& label, Load&& load) {
  try {
    return load();
  } catch (const SceneError&) {
    throw;
  } catch (const std::bad_alloc&) {
    throw SceneError(label + ": out of memory while loading");
  } catch (const std::exception& e) {
    throw SceneError(label + ": " + e.what());
  }
}

}  // namespace

Bounds gltf_animation_bounds(const std::filesystem::path& path, int samples) {
  if (samples < 2) throw UsageError("animation bounds: at least two samples");
  const std::string label = path.string();
  return with_scene_errors(label, [&] {
    Scene scene;
    scene.name = label;
    std::vector<AnimationJson> animations;
    const tinygltf::Model model = parse_model(path, label, scene, animations);
    SceneBuilder(label, model, scene, animations).build(std::nullopt);
    Bounds bounds = scene.bounds();
    if (scene.animations.empty()) return bounds;
    double start = scene.animations.front().start, end = scene.animations.front().end;
    for (const SceneAnimation& a : scene.animations) {
      start = std::min(start, a.start);
      end = std::max(end, a.end);
    }
    bounds = Bounds{};
    for (int k = 0; k < samples; ++k) {
      Scene posed;
      posed.name = label;
      const double t = start + (end - start) * static_cast<double>(k) / static_cast<double>(samples - 1);
      SceneBuilder(label, model, posed, animations).build(t);
      const Bounds b = posed.bounds();
      if (b.empty()) continue;
      bounds.add(b.lo);
      bounds.add(b.hi);
    }
    return bounds;
  });
}

Scene load_gltf(const std::filesystem::path& path, std::optional<double> time) {
  if (time && !std::isfinite(*time)) throw UsageError("the animation time must be a finite number of seconds");
  const std::string label = path.string();
  return with_scene_errors(label, [&] {
    Scene scene;
    scene.name = label;
    std::vector<AnimationJson> animations;
    const tinygltf::Model model = parse_model(path, label, scene, animations);
    SceneBuilder(label, model, scene, animations).build(time);
    const std::string facing = lights_facing_report(scene);
    if (!facing.empty()) scene.warnings.push_back(facing);
    return scene;
  });
}

}  // namespace irvol
