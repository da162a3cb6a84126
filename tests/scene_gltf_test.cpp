// Tests of load_gltf: the Khronos validator corpus (never crash; refuse what breaks the geometry irvol reads),
// the real Cornell box, and hand-made hostile files.
#include <gtest/gtest.h>

#include <algorithm>
#include <atomic>
#include <cmath>
#include <cstdint>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <functional>
#include <iostream>
#include <limits>
#include <map>
#include <optional>
#include <random>
#include <set>
#include <sstream>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "irvol/error.hpp"
#include "irvol/scene.hpp"
#include "animated_scene.hpp"
#include "test_support.hpp"

namespace {

namespace fs = std::filesystem;
using nlohmann::json;

// ---------------------------------------------------------------------------------------------------------------
// Helpers

using irvol::test::TempDir;

/// Little-endian binary data, built up field by field.
struct Bytes {
  std::string data;
  template <typename T>
  Bytes& add(T value) {
    char raw[sizeof(T)];
    std::memcpy(raw, &value, sizeof(T));
    data.append(raw, sizeof(T));
    return *this;
  }
  Bytes& pad4(char fill = '\0') {
    while (data.size() % 4 != 0) data.push_back(fill);
    return *this;
  }
};

/// Three float positions then three uint16 indices (padded to 44 bytes): the buffer of triangle_json().
std::string triangle_bin(const std::vector<float>& positions = {0, 0, 0, 1, 0, 0, 0, 1, 0},
                         const std::vector<std::uint16_t>& indices = {0, 1, 2}) {
  Bytes bytes;
  for (float p : positions) bytes.add(p);
  for (std::uint16_t i : indices) bytes.add(i);
  bytes.pad4();
  return bytes.data;
}

/// A valid one-triangle glTF: scene 0 holds node 0, which holds mesh 0 (POSITION accessor 0, indices 1).
json triangle_json(const std::string& buffer_uri = "tri.bin") {
  json gltf = {
      {"asset", {{"version", "2.0"}}},
      {"scene", 0},
      {"scenes", json::array({{{"nodes", {0}}}})},
      {"nodes", json::array({{{"mesh", 0}}})},
      {"meshes", json::array({{{"primitives", json::array({{{"attributes", {{"POSITION", 0}}}, {"indices", 1}}})}}})},
      {"accessors", json::array({{{"bufferView", 0}, {"componentType", 5126}, {"count", 3}, {"type", "VEC3"}},
                                 {{"bufferView", 1}, {"componentType", 5123}, {"count", 3}, {"type", "SCALAR"}}})},
      {"bufferViews", json::array({{{"buffer", 0}, {"byteOffset", 0}, {"byteLength", 36}},
                                   {{"buffer", 0}, {"byteOffset", 36}, {"byteLength", 6}}})},
      {"buffers", json::array({{{"byteLength", 44}}})},
  };
  if (!buffer_uri.empty()) gltf["buffers"][0]["uri"] = buffer_uri;
  return gltf;
}

/// Writes gltf as scene.gltf beside triangle_bin() as tri.bin and returns the .gltf path.
fs::path write_triangle_scene(const TempDir& dir, const json& gltf, const std::string& bin = triangle_bin()) {
  dir.write("tri.bin", bin);
  return dir.write("scene.gltf", gltf.dump());
}

/// A GLB container holding `json_text` and, if non-empty, `bin` as the BIN chunk.
std::string make_glb(std::string json_text, std::string bin) {
  while (json_text.size() % 4 != 0) json_text.push_back(' ');
  while (bin.size() % 4 != 0) bin.push_back('\0');
  const std::uint32_t total =
      static_cast<std::uint32_t>(12 + 8 + json_text.size() + (bin.empty() ? 0 : 8 + bin.size()));
  Bytes glb;
  glb.add(std::uint32_t{0x46546C67}).add(std::uint32_t{2}).add(total);
  glb.add(static_cast<std::uint32_t>(json_text.size())).add(std::uint32_t{0x4E4F534A});
  glb.data += json_text;
  if (!bin.empty()) {
    glb.add(static_cast<std::uint32_t>(bin.size())).add(std::uint32_t{0x004E4942});
    glb.data += bin;
  }
  return glb.data;
}

std::string base64(const std::string& bytes) {
  static const char* const alphabet = "ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";
  std::string out;
  std::size_t i = 0;
  for (; i + 2 < bytes.size(); i += 3) {
    const std::uint32_t v = std::uint32_t{static_cast<unsigned char>(bytes[i])} << 16 |
                            std::uint32_t{static_cast<unsigned char>(bytes[i + 1])} << 8 |
                            std::uint32_t{static_cast<unsigned char>(bytes[i + 2])};
    out += alphabet[v >> 18 & 63];
    out += alphabet[v >> 12 & 63];
    out += alphabet[v >> 6 & 63];
    out += alphabet[v & 63];
  }
  if (i < bytes.size()) {
    std::uint32_t v = std::uint32_t{static_cast<unsigned char>(bytes[i])} << 16;
    if (i + 1 < bytes.size()) v |= std::uint32_t{static_cast<unsigned char>(bytes[i + 1])} << 8;
    out += alphabet[v >> 18 & 63];
    out += alphabet[v >> 12 & 63];
    out += i + 1 < bytes.size() ? alphabet[v >> 6 & 63] : '=';
    out += '=';
  }
  return out;
}

/// The SceneError message load_gltf throws for `path`; fails the test if it loads or throws anything else.
std::string load_error(const fs::path& path) {
  try {
    irvol::load_gltf(path);
  } catch (const irvol::SceneError& e) {
    return e.what();
  } catch (const std::exception& e) {
    ADD_FAILURE() << path << ": threw a non-SceneError: " << e.what();
    return {};
  }
  ADD_FAILURE() << path << ": loaded, but should have been refused";
  return {};
}

bool contains(const std::string& text, const std::string& part) { return text.find(part) != std::string::npos; }

void expect_vec3_eq(const glm::vec3& actual, const glm::vec3& expected, float tolerance = 1e-5f) {
  EXPECT_NEAR(actual.x, expected.x, tolerance);
  EXPECT_NEAR(actual.y, expected.y, tolerance);
  EXPECT_NEAR(actual.z, expected.z, tolerance);
}

/// Positions of triangle t's three corners.
std::vector<glm::vec3> corners(const irvol::Scene& scene, std::size_t t) {
  return {scene.positions.at(scene.indices.at(3 * t)), scene.positions.at(scene.indices.at(3 * t + 1)),
          scene.positions.at(scene.indices.at(3 * t + 2))};
}

// ---------------------------------------------------------------------------------------------------------------
// The validator corpus

/// JSON pointers of what irvol reads from a glTF document, found independently of the loader: the default
/// scene's node trees, their meshes' triangle primitives (POSITION, indices, material base colour, emission and
/// doubleSided), the lights the nodes use, every animation, and the accessors, bufferViews and buffers behind
/// those.
struct ReadPointers {
  std::set<std::string> exact;        ///< objects whose own-level errors matter ("/nodes/3")
  std::set<std::string> subtree;      ///< properties read with everything below them ("/accessors/2")
  std::uint64_t triangles = 0;        ///< triangle count irvol should produce for a valid file
  bool geometry_data_absent = false;  ///< some read buffer of a .gltf has no uri, hence no data at all

  bool covers(const std::string& pointer) const {
    if (exact.count(pointer)) return true;
    for (const std::string& prefix : subtree) {
      if (pointer == prefix || (pointer.size() > prefix.size() && pointer.compare(0, prefix.size(), prefix) == 0 &&
                                pointer[prefix.size()] == '/')) {
        return true;
      }
    }
    return false;
  }
};

const json* member(const json& object, const char* key) {
  if (!object.is_object()) return nullptr;
  const auto it = object.find(key);
  return it == object.end() ? nullptr : &*it;
}

/// element `index` of array `object[key]`, or null.
const json* element(const json& object, const char* key, const json* index) {
  const json* array = member(object, key);
  if (!array || !array->is_array() || !index || !index->is_number_integer()) return nullptr;
  const auto i = index->get<std::int64_t>();
  if (i < 0 || static_cast<std::uint64_t>(i) >= array->size()) return nullptr;
  return &(*array)[static_cast<std::size_t>(i)];
}

std::uint64_t accessor_count(const json& gltf, const json* index) {
  const json* accessor = element(gltf, "accessors", index);
  const json* count = accessor ? member(*accessor, "count") : nullptr;
  return count && count->is_number_unsigned() ? count->get<std::uint64_t>() : 0;
}

ReadPointers pointers_read_by_irvol(const json& gltf, bool is_glb) {
  ReadPointers read;
  read.exact.insert("/asset");
  read.subtree.insert("/asset/version");
  read.subtree.insert("/scene");

  auto add_accessor = [&](const json* index) {
    if (!index || !index->is_number_integer()) return;
    read.subtree.insert("/accessors/" + index->dump());
    const json* accessor = element(gltf, "accessors", index);
    const json* view_index = accessor ? member(*accessor, "bufferView") : nullptr;
    if (!view_index || !view_index->is_number_integer()) return;
    read.subtree.insert("/bufferViews/" + view_index->dump());
    const json* view = element(gltf, "bufferViews", view_index);
    const json* buffer_index = view ? member(*view, "buffer") : nullptr;
    if (!buffer_index || !buffer_index->is_number_integer()) return;
    read.subtree.insert("/buffers/" + buffer_index->dump());
    const json* buffer = element(gltf, "buffers", buffer_index);
    if (buffer && !is_glb && !member(*buffer, "uri")) read.geometry_data_absent = true;
  };

  std::set<std::int64_t> visited;
  std::function<void(std::int64_t, int)> visit = [&](std::int64_t n, int depth) {
    const json index_value = n;
    const json* node = element(gltf, "nodes", &index_value);
    if (!node || !visited.insert(n).second || depth > 1024) return;
    const std::string at = "/nodes/" + std::to_string(n);
    read.exact.insert(at);
    for (const char* property : {"children", "mesh", "matrix", "translation", "rotation", "scale"}) {
      read.subtree.insert(at + "/" + property);
    }
    read.subtree.insert(at + "/extensions/KHR_lights_punctual");

    const json* mesh_index = member(*node, "mesh");
    if (const json* mesh = element(gltf, "meshes", mesh_index)) {
      const json* primitives = member(*mesh, "primitives");
      for (std::size_t p = 0; primitives && primitives->is_array() && p < primitives->size(); ++p) {
        const json& primitive = (*primitives)[p];
        const json* mode = member(primitive, "mode");
        const json* attributes = member(primitive, "attributes");
        const json* position = attributes ? member(*attributes, "POSITION") : nullptr;
        if ((mode && (!mode->is_number_integer() || mode->get<std::int64_t>() != 4)) || !position) continue;
        const std::string prim = "/meshes/" + mesh_index->dump() + "/primitives/" + std::to_string(p);
        read.exact.insert(prim);
        for (const char* property : {"attributes/POSITION", "indices", "mode", "material"}) {
          read.subtree.insert(prim + "/" + property);
        }
        add_accessor(position);
        const json* indices = member(primitive, "indices");
        add_accessor(indices);
        read.triangles += (indices ? accessor_count(gltf, indices) : accessor_count(gltf, position)) / 3;
        if (const json* material = member(primitive, "material"); material && material->is_number_integer()) {
          const std::string at_material = "/materials/" + material->dump();
          for (const char* property : {"/pbrMetallicRoughness/baseColorFactor", "/emissiveFactor", "/doubleSided",
                                       "/extensions/KHR_materials_emissive_strength"}) {
            read.subtree.insert(at_material + property);
          }
        }
      }
    }
    const json* extensions = member(*node, "extensions");
    const json* reference = extensions ? member(*extensions, "KHR_lights_punctual") : nullptr;
    const json* light_index = reference ? member(*reference, "light") : nullptr;
    const json* root_extensions = member(gltf, "extensions");
    const json* lights_ext = root_extensions ? member(*root_extensions, "KHR_lights_punctual") : nullptr;
    if (lights_ext && element(*lights_ext, "lights", light_index)) {
      read.subtree.insert("/extensions/KHR_lights_punctual/lights/" + light_index->dump());
    }
    if (const json* children = member(*node, "children"); children && children->is_array()) {
      for (const json& child : *children) {
        if (child.is_number_integer()) visit(child.get<std::int64_t>(), depth + 1);
      }
    }
  };

  // Every animation is checked, whatever nodes it targets.
  if (const json* animations = member(gltf, "animations"); animations && animations->is_array()) {
    read.subtree.insert("/animations");
    for (const json& animation : *animations) {
      const json* samplers = member(animation, "samplers");
      for (std::size_t s = 0; samplers && samplers->is_array() && s < samplers->size(); ++s) {
        add_accessor(member((*samplers)[s], "input"));
        add_accessor(member((*samplers)[s], "output"));
      }
    }
  }

  const json* scenes = member(gltf, "scenes");
  const json* scene_index = member(gltf, "scene");
  if ((scenes && scenes->is_array() && !scenes->empty()) || scene_index) {
    const json zero = 0;
    const json* chosen = scene_index ? scene_index : &zero;
    if (const json* scene = element(gltf, "scenes", chosen)) {
      read.subtree.insert("/scenes/" + chosen->dump() + "/nodes");
      if (const json* roots = member(*scene, "nodes"); roots && roots->is_array()) {
        for (const json& root : *roots) {
          if (root.is_number_integer()) visit(root.get<std::int64_t>(), 0);
        }
      }
    }
  } else if (const json* nodes = member(gltf, "nodes"); nodes && nodes->is_array()) {
    std::set<std::int64_t> children;
    for (const json& node : *nodes) {
      const json* list = member(node, "children");
      for (std::size_t k = 0; list && list->is_array() && k < list->size(); ++k) {
        if ((*list)[k].is_number_integer()) children.insert((*list)[k].get<std::int64_t>());
      }
    }
    for (std::size_t n = 0; n < nodes->size(); ++n) {
      if (!children.count(static_cast<std::int64_t>(n))) visit(static_cast<std::int64_t>(n), 0);
    }
    // Nodes that only hang in a cycle are reached by nothing; irvol reports them.
    for (std::size_t n = 0; n < nodes->size(); ++n) {
      const std::string at = "/nodes/" + std::to_string(n);
      if (!visited.count(static_cast<std::int64_t>(n))) read.exact.insert(at);
    }
  }
  return read;
}

/// Validator error codes that do not concern what irvol reads even when their pointer is something it
/// reads; every other error under a read pointer must make load_gltf refuse the file.
const std::map<std::string, std::string>& codes_irvol_does_not_depend_on() {
  static const std::map<std::string, std::string> codes = {
      {"ACCESSOR_MIN_MISMATCH", "accessor min/max are never read"},
      {"ACCESSOR_MAX_MISMATCH", "accessor min/max are never read"},
      {"ACCESSOR_ELEMENT_OUT_OF_MIN_BOUND", "accessor min/max are never read"},
      {"ACCESSOR_ELEMENT_OUT_OF_MAX_BOUND", "accessor min/max are never read"},
      {"MESH_PRIMITIVE_POSITION_ACCESSOR_WITHOUT_BOUNDS", "accessor min/max are never read"},
      {"ACCESSOR_OFFSET_ALIGNMENT", "elements are copied byte-wise, so alignment cannot cause a bad read"},
      {"ACCESSOR_TOTAL_OFFSET_ALIGNMENT", "elements are copied byte-wise, so alignment cannot cause a bad read"},
      {"MESH_PRIMITIVE_ACCESSOR_UNALIGNED", "elements are copied byte-wise, so alignment cannot cause a bad read"},
      {"ACCESSOR_NORMALIZED_INVALID", "'normalized' has no meaning for the FLOAT positions irvol accepts"},
      {"BUFFER_VIEW_TARGET_OVERRIDE", "bufferView.target is only a GPU binding hint"},
      {"SCENE_NON_ROOT_NODE", "the node is still reached once, with a well-defined transform"},
      {"NODE_MATRIX_TRS", "tinygltf drops translation/rotation/scale when a matrix is present; irvol uses the matrix"},
      {"NODE_SKIN_WITH_NON_SKINNED_MESH", "skins are not read"},
      {"MESH_PRIMITIVE_TOO_FEW_TEXCOORDS", "textures are not read"},
      {"EMPTY_ENTITY", "an empty array (of children, scene nodes, ...) holds nothing to read"},
      {"MESH_PRIMITIVES_UNEQUAL_TARGETS_COUNT", "morph targets are not read"},
      {"ANIMATION_CHANNEL_TARGET_NODE_WEIGHTS_NO_MORPHS", "weights channels are never applied (a warning says so)"},
      {"ANIMATION_SAMPLER_INPUT_ACCESSOR_WITHOUT_BOUNDS", "accessor min/max are never read"},
      // Index 255 (or 65535) is forbidden only because GPUs may treat it as primitive restart; irvol checks
      // it against the vertex count like any other index, so the triangle is well-defined.
      {"ACCESSOR_INDEX_PRIMITIVE_RESTART", "the index is still range-checked against the vertex count"},
  };
  return codes;
}

/// Whole-file errors (no pointer) after which no glTF content can be read at all.
const std::set<std::string>& unreadable_container_codes() {
  static const std::set<std::string> codes = {
      "INVALID_JSON",
      "GLB_INVALID_MAGIC",
      "GLB_INVALID_VERSION",
      "GLB_LENGTH_TOO_SMALL",
      "GLB_CHUNK_TOO_BIG",
      "GLB_EMPTY_CHUNK",
      "GLB_UNEXPECTED_END_OF_HEADER",
      "GLB_UNEXPECTED_END_OF_CHUNK_HEADER",
      "GLB_UNEXPECTED_END_OF_CHUNK_DATA",
      "GLB_UNEXPECTED_FIRST_CHUNK",
  };
  return codes;
}

std::string read_all(const fs::path& path) {
  std::ifstream in(path, std::ios::binary);
  std::ostringstream text;
  text << in.rdbuf();
  return text.str();
}

/// The JSON document of a .gltf or .glb file, or null when it cannot be parsed.
json parse_document(const fs::path& path) {
  const std::string bytes = read_all(path);
  std::string text = bytes;
  if (bytes.size() >= 20 && bytes.compare(0, 4, "glTF") == 0) {
    std::uint32_t length = 0;
    std::memcpy(&length, bytes.data() + 12, 4);
    if (20 + std::uint64_t{length} > bytes.size()) return nullptr;
    text = bytes.substr(20, length);
  }
  return json::parse(text, nullptr, /*allow_exceptions=*/false);
}

/// Whether the JSON text (of a .gltf, or in a .glb's JSON chunk) begins with a UTF-8 byte order mark.
bool starts_with_bom(const fs::path& path) {
  const std::string bytes = read_all(path);
  const std::size_t json_start = bytes.compare(0, 4, "glTF") == 0 ? 20 : 0;
  return bytes.size() >= json_start + 3 && bytes.compare(json_start, 3, "\xEF\xBB\xBF") == 0;
}

/// Every .gltf and .glb file of the corpus, sorted; empty when the corpus is missing.
std::vector<fs::path> corpus_files(const fs::path& corpus) {
  std::vector<fs::path> files;
  if (!fs::is_directory(corpus)) return files;
  for (const auto& entry : fs::recursive_directory_iterator(corpus)) {
    const std::string extension = entry.path().extension().string();
    if (entry.is_regular_file() && (extension == ".gltf" || extension == ".glb")) files.push_back(entry.path());
  }
  std::sort(files.begin(), files.end());
  return files;
}

fs::path corpus_dir() { return fs::path(irvol::test::shared_dir()) / "data" / "gltf-validator"; }

/// The validator errors that, by the rule, demand that irvol refuse `file`: errors under a pointer irvol
/// reads (and for which `applies` holds) unless their code is one irvol does not depend on, and whole-file
/// errors that leave nothing readable.
std::vector<std::string> refusal_reasons(const json& issues, const ReadPointers& read, const fs::path& file,
                                         const std::function<bool(const std::string&)>& applies) {
  std::vector<std::string> reasons;
  for (const json& message : issues.at("messages")) {
    if (message.at("severity").get<int>() != 0) continue;
    const std::string code = message.at("code").get<std::string>();
    const std::string pointer = message.value("pointer", "");
    if (!applies(pointer)) continue;
    if (pointer.empty() || pointer == "/") {
      // RFC 8259 lets parsers ignore a leading byte order mark, so such a file still reads unambiguously.
      if (code == "INVALID_JSON" && starts_with_bom(file)) continue;
      if (unreadable_container_codes().count(code)) reasons.push_back(code);
    } else if (read.covers(pointer) && !codes_irvol_does_not_depend_on().count(code)) {
      reasons.push_back(code + " at " + pointer);
    }
  }
  return reasons;
}

struct LoadOutcome {
  bool loaded = false;
  bool threw_other = false;  ///< threw something other than SceneError (a defect)
  std::string error;
  std::size_t triangles = 0;
};

LoadOutcome try_load(const fs::path& file, std::optional<double> time = std::nullopt) {
  LoadOutcome outcome;
  try {
    outcome.triangles = irvol::load_gltf(file, time).triangle_count();
    outcome.loaded = true;
  } catch (const irvol::SceneError& e) {
    outcome.error = e.what();
  } catch (const std::exception& e) {
    outcome.threw_other = true;
    outcome.error = e.what();
  }
  return outcome;
}

TEST(GltfCorpus, EveryFileLoadsOrIsRefusedAndGeometryErrorsAreRefused) {
  const fs::path corpus = corpus_dir();
  const std::vector<fs::path> files = corpus_files(corpus);
  if (files.empty()) GTEST_SKIP() << "validator corpus missing: " << corpus;
  ASSERT_GT(files.size(), 150u) << "the corpus looks incomplete";

  int loaded = 0, refused = 0, must_refuse = 0, valid = 0, valid_with_triangles = 0, invalid_loaded = 0, animated = 0;
  std::vector<std::string> valid_refused, invalid_loaded_codes;
  for (const fs::path& file : files) {
    const fs::path report_path = file.string() + ".report.json";
    ASSERT_TRUE(fs::exists(report_path)) << report_path;
    const json issues = json::parse(read_all(report_path)).at("issues");
    const json document = parse_document(file);
    const ReadPointers read =
        document.is_object() ? pointers_read_by_irvol(document, file.extension() == ".glb") : ReadPointers{};
    const std::vector<std::string> reasons =
        refusal_reasons(issues, read, file, [](const std::string&) { return true; });

    const LoadOutcome outcome = try_load(file);
    if (outcome.threw_other) {
      ADD_FAILURE() << file << ": threw a non-SceneError: " << outcome.error;
      continue;
    }
    // Posed at a time, a file is checked the same way; only posing itself could refuse more (an animated
    // value out of range), which a valid file, or one without animations, cannot give.
    const LoadOutcome posed = try_load(file, 0.5);
    EXPECT_FALSE(posed.threw_other) << file << " posed at 0.5 s: threw a non-SceneError: " << posed.error;
    const bool has_animations = document.is_object() && member(document, "animations");
    animated += has_animations ? 1 : 0;
    if (!has_animations || issues.at("numErrors").get<int>() == 0) {
      EXPECT_EQ(posed.loaded, outcome.loaded) << file << " posed at 0.5 s: " << posed.error;
      EXPECT_EQ(posed.error, outcome.error) << file;
      EXPECT_EQ(posed.triangles, outcome.triangles) << file;
    }
    (outcome.loaded ? loaded : refused) += 1;
    if (!outcome.loaded) {
      EXPECT_TRUE(contains(outcome.error, file.string())) << "message does not name the file: " << outcome.error;
    }
    if (!reasons.empty()) {
      ++must_refuse;
      EXPECT_FALSE(outcome.loaded) << file
                                   << " loaded, but its report has errors in what irvol reads: " << reasons.front();
    }
    const std::string name = file.lexically_relative(corpus).string();
    if (issues.at("numErrors").get<int>() == 0) {
      ++valid;
      // A .gltf buffer without uri has no data anywhere (the validator treats it as a placeholder), so
      // geometry stored in one cannot be loaded by anyone: such files are not held to "must load".
      if (read.triangles > 0 && !read.geometry_data_absent) {
        ++valid_with_triangles;
        EXPECT_TRUE(outcome.loaded) << file << " is valid, with triangles, but was refused: " << outcome.error;
      }
      if (outcome.loaded) {
        EXPECT_EQ(outcome.triangles, read.triangles) << file;
      } else {
        valid_refused.push_back(name + ": " + outcome.error.substr(file.string().size() + 2));
      }
    } else if (outcome.loaded) {
      ++invalid_loaded;
      const json& first = issues.at("messages").at(0);
      invalid_loaded_codes.push_back(name + ": " + first.value("code", "") + " " + first.value("pointer", ""));
    }
  }
  std::cout << "[ corpus   ] " << files.size() << " files: " << loaded << " loaded, " << refused << " refused; "
            << must_refuse << " have validator errors in what irvol reads and must be refused; " << valid << " valid ("
            << valid_with_triangles << " with loadable triangles in the scene); " << invalid_loaded
            << " invalid files loaded (their errors concern nothing irvol reads); " << animated
            << " with animations, each also loaded posed at 0.5 s\n";
  for (const std::string& line : valid_refused) std::cout << "[ corpus   ] valid, but refused: " << line << "\n";
  if (std::getenv("IRVOL_CORPUS_VERBOSE")) {
    for (const std::string& line : invalid_loaded_codes) std::cout << "[ corpus   ] invalid, loaded: " << line << "\n";
  }
  testing::Test::RecordProperty("corpus_loaded", loaded);
  testing::Test::RecordProperty("corpus_refused", refused);
  testing::Test::RecordProperty("corpus_must_refuse", must_refuse);
  // The rule itself must have teeth on this corpus, and the corpus must hold loadable valid geometry.
  EXPECT_GE(must_refuse, 30);
  EXPECT_GE(valid_with_triangles, 3);
}

/// Valid files that irvol refuses anyway once their meshes are in a scene, and why.
const std::map<std::string, std::string>& valid_files_irvol_refuses() {
  static const std::map<std::string, std::string> files = {
      {"base/mesh/valid.gltf", "tinygltf 2.7 itself refuses an indices accessor without bufferView (all zeros)"},
  };
  return files;
}

// Most corpus meshes hang in no node, so the test above never reaches their (broken) data. Here every
// mesh of every .gltf is placed in a fresh default scene, one node each, and the same rule applies to the
// errors under /meshes, /accessors, /bufferViews, /buffers and /materials.
TEST(GltfCorpus, EveryMeshPlacedInASceneObeysTheSameRule) {
  const fs::path corpus = corpus_dir();
  const std::vector<fs::path> files = corpus_files(corpus);
  if (files.empty()) GTEST_SKIP() << "validator corpus missing: " << corpus;

  auto concerns_meshes = [](const std::string& pointer) {
    for (const char* prefix : {"/meshes/", "/accessors/", "/bufferViews/", "/buffers/", "/materials/"}) {
      if (pointer.compare(0, std::strlen(prefix), prefix) == 0) return true;
    }
    return false;
  };
  int files_with_meshes = 0, loaded = 0, must_refuse = 0, valid_loaded = 0;
  for (const fs::path& file : files) {
    if (file.extension() != ".gltf") continue;
    json document = parse_document(file);
    const json* meshes = document.is_object() ? member(document, "meshes") : nullptr;
    if (!meshes || !meshes->is_array() || meshes->empty()) continue;
    ++files_with_meshes;

    json& nodes = document["nodes"];
    if (!nodes.is_array()) nodes = json::array();
    json scene_nodes = json::array();
    for (std::size_t m = 0; m < meshes->size(); ++m) {
      scene_nodes.push_back(nodes.size());
      nodes.push_back({{"mesh", m}});
    }
    json& scenes = document["scenes"];
    if (!scenes.is_array()) scenes = json::array();
    document["scene"] = scenes.size();
    scenes.push_back({{"nodes", scene_nodes}});

    // The copy needs the original's external buffers beside it.
    TempDir dir;
    for (const auto& sibling : fs::directory_iterator(file.parent_path())) {
      if (sibling.path().extension() == ".bin") {
        fs::copy_file(sibling.path(), dir.path() / sibling.path().filename());
      }
    }
    const fs::path copy = dir.write(file.filename().string(), document.dump());

    const json issues = json::parse(read_all(file.string() + ".report.json")).at("issues");
    const ReadPointers read = pointers_read_by_irvol(document, false);
    const std::vector<std::string> reasons = refusal_reasons(issues, read, file, concerns_meshes);
    const LoadOutcome outcome = try_load(copy);
    EXPECT_FALSE(outcome.threw_other) << file << ": threw a non-SceneError: " << outcome.error;
    if (outcome.loaded) ++loaded;
    if (std::getenv("IRVOL_CORPUS_VERBOSE")) {
      std::cout << "[ corpus   ] in a scene: " << file.lexically_relative(corpus).string() << ": "
                << (outcome.loaded ? "loaded" : outcome.error.substr(copy.string().size() + 2))
                << (reasons.empty() ? "" : "  [must refuse: " + reasons.front() + "]") << "\n";
    }
    if (!reasons.empty()) {
      ++must_refuse;
      EXPECT_FALSE(outcome.loaded) << file << " with its meshes in a scene loaded, but its report has "
                                   << reasons.front();
    }
    const auto exemption = valid_files_irvol_refuses().find(file.lexically_relative(corpus).generic_string());
    if (issues.at("numErrors").get<int>() == 0 && read.triangles > 0 && !read.geometry_data_absent &&
        exemption == valid_files_irvol_refuses().end()) {
      EXPECT_TRUE(outcome.loaded) << file << " is valid but with its meshes in a scene was refused: " << outcome.error;
      if (outcome.loaded) {
        ++valid_loaded;
        EXPECT_EQ(outcome.triangles, read.triangles) << file;
      }
    }
  }
  std::cout << "[ corpus   ] meshes placed in a scene: " << files_with_meshes << " files, " << loaded << " loaded, "
            << must_refuse << " must be refused; " << valid_loaded
            << " valid ones loaded with the expected triangles\n";
  EXPECT_GE(must_refuse, 7);
  EXPECT_GE(valid_loaded, 6);
}

// The corpus's animated files that its reports call valid keep their buffers elsewhere (no uri), so neither load
// as they are; here each such buffer is filled with zeros, and the file must load both at rest and posed.
TEST(GltfCorpus, ValidAnimatedFilesLoadPosedOnceTheirBuffersAreFilledIn) {
  const fs::path corpus = corpus_dir();
  const std::vector<fs::path> files = corpus_files(corpus);
  if (files.empty()) GTEST_SKIP() << "validator corpus missing: " << corpus;
  int checked = 0;
  for (const fs::path& file : files) {
    if (file.extension() != ".gltf") continue;
    json document = parse_document(file);
    if (!document.is_object() || !member(document, "animations")) continue;
    const json issues = json::parse(read_all(file.string() + ".report.json")).at("issues");
    if (issues.at("numErrors").get<int>() != 0) continue;
    for (json& buffer : document["buffers"]) {
      if (!member(buffer, "uri")) {
        buffer["uri"] = "data:application/octet-stream;base64," +
                        base64(std::string(buffer.at("byteLength").get<std::size_t>(), '\0'));
      }
    }
    TempDir dir;
    const fs::path copy = dir.write(file.filename().string(), document.dump());
    const LoadOutcome rest = try_load(copy);
    const LoadOutcome posed = try_load(copy, 0.5);
    EXPECT_TRUE(rest.loaded) << file << ": " << rest.error;
    EXPECT_TRUE(posed.loaded) << file << " posed at 0.5 s: " << posed.error;
    EXPECT_EQ(posed.triangles, rest.triangles) << file;
    ++checked;
  }
  std::cout << "[ corpus   ] " << checked << " valid animated files loaded at rest and posed\n";
  EXPECT_GE(checked, 2);
}

// ---------------------------------------------------------------------------------------------------------------
// The real Cornell box

TEST(GltfCornellBox, LoadsWithExactTrianglesBoundsAndMaterials) {
  const fs::path file = fs::path(irvol::test::shared_dir()) / "data" / "scenes" / "bevy-cornell-box" / "CornellBox.glb";
  if (!fs::exists(file)) GTEST_SKIP() << "scene missing: " << file;
  const irvol::Scene scene = irvol::load_gltf(file);

  // Counted from the file's own accessors: 6 + 36 + 36 + 18 + 6 + 6 indices.
  EXPECT_EQ(scene.triangle_count(), 36u);
  ASSERT_EQ(scene.triangle_material.size(), 36u);
  EXPECT_TRUE(scene.lights.empty());

  // The box in millimetres, turned 180 degrees about +Y: x and z run negative from the origin.
  const irvol::Bounds bounds = scene.bounds();
  expect_vec3_eq(bounds.lo, {-556.0f, 0.0f, -559.2f}, 0.01f);
  expect_vec3_eq(bounds.hi, {0.0f, 548.8f, 0.0f}, 0.01f);

  std::map<std::string, int> triangles_per_material;
  for (std::uint32_t m : scene.triangle_material) triangles_per_material[scene.materials.at(m).name] += 1;
  const std::map<std::string, int> expected = {{"Emitter_Light_temp", 2},
                                               {"box.Material", 24},
                                               {"cbox.Material.002", 6},
                                               {"cbox.red.002", 2},
                                               {"cbox.green.002", 2}};
  EXPECT_EQ(triangles_per_material, expected);
  for (const irvol::Material& material : scene.materials) {
    if (material.name == "cbox.red.002") expect_vec3_eq(material.base_color, {0.5f, 0.0f, 0.0f});
    if (material.name == "cbox.green.002") expect_vec3_eq(material.base_color, {0.0f, 0.5f, 0.0f});
    if (material.name == "cbox.Material.002") expect_vec3_eq(material.base_color, {0.4f, 0.4f, 0.4f});
  }
  EXPECT_EQ(scene.materials.size(), 5u) << "every primitive has a material, so no default one is needed";
  for (const irvol::Material& material : scene.materials) {
    EXPECT_TRUE(material.double_sided) << material.name;
    // emissiveFactor 1 times KHR_materials_emissive_strength 100; nothing else emits.
    expect_vec3_eq(material.emission, glm::vec3(material.name == "Emitter_Light_temp" ? 100.0f : 0.0f));
  }
}

// ---------------------------------------------------------------------------------------------------------------
// Hand-made files

TEST(GltfFiles, ValidTriangleLoadsWithDefaultMaterial) {
  TempDir dir;
  const irvol::Scene scene = irvol::load_gltf(write_triangle_scene(dir, triangle_json()));
  ASSERT_EQ(scene.triangle_count(), 1u);
  const auto c = corners(scene, 0);
  expect_vec3_eq(c[0], {0, 0, 0});
  expect_vec3_eq(c[1], {1, 0, 0});
  expect_vec3_eq(c[2], {0, 1, 0});
  ASSERT_EQ(scene.materials.size(), 1u);
  EXPECT_EQ(scene.materials[0].name, "default");
  expect_vec3_eq(scene.materials[0].base_color, {1, 1, 1});
  EXPECT_EQ(scene.triangle_material, std::vector<std::uint32_t>{0});
  EXPECT_TRUE(scene.warnings.empty());
}

TEST(GltfFiles, DataUriBufferLoads) {
  TempDir dir;
  json gltf =
      triangle_json("data:application/octet-stream;base64," + base64(triangle_bin({2, 0, 0, 3, 0, 0, 2, 5, 0})));
  const irvol::Scene scene = irvol::load_gltf(dir.write("embedded.gltf", gltf.dump()));
  ASSERT_EQ(scene.triangle_count(), 1u);
  const auto c = corners(scene, 0);
  expect_vec3_eq(c[0], {2, 0, 0});
  expect_vec3_eq(c[1], {3, 0, 0});
  expect_vec3_eq(c[2], {2, 5, 0});
}

TEST(GltfFiles, GlbLoadsByExtensionOrMagicAndEveryTruncationIsRefused) {
  TempDir dir;
  const std::string glb = make_glb(triangle_json("").dump(), triangle_bin({0, 0, 0, 4, 0, 0, 0, 4, 0}));
  for (const char* name : {"box.glb", "BOX.GLB", "misnamed.gltf"}) {
    const irvol::Scene scene = irvol::load_gltf(dir.write(name, glb));
    ASSERT_EQ(scene.triangle_count(), 1u) << name;
    expect_vec3_eq(corners(scene, 0)[1], {4, 0, 0});
  }
  for (std::size_t length = 0; length < glb.size(); ++length) {
    const fs::path file = dir.write("cut.glb", glb.substr(0, length));
    const std::string error = load_error(file);
    EXPECT_TRUE(contains(error, "cut.glb")) << "length " << length << ": " << error;
  }
}

TEST(GltfFiles, GlbWhoseBinChunkHeaderOverrunsTheDeclaredLengthIsRefused) {
  TempDir dir;
  std::string glb = make_glb(triangle_json("").dump(), triangle_bin());
  // Shrink the declared length by 8: tinygltf 2.7 alone would accept this and read 8 bytes past it.
  std::uint32_t declared = 0;
  std::memcpy(&declared, glb.data() + 8, 4);
  declared -= 8;
  std::memcpy(glb.data() + 8, &declared, 4);
  glb.resize(declared);
  EXPECT_TRUE(contains(load_error(dir.write("short.glb", glb)), "exceeds the declared length"));
}

TEST(GltfFiles, JsonThatIsNotGltfIsRefused) {
  TempDir dir;
  int n = 0;
  for (const char* text :
       {"[]", "{\"foo\":1}", "", "{", "null", "42", "\"glTF\"", "{\"asset\":{\"version\":\"1.0\"}}"}) {
    const std::string name = "notgltf" + std::to_string(n++) + ".gltf";
    const std::string error = load_error(dir.write(name, text));
    EXPECT_TRUE(contains(error, name)) << text << ": " << error;
  }
}

TEST(GltfFiles, AccessorCountExceedingItsBufferViewIsRefused) {
  TempDir dir;
  json gltf = triangle_json();
  gltf["accessors"][0]["count"] = 100000;
  const std::string error = load_error(write_triangle_scene(dir, gltf));
  EXPECT_TRUE(contains(error, "scene.gltf")) << error;
  EXPECT_TRUE(contains(error, "accessors[0]")) << error;
  EXPECT_TRUE(contains(error, "count 100000 x 12 bytes")) << error;
  EXPECT_TRUE(contains(error, "bufferView 0 (36 bytes)")) << error;
}

TEST(GltfFiles, AccessorByteOffsetPastItsBufferViewIsRefused) {
  TempDir dir;
  json gltf = triangle_json();
  gltf["accessors"][1]["byteOffset"] = 2;  // 2 + 3 x 2 = 8 > 6
  const std::string error = load_error(write_triangle_scene(dir, gltf));
  EXPECT_TRUE(contains(error, "accessors[1]")) << error;
}

TEST(GltfFiles, IndexOutOfRangeIsRefused) {
  TempDir dir;
  const std::string error =
      load_error(write_triangle_scene(dir, triangle_json(), triangle_bin({0, 0, 0, 1, 0, 0, 0, 1, 0}, {0, 1, 7})));
  EXPECT_TRUE(contains(error, "meshes[0].primitives[0].indices")) << error;
  EXPECT_TRUE(contains(error, "vertex 7")) << error;
}

TEST(GltfFiles, BufferViewPastBufferEndIsRefused) {
  TempDir dir;
  json gltf = triangle_json();
  gltf["bufferViews"][1]["byteLength"] = 1000;
  const std::string error = load_error(write_triangle_scene(dir, gltf));
  EXPECT_TRUE(contains(error, "bufferViews[1]")) << error;
  EXPECT_TRUE(contains(error, "exceeds buffer 0 (44 bytes)")) << error;
}

TEST(GltfFiles, HugeCountsAreRefusedWithoutOverflow) {
  TempDir dir;
  const std::uint64_t two_to_32 = std::uint64_t{1} << 32;
  const std::uint64_t two_to_62 = std::uint64_t{1} << 62;
  for (const std::uint64_t count : {two_to_32 - 1, two_to_32, two_to_32 + 3, two_to_62, ~std::uint64_t{0}}) {
    for (const int accessor : {0, 1}) {
      json gltf = triangle_json();
      gltf["accessors"][accessor]["count"] = count;
      const std::string error = load_error(write_triangle_scene(dir, gltf));
      EXPECT_TRUE(contains(error, "accessors[" + std::to_string(accessor) + "]")) << count << ": " << error;
    }
  }
  // 2^62 x 12 bytes does not fit in 64 bits: that must be noticed, not wrapped around.
  json gltf = triangle_json();
  gltf["accessors"][0]["count"] = two_to_62;
  EXPECT_TRUE(contains(load_error(write_triangle_scene(dir, gltf)), "overflows")) << "2^62 positions";
}

TEST(GltfFiles, NonFinitePositionsAreRefused) {
  TempDir dir;
  const float nan = std::numeric_limits<float>::quiet_NaN();
  const float inf = std::numeric_limits<float>::infinity();
  EXPECT_TRUE(
      contains(load_error(write_triangle_scene(dir, triangle_json(), triangle_bin({0, 0, 0, nan, 0, 0, 0, 1, 0}))),
               "element 1 is not finite"));
  EXPECT_TRUE(
      contains(load_error(write_triangle_scene(dir, triangle_json(), triangle_bin({0, 0, 0, 1, 0, 0, 0, -inf, 0}))),
               "element 2 is not finite"));
  // Finite in the file but beyond float range once scaled.
  json gltf = triangle_json();
  gltf["nodes"][0]["scale"] = {1e11, 1e11, 1e11};
  EXPECT_TRUE(contains(load_error(write_triangle_scene(dir, gltf, triangle_bin({0, 0, 0, 1e30f, 0, 0, 0, 1, 0}))),
                       "not finite after the node transform"));
}

TEST(GltfFiles, AbsurdOrMalformedTransformsAreRefused) {
  TempDir dir;
  const std::vector<std::pair<std::string, json>> cases = {
      {"translation", {1e300, 0, 0}},
      {"translation", {1, 2}},
      {"scale", {1, 1, 1e20}},
      {"rotation", {0, 0, 0, 2}},
      {"rotation", {0, 0, 0}},
      {"matrix", json::array({1, 0, 0})},
      {"matrix", {1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1}},
  };
  for (const auto& [property, value] : cases) {
    json gltf = triangle_json();
    gltf["nodes"][0][property] = value;
    const std::string error = load_error(write_triangle_scene(dir, gltf));
    EXPECT_TRUE(contains(error, "nodes[0]." + property)) << value << ": " << error;
  }
}

TEST(GltfFiles, EscapingBufferUriIsRefused) {
  TempDir dir;
  const fs::path file = write_triangle_scene(dir, triangle_json("../../etc/passwd"));
  const std::string error = load_error(file);
  EXPECT_TRUE(contains(error, "buffers[0]")) << error;
  EXPECT_TRUE(contains(error, "'../../etc/passwd'")) << error;
  EXPECT_TRUE(contains(error, "outside the scene directory")) << error;

  // Percent-encoding is decoded before the check, and an absolute path is taken relative to the directory.
  EXPECT_TRUE(contains(load_error(write_triangle_scene(dir, triangle_json("..%2F..%2Fetc%2Fpasswd"))),
                       "outside the scene directory"));
  EXPECT_TRUE(contains(load_error(write_triangle_scene(dir, triangle_json("/etc/passwd"))), "buffers[0]"));

  // A sibling directory's file is outside too, even though it exists.
  TempDir other;
  other.write("tri.bin", triangle_bin());
  const std::string sibling = "../" + other.path().filename().string() + "/tri.bin";
  EXPECT_TRUE(contains(load_error(write_triangle_scene(dir, triangle_json(sibling))), "outside the scene directory"));

  // A symbolic link inside the directory that points outside it is refused as well.
  std::error_code ec;
  fs::create_symlink(other.path() / "tri.bin", dir.path() / "link.bin", ec);
  if (!ec) {
    EXPECT_TRUE(
        contains(load_error(write_triangle_scene(dir, triangle_json("link.bin"))), "outside the scene directory"));
  }
}

TEST(GltfFiles, BufferInSubdirectoryLoads) {
  TempDir dir;
  dir.write("data/tri.bin", triangle_bin());
  const irvol::Scene scene = irvol::load_gltf(dir.write("scene.gltf", triangle_json("data/tri.bin").dump()));
  EXPECT_EQ(scene.triangle_count(), 1u);
}

TEST(GltfFiles, MissingBufferFileIsRefusedNamingIndexAndUri) {
  TempDir dir;
  json gltf = triangle_json();
  gltf["buffers"].push_back({{"uri", "missing.bin"}, {"byteLength", 4}});
  std::string error = load_error(write_triangle_scene(dir, gltf));
  EXPECT_TRUE(contains(error, "buffers[1]")) << error;
  EXPECT_TRUE(contains(error, "'missing.bin'")) << error;
  EXPECT_TRUE(contains(error, "not found")) << error;

  // A buffer file whose size differs from byteLength is named the same way.
  gltf = triangle_json();
  gltf["buffers"][0]["byteLength"] = 40;
  error = load_error(write_triangle_scene(dir, gltf));
  EXPECT_TRUE(contains(error, "buffers[0]: URI 'tri.bin'")) << error;
}

TEST(GltfFiles, NodeCyclesAreRefused) {
  TempDir dir;
  json gltf = triangle_json();
  gltf["nodes"] = json::array({{{"mesh", 0}, {"children", {1}}}, {{"children", {0}}}});
  std::string error = load_error(write_triangle_scene(dir, gltf));
  EXPECT_TRUE(contains(error, "nodes[0]")) << error;
  EXPECT_TRUE(contains(error, "cycle")) << error;

  // Without scenes the roots are the nodes nobody lists as a child: here there are none.
  gltf.erase("scene");
  gltf.erase("scenes");
  error = load_error(write_triangle_scene(dir, gltf));
  EXPECT_TRUE(contains(error, "nodes[0]")) << error;
  EXPECT_TRUE(contains(error, "cycle")) << error;

  // A node with two parents is refused too (the spec forbids it, and it could blow up exponentially).
  gltf["nodes"] = json::array({{{"children", {2}}}, {{"children", {2}}}, {{"mesh", 0}}});
  EXPECT_TRUE(contains(load_error(write_triangle_scene(dir, gltf)), "nodes[2]: is reached twice"));
}

TEST(GltfFiles, DeepHierarchyIsRefusedAndDeepJsonIsRefused) {
  TempDir dir;
  json gltf = triangle_json();
  gltf["nodes"] = json::array();
  for (int i = 0; i < 1100; ++i) gltf["nodes"].push_back({{"children", {i + 1}}});
  gltf["nodes"].push_back({{"mesh", 0}});
  EXPECT_TRUE(contains(load_error(write_triangle_scene(dir, gltf)), "deeper than 1024"));

  // tinygltf converts extras recursively: a JSON bomb must be refused before it gets there.
  const std::string bomb =
      "{\"asset\":{\"version\":\"2.0\"},\"extras\":" + std::string(200000, '[') + std::string(200000, ']') + "}";
  EXPECT_TRUE(contains(load_error(dir.write("bomb.gltf", bomb)), "nests deeper"));
}

TEST(GltfFiles, HierarchyTransformsComposeParentTimesChild) {
  TempDir dir;
  json gltf = triangle_json();
  const double half_sqrt2 = std::sqrt(0.5);
  // Parent moves by +5 x; the child scales x by -2, then turns 90 degrees about +z (scale applies first).
  // The wrong order (child x parent) would move first and put (1,0,0) at (0,-12,0).
  gltf["nodes"] = json::array({{{"translation", {5, 0, 0}}, {"children", {1}}},
                               {{"mesh", 0}, {"rotation", {0, 0, half_sqrt2, half_sqrt2}}, {"scale", {-2, 1, 1}}}});
  const irvol::Scene scene = irvol::load_gltf(write_triangle_scene(dir, gltf));
  ASSERT_EQ(scene.triangle_count(), 1u);
  const auto c = corners(scene, 0);
  expect_vec3_eq(c[0], {5, 0, 0});
  expect_vec3_eq(c[1], {5, -2, 0});  // (1,0,0) -> scale (-2,0,0) -> rotate (0,-2,0) -> translate
  expect_vec3_eq(c[2], {4, 0, 0});   // (0,1,0) -> (0,1,0) -> (-1,0,0) -> translate
}

TEST(GltfFiles, NodeTrsAppliesScaleThenRotationThenTranslation) {
  TempDir dir;
  json gltf = triangle_json();
  const double half_sqrt2 = std::sqrt(0.5);
  gltf["nodes"][0]["translation"] = {10, 0, 0};
  gltf["nodes"][0]["rotation"] = {0, 0, half_sqrt2, half_sqrt2};  // 90 degrees about +z, xyzw
  gltf["nodes"][0]["scale"] = {2, 1, 1};
  const irvol::Scene scene = irvol::load_gltf(write_triangle_scene(dir, gltf));
  const auto c = corners(scene, 0);
  expect_vec3_eq(c[0], {10, 0, 0});
  expect_vec3_eq(c[1], {10, 2, 0});  // (1,0,0) -> (2,0,0) -> (0,2,0) -> (10,2,0)
  expect_vec3_eq(c[2], {9, 0, 0});   // (0,1,0) -> (0,1,0) -> (-1,0,0) -> (9,0,0)
}

TEST(GltfFiles, NegativeScaleNodeLoads) {
  TempDir dir;
  json gltf = triangle_json();
  gltf["nodes"][0]["translation"] = {10, 0, 0};
  gltf["nodes"][0]["scale"] = {-2, 1, 1};
  const irvol::Scene scene = irvol::load_gltf(write_triangle_scene(dir, gltf));
  ASSERT_EQ(scene.triangle_count(), 1u);
  const auto c = corners(scene, 0);
  expect_vec3_eq(c[0], {10, 0, 0});
  expect_vec3_eq(c[1], {8, 0, 0});
  expect_vec3_eq(c[2], {10, 1, 0});
}

TEST(GltfFiles, NodeMatrixIsColumnMajor) {
  TempDir dir;
  json gltf = triangle_json();
  gltf["nodes"][0]["matrix"] = {0, 1, 0, 0, -1, 0, 0, 0, 0, 0, 1, 0, 1, 2, 3, 1};  // turn 90 about z, move (1,2,3)
  const irvol::Scene scene = irvol::load_gltf(write_triangle_scene(dir, gltf));
  const auto c = corners(scene, 0);
  expect_vec3_eq(c[0], {1, 2, 3});
  expect_vec3_eq(c[1], {1, 3, 3});
  expect_vec3_eq(c[2], {0, 2, 3});
}

TEST(GltfFiles, InstancedMeshAppearsOncePerNode) {
  TempDir dir;
  json gltf = triangle_json();
  gltf["nodes"] = json::array({{{"mesh", 0}}, {{"mesh", 0}, {"translation", {0, 0, 7}}}});
  gltf["scenes"][0]["nodes"] = {0, 1};
  const irvol::Scene scene = irvol::load_gltf(write_triangle_scene(dir, gltf));
  ASSERT_EQ(scene.triangle_count(), 2u);
  expect_vec3_eq(corners(scene, 1)[1], {1, 0, 7});
  const irvol::Bounds bounds = scene.bounds();
  expect_vec3_eq(bounds.lo, {0, 0, 0});
  expect_vec3_eq(bounds.hi, {1, 1, 7});
}

json with_lights(json gltf, const json& lights) {
  gltf["extensionsUsed"] = {"KHR_lights_punctual"};
  gltf["extensions"]["KHR_lights_punctual"]["lights"] = lights;
  return gltf;
}

TEST(GltfFiles, PointLightTakesNodePositionAndColourTimesIntensity) {
  TempDir dir;
  json gltf =
      with_lights(triangle_json(),
                  json::array({{{"type", "point"}, {"name", "bulb"}, {"color", {0.5, 1.0, 0.25}}, {"intensity", 4.0}},
                               {{"type", "spot"}, {"spot", json::object()}},
                               {{"type", "point"}}}));
  gltf["nodes"].push_back({{"translation", {1, 2, 3}}, {"extensions", {{"KHR_lights_punctual", {{"light", 0}}}}}});
  gltf["nodes"].push_back({{"extensions", {{"KHR_lights_punctual", {{"light", 1}}}}}});
  gltf["nodes"].push_back({{"translation", {0, 0, -1}}, {"extensions", {{"KHR_lights_punctual", {{"light", 2}}}}}});
  gltf["nodes"][0]["children"] = {3};
  gltf["nodes"][0]["translation"] = {10, 0, 0};
  gltf["scenes"][0]["nodes"] = {0, 1, 2};
  const irvol::Scene scene = irvol::load_gltf(write_triangle_scene(dir, gltf));
  // Depth-first order: node 0's child (node 3, light 2) comes before node 1 (light 0), then node 2 (light 1).
  ASSERT_EQ(scene.lights.size(), 3u);
  EXPECT_EQ(scene.lights[0].type, irvol::LightType::Point);
  expect_vec3_eq(scene.lights[0].position, {10, 0, -1});  // node 3 is translated from node 0
  expect_vec3_eq(scene.lights[0].color, {1, 1, 1});       // defaults: white, intensity 1
  EXPECT_EQ(scene.lights[0].range, 0.0f);                 // absent: unlimited
  EXPECT_EQ(scene.lights[1].name, "bulb");
  expect_vec3_eq(scene.lights[1].position, {1, 2, 3});
  expect_vec3_eq(scene.lights[1].color, {2, 4, 1});
  // A spot with the spec's defaults: cone 0 to pi/4, along the node's -Z.
  EXPECT_EQ(scene.lights[2].type, irvol::LightType::Spot);
  EXPECT_FLOAT_EQ(scene.lights[2].inner_cone, 0.0f);
  EXPECT_FLOAT_EQ(scene.lights[2].outer_cone, 0.78539816f);
  expect_vec3_eq(scene.lights[2].direction, {0, 0, -1});
  EXPECT_TRUE(scene.warnings.empty()) << scene.warnings.front();
}

TEST(GltfFiles, SpotAndDirectionalLightsShineAlongTheNodesMinusZWithConeAndRange) {
  TempDir dir;
  json gltf = with_lights(
      triangle_json(), json::array({{{"type", "spot"},
                                     {"color", {1, 0.5, 0.25}},
                                     {"intensity", 8},
                                     {"range", 10},
                                     {"spot", {{"innerConeAngle", 0.2}, {"outerConeAngle", 1.0}}}},
                                    {{"type", "directional"}, {"intensity", 3}, {"range", 5}},
                                    // pi/2 as an exporter writes it in single precision, a little above pi/2 in double
                                    {{"type", "spot"}, {"spot", {{"outerConeAngle", 1.5707963705062866}}}}}));
  // A quarter turn about +x takes -Z to +Y; a non-uniform scale changes the axis's length, not its direction.
  gltf["nodes"].push_back({{"translation", {0.5, 0.5, 2}},
                           {"rotation", {0.7071067811865476, 0, 0, 0.7071067811865476}},
                           {"scale", {1, 1, 3}},
                           {"extensions", {{"KHR_lights_punctual", {{"light", 0}}}}}});
  gltf["nodes"].push_back({{"matrix", {1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 2, 0, 7, 7, 7, 1}},
                           {"extensions", {{"KHR_lights_punctual", {{"light", 1}}}}}});
  gltf["nodes"].push_back({{"extensions", {{"KHR_lights_punctual", {{"light", 2}}}}}});
  gltf["scenes"][0]["nodes"] = {0, 1, 2, 3};
  const irvol::Scene scene = irvol::load_gltf(write_triangle_scene(dir, gltf));
  ASSERT_EQ(scene.lights.size(), 3u);
  const irvol::Light& spot = scene.lights[0];
  EXPECT_EQ(spot.type, irvol::LightType::Spot);
  expect_vec3_eq(spot.position, {0.5, 0.5, 2});
  expect_vec3_eq(spot.direction, {0, 1, 0});
  expect_vec3_eq(spot.color, {8, 4, 2});
  EXPECT_FLOAT_EQ(spot.range, 10.0f);
  EXPECT_FLOAT_EQ(spot.inner_cone, 0.2f);
  EXPECT_FLOAT_EQ(spot.outer_cone, 1.0f);
  const irvol::Light& sun = scene.lights[1];
  EXPECT_EQ(sun.type, irvol::LightType::Directional);
  expect_vec3_eq(sun.direction, {0, 0, -1});
  expect_vec3_eq(sun.color, {3, 3, 3});
  EXPECT_EQ(sun.range, 0.0f) << "a directional light has no range";
  EXPECT_FLOAT_EQ(scene.lights[2].outer_cone, 1.5707963f);
}

TEST(GltfFiles, BadLightsAreRefused) {
  TempDir dir;
  const std::vector<std::pair<json, std::string>> cases = {
      {{{"type", "point"}, {"intensity", -1.0}}, "lights[0].intensity"},
      {{{"type", "point"}, {"intensity", "bright"}}, "lights[0].intensity: must be a number"},
      {{{"type", "point"}, {"color", {1, -0.5, 1}}}, "lights[0].color"},
      {{{"type", "point"}, {"color", {1, 1}}}, "lights[0].color"},
      {{{"type", "point"}, {"intensity", 1e300}}, "lights[0]: colour x intensity overflows"},
      {{{"type", "spherical"}}, "lights[0].type: \"spherical\" is not a light type"},
      {{{"type", "point"}, {"range", 0}}, "lights[0].range: must be positive"},
      {{{"type", "spot"}, {"range", -2}, {"spot", json::object()}}, "lights[0].range"},
      {{{"type", "point"}, {"range", "far"}}, "lights[0].range: must be a number"},
      {{{"type", "point"}, {"range", 1e300}}, "lights[0].range"},
      {{{"type", "spot"}, {"spot", {{"innerConeAngle", 0.5}, {"outerConeAngle", 0.5}}}},
       "lights[0].spot.outerConeAngle: is 0.5; it must be greater than innerConeAngle (0.5)"},
      {{{"type", "spot"}, {"spot", {{"innerConeAngle", 0.9}}}}, "lights[0].spot.outerConeAngle"},
      {{{"type", "spot"}, {"spot", {{"outerConeAngle", 1.6}}}}, "lights[0].spot.outerConeAngle"},
      {{{"type", "spot"}, {"spot", {{"innerConeAngle", -0.1}}}}, "lights[0].spot.innerConeAngle"},
      {{{"type", "spot"}, {"spot", {{"outerConeAngle", "wide"}}}}, "lights[0].spot.outerConeAngle: must be a number"},
  };
  for (const auto& [light, expected] : cases) {
    json gltf = with_lights(triangle_json(), json::array({light}));
    gltf["nodes"][0]["extensions"]["KHR_lights_punctual"]["light"] = 0;
    const fs::path file = write_triangle_scene(dir, gltf);
    const std::string error = load_error(file);
    EXPECT_TRUE(contains(error, file.string() + ": extensions.KHR_lights_punctual." + expected))
        << light << ": " << error;
  }
  // JSON has no NaN; a number beyond double's range, the nearest a file gets to an infinite one, is refused
  // (today by the JSON parser already, "number overflow").
  json gltf = with_lights(triangle_json(), json::array({{{"type", "point"}, {"range", 12345}}}));
  gltf["nodes"][0]["extensions"]["KHR_lights_punctual"]["light"] = 0;
  std::string text = gltf.dump();
  text.replace(text.find("12345"), 5, "1e400");
  dir.write("tri.bin", triangle_bin());
  const std::string huge = load_error(dir.write("huge.gltf", text));
  EXPECT_TRUE(contains(huge, "huge.gltf: ")) << huge;

  gltf = with_lights(triangle_json(), json::array({{{"type", "point"}}}));
  gltf["nodes"][0]["extensions"]["KHR_lights_punctual"]["light"] = 1;
  EXPECT_TRUE(contains(load_error(write_triangle_scene(dir, gltf)), "nodes[0].extensions.KHR_lights_punctual.light"));
  gltf["nodes"][0]["extensions"]["KHR_lights_punctual"] = json::object();
  EXPECT_TRUE(contains(load_error(write_triangle_scene(dir, gltf)), "nodes[0].extensions.KHR_lights_punctual"));

  // A transform that collapses -Z leaves a spot or directional light without a direction; a point needs none.
  for (const char* type : {"spot", "directional"}) {
    json light = {{"type", type}};
    if (std::string(type) == "spot") light["spot"] = json::object();
    gltf = with_lights(triangle_json(), json::array({light}));
    gltf["nodes"].push_back({{"scale", {1, 1, 0}}, {"extensions", {{"KHR_lights_punctual", {{"light", 0}}}}}});
    gltf["scenes"][0]["nodes"].push_back(1);
    const std::string error = load_error(write_triangle_scene(dir, gltf));
    EXPECT_TRUE(contains(error, "nodes[1]: the transform collapses the -Z axis")) << error;
  }
  gltf = with_lights(triangle_json(), json::array({{{"type", "point"}}}));
  gltf["nodes"].push_back({{"scale", {1, 1, 0}}, {"extensions", {{"KHR_lights_punctual", {{"light", 0}}}}}});
  gltf["scenes"][0]["nodes"].push_back(1);
  EXPECT_EQ(irvol::load_gltf(write_triangle_scene(dir, gltf)).lights.size(), 1u);
}

TEST(GltfFiles, SceneWhoseLightsFaceOnlyBackFacesIsWarnedAbout) {
  TempDir dir;
  // The triangle's counter-clockwise side faces +z.
  auto warnings_with = [&](const json& light, const json& translation, bool double_sided) {
    json gltf = with_lights(triangle_json(), json::array({light}));
    gltf["nodes"].push_back({{"translation", translation}, {"extensions", {{"KHR_lights_punctual", {{"light", 0}}}}}});
    gltf["scenes"][0]["nodes"].push_back(1);
    if (double_sided) {
      gltf["materials"] = json::array({{{"doubleSided", true}}});
      gltf["meshes"][0]["primitives"][0]["material"] = 0;
    }
    return irvol::load_gltf(write_triangle_scene(dir, gltf)).warnings;
  };
  const json point = {{"type", "point"}};
  const std::vector<std::string> behind = warnings_with(point, {0.2, 0.2, -1}, false);
  ASSERT_EQ(behind.size(), 1u);
  EXPECT_EQ(behind[0],
            "no surface faces any light: every triangle's front (counter-clockwise) side faces away from the one "
            "light; the model may be wound the other way (set doubleSided, or flip the winding)");
  EXPECT_TRUE(warnings_with(point, {0.2, 0.2, 1}, false).empty());
  EXPECT_TRUE(warnings_with(point, {0.2, 0.2, -1}, true).empty()) << "a double-sided triangle faces both ways";
  EXPECT_TRUE(warnings_with(point, {0.2, 0.2, 0}, false).size() == 1u) << "a light in the plane faces no side";
  // A directional light at the node's default -Z shines down onto the +z side, wherever the node is.
  EXPECT_TRUE(warnings_with({{"type", "directional"}}, {0, 0, -5}, false).empty());
  // A quarter turn about +x points -Z along +y: parallel to the triangle, facing nothing.
  json sideways = with_lights(triangle_json(), json::array({{{"type", "directional"}}}));
  sideways["nodes"].push_back({{"rotation", {0.7071067811865476, 0, 0, 0.7071067811865476}},
                               {"extensions", {{"KHR_lights_punctual", {{"light", 0}}}}}});
  sideways["scenes"][0]["nodes"].push_back(1);
  EXPECT_EQ(irvol::load_gltf(write_triangle_scene(dir, sideways)).warnings.size(), 1u);
  // Turned over (half a turn about +x), it shines up onto the back: two lights, neither reaching the front.
  json under = with_lights(triangle_json(), json::array({{{"type", "directional"}}, {{"type", "point"}}}));
  under["nodes"].push_back({{"rotation", {1, 0, 0, 0}}, {"extensions", {{"KHR_lights_punctual", {{"light", 0}}}}}});
  under["nodes"].push_back({{"translation", {0, 0, -3}}, {"extensions", {{"KHR_lights_punctual", {{"light", 1}}}}}});
  under["scenes"][0]["nodes"] = {0, 1, 2};
  const irvol::Scene scene = irvol::load_gltf(write_triangle_scene(dir, under));
  ASSERT_EQ(scene.warnings.size(), 1u);
  EXPECT_TRUE(contains(scene.warnings[0], "faces away from all 2 lights")) << scene.warnings[0];
}

TEST(GltfFiles, LightsFacingReportCountsEmissiveSurfacesAndSkipsScenesWithoutLights) {
  irvol::Scene scene;
  scene.positions = {{0, 0, 0}, {1, 0, 0}, {0, 1, 0}};
  scene.indices = {0, 1, 2};
  scene.triangle_material = {0};
  scene.materials = {irvol::Material{}};
  EXPECT_EQ(irvol::lights_facing_report(scene), "") << "no lights: nothing to face";
  irvol::Light light;
  light.position = {0, 0, -1};
  scene.lights = {light};
  EXPECT_NE(irvol::lights_facing_report(scene), "");
  scene.materials[0].emission = glm::vec3(1.0f);
  EXPECT_EQ(irvol::lights_facing_report(scene), "") << "an emissive surface faces its own light";
  scene.materials[0].emission = glm::vec3(0.0f);
  scene.positions = {{0, 0, 0}, {1, 0, 0}, {2, 0, 0}};
  EXPECT_EQ(irvol::lights_facing_report(scene), "") << "zero-area triangles are check_has_surface's to report";
}

TEST(GltfFiles, MaterialsGiveEmissionAndDoubleSidedness) {
  TempDir dir;
  json gltf = triangle_json();
  gltf["materials"] =
      json::array({{{"name", "lamp"},
                    {"emissiveFactor", {1, 0.5, 0}},
                    {"doubleSided", true},
                    {"extensions", {{"KHR_materials_emissive_strength", {{"emissiveStrength", 4}}}}}},
                   {{"name", "glow"}, {"emissiveFactor", {0.25, 0.25, 0.25}}, {"emissiveTexture", {{"index", 0}}}},
                   {{"name", "painted"}, {"emissiveTexture", {{"index", 0}}}}});
  gltf["textures"] = json::array({{{"source", 0}}});
  gltf["images"] = json::array({{{"uri", "not-an-image.png"}}});
  gltf["meshes"][0]["primitives"][0]["material"] = 0;
  gltf["meshes"][0]["primitives"].push_back({{"attributes", {{"POSITION", 0}}}, {"material", 1}});
  gltf["meshes"][0]["primitives"].push_back({{"attributes", {{"POSITION", 0}}}, {"material", 2}});
  gltf["meshes"][0]["primitives"].push_back({{"attributes", {{"POSITION", 0}}}});
  const irvol::Scene scene = irvol::load_gltf(write_triangle_scene(dir, gltf));
  ASSERT_EQ(scene.triangle_count(), 4u);
  const irvol::Material& lamp = scene.materials.at(scene.triangle_material[0]);
  expect_vec3_eq(lamp.emission, {4, 2, 0});
  EXPECT_TRUE(lamp.double_sided);
  const irvol::Material& glow = scene.materials.at(scene.triangle_material[1]);
  expect_vec3_eq(glow.emission, {0.25, 0.25, 0.25});  // the texture is not decoded: the factor alone
  EXPECT_FALSE(glow.double_sided);
  expect_vec3_eq(scene.materials.at(scene.triangle_material[2]).emission, {0, 0, 0});  // the spec's default factor
  const irvol::Material& plain = scene.materials.at(scene.triangle_material[3]);
  expect_vec3_eq(plain.emission, {0, 0, 0});
  EXPECT_FALSE(plain.double_sided);
  std::vector<std::string> texture_warnings;  // besides tinygltf's about the image file it does not find
  for (const std::string& w : scene.warnings) {
    if (contains(w, "emissiveTexture")) texture_warnings.push_back(w);
  }
  ASSERT_EQ(texture_warnings.size(), 1u) << "one warning for every emissive texture";
  EXPECT_TRUE(contains(texture_warnings[0], "materials[1].emissiveTexture: textures are not decoded"))
      << texture_warnings[0];
}

TEST(GltfFiles, BadEmissionIsRefused) {
  TempDir dir;
  const std::vector<std::pair<json, std::string>> cases = {
      {{{"emissiveFactor", {-0.1, 0, 0}}}, "materials[0].emissiveFactor: must be three finite numbers from 0 to 1"},
      {{{"emissiveFactor", {0, 2, 0}}}, "materials[0].emissiveFactor"},
      {{{"emissiveFactor", {1, 1}}}, "emissiveFactor"},  // tinygltf's own refusal
      {{{"emissiveFactor", {1, 1, 1}},
        {"extensions", {{"KHR_materials_emissive_strength", {{"emissiveStrength", -1}}}}}},
       "materials[0].extensions.KHR_materials_emissive_strength.emissiveStrength: must be finite and non-negative"},
      {{{"extensions", {{"KHR_materials_emissive_strength", {{"emissiveStrength", "very"}}}}}},
       "materials[0].extensions.KHR_materials_emissive_strength.emissiveStrength: must be a number"},
      {{{"emissiveFactor", {1, 1, 1}},
        {"extensions", {{"KHR_materials_emissive_strength", {{"emissiveStrength", 1e300}}}}}},
       "materials[0]: emissiveFactor x emissiveStrength overflows single precision"},
  };
  for (const auto& [material, expected] : cases) {
    json gltf = triangle_json();
    gltf["materials"] = json::array({material});
    gltf["meshes"][0]["primitives"][0]["material"] = 0;
    const fs::path file = write_triangle_scene(dir, gltf);
    const std::string error = load_error(file);
    EXPECT_TRUE(contains(error, expected)) << material << ": " << error;
    EXPECT_TRUE(contains(error, file.string())) << error;
  }
}

TEST(GltfFiles, NonTrianglePrimitiveIsSkippedWithWarning) {
  TempDir dir;
  json gltf = triangle_json();
  gltf["meshes"][0]["primitives"].push_back({{"attributes", {{"POSITION", 0}}}, {"mode", 1}});
  gltf["meshes"][0]["primitives"].push_back({{"attributes", {{"POSITION", 0}}}, {"mode", 5}});
  const irvol::Scene scene = irvol::load_gltf(write_triangle_scene(dir, gltf));
  EXPECT_EQ(scene.triangle_count(), 1u);
  ASSERT_EQ(scene.warnings.size(), 2u);
  EXPECT_TRUE(contains(scene.warnings[0], "meshes[0].primitives[1]")) << scene.warnings[0];
  EXPECT_TRUE(contains(scene.warnings[0], "mode 1")) << scene.warnings[0];
  EXPECT_TRUE(contains(scene.warnings[1], "meshes[0].primitives[2]")) << scene.warnings[1];
  EXPECT_TRUE(contains(scene.warnings[1], "mode 5")) << scene.warnings[1];
}

TEST(GltfFiles, UnindexedPrimitivesUseVerticesInThrees) {
  TempDir dir;
  json gltf = triangle_json();
  gltf["meshes"][0]["primitives"][0].erase("indices");
  const irvol::Scene scene = irvol::load_gltf(write_triangle_scene(dir, gltf));
  ASSERT_EQ(scene.triangle_count(), 1u);
  EXPECT_EQ(scene.indices, (std::vector<std::uint32_t>{0, 1, 2}));

  // A count that is not a multiple of 3 keeps its whole triangles and warns (the validator only warns too).
  gltf["accessors"][0]["count"] = 2;
  const irvol::Scene none = irvol::load_gltf(write_triangle_scene(dir, gltf));
  EXPECT_EQ(none.triangle_count(), 0u);
  ASSERT_EQ(none.warnings.size(), 1u);
  EXPECT_TRUE(contains(none.warnings[0], "2 vertices without indices is not a multiple of 3")) << none.warnings[0];
  gltf["accessors"][0]["count"] = 3;
  gltf["meshes"][0]["primitives"][0]["indices"] = 1;
  gltf["accessors"][1]["count"] = 2;
  const irvol::Scene indexed = irvol::load_gltf(write_triangle_scene(dir, gltf));
  EXPECT_EQ(indexed.triangle_count(), 0u);
  ASSERT_EQ(indexed.warnings.size(), 1u);
  EXPECT_TRUE(contains(indexed.warnings[0], "2 indices is not a multiple of 3")) << indexed.warnings[0];
}

TEST(GltfFiles, WrongAccessorFormatsAreRefused) {
  TempDir dir;
  json gltf = triangle_json();
  gltf["accessors"][0]["type"] = "VEC2";
  EXPECT_TRUE(contains(load_error(write_triangle_scene(dir, gltf)), "must be VEC3 FLOAT"));
  gltf = triangle_json();
  gltf["accessors"][0]["componentType"] = 5123;
  EXPECT_TRUE(contains(load_error(write_triangle_scene(dir, gltf)), "must be VEC3 FLOAT"));
  gltf = triangle_json();
  gltf["accessors"][1]["componentType"] = 5126;
  EXPECT_TRUE(contains(load_error(write_triangle_scene(dir, gltf)), "must be SCALAR UNSIGNED"));
  gltf = triangle_json();
  gltf["bufferViews"][1]["byteStride"] = 4;
  EXPECT_TRUE(contains(load_error(write_triangle_scene(dir, gltf)), "bufferViews[1].byteStride"));
  gltf = triangle_json();
  gltf["bufferViews"][0]["byteStride"] = 8;  // smaller than a VEC3 FLOAT
  EXPECT_TRUE(contains(load_error(write_triangle_scene(dir, gltf)), "bufferViews[0].byteStride"));
  gltf = triangle_json();
  gltf["accessors"][0]["sparse"] = {
      {"count", 1}, {"indices", {{"bufferView", 1}, {"componentType", 5123}}}, {"values", {{"bufferView", 0}}}};
  EXPECT_TRUE(
      contains(load_error(write_triangle_scene(dir, gltf)), "accessors[0]: sparse accessors are not supported"));
}

TEST(GltfFiles, StridedPositionsAreRead) {
  TempDir dir;
  json gltf = triangle_json();
  // Positions 16 bytes apart, with a junk float between them; indices follow at byte 48.
  Bytes bin;
  for (float p : {0.f, 0.f, 0.f, -99.f, 6.f, 0.f, 0.f, -99.f, 0.f, 6.f, 0.f}) bin.add(p);
  for (std::uint16_t i : {std::uint16_t{0}, std::uint16_t{1}, std::uint16_t{2}}) bin.add(i);
  bin.pad4();
  gltf["bufferViews"][0] = {{"buffer", 0}, {"byteLength", 44}, {"byteStride", 16}};
  gltf["bufferViews"][1]["byteOffset"] = 44;
  gltf["buffers"][0]["byteLength"] = bin.data.size();
  const irvol::Scene scene = irvol::load_gltf(write_triangle_scene(dir, gltf, bin.data));
  const auto c = corners(scene, 0);
  expect_vec3_eq(c[1], {6, 0, 0});
  expect_vec3_eq(c[2], {0, 6, 0});
}

TEST(GltfFiles, BadReferencesAreRefused) {
  TempDir dir;
  const std::vector<std::pair<std::function<void(json&)>, std::string>> cases = {
      {[](json& g) { g["nodes"][0]["mesh"] = 3; }, "nodes[0].mesh"},
      {[](json& g) { g["nodes"][0]["children"] = {9}; }, "nodes[0].children[0]"},
      {[](json& g) { g["scenes"][0]["nodes"] = {4}; }, "scenes[0].nodes[0]"},
      {[](json& g) { g["scene"] = 2; }, "scene: default scene 2"},
      {[](json& g) { g["meshes"][0]["primitives"][0]["attributes"]["POSITION"] = 7; }, "attributes.POSITION"},
      {[](json& g) { g["meshes"][0]["primitives"][0]["material"] = 0; }, "primitives[0].material"},
      {[](json& g) { g["accessors"][0]["bufferView"] = 5; }, "accessors[0].bufferView"},
      {[](json& g) { g["bufferViews"][0]["buffer"] = 3; }, "bufferViews[0].buffer"},
      {[](json& g) { g["extensionsRequired"] = {"KHR_draco_mesh_compression"}; }, "extensionsRequired[0]"},
  };
  for (const auto& [mutate, expected] : cases) {
    json gltf = triangle_json();
    mutate(gltf);
    const std::string error = load_error(write_triangle_scene(dir, gltf));
    EXPECT_TRUE(contains(error, "scene.gltf: ")) << error;
    EXPECT_TRUE(contains(error, expected)) << expected << ": " << error;
  }
}

TEST(GltfFiles, MaterialsGiveBaseColours) {
  TempDir dir;
  json gltf = triangle_json();
  gltf["materials"] =
      json::array({{{"name", "unused"}},
                   {{"name", "paint"}, {"pbrMetallicRoughness", {{"baseColorFactor", {0.25, 0.5, 0.75, 1.0}}}}}});
  gltf["meshes"][0]["primitives"][0]["material"] = 1;
  gltf["meshes"][0]["primitives"].push_back({{"attributes", {{"POSITION", 0}}}});
  const irvol::Scene scene = irvol::load_gltf(write_triangle_scene(dir, gltf));
  ASSERT_EQ(scene.triangle_count(), 2u);
  const irvol::Material& painted = scene.materials.at(scene.triangle_material[0]);
  EXPECT_EQ(painted.name, "paint");
  expect_vec3_eq(painted.base_color, {0.25f, 0.5f, 0.75f});
  const irvol::Material& plain = scene.materials.at(scene.triangle_material[1]);
  EXPECT_EQ(plain.name, "default");
  expect_vec3_eq(plain.base_color, {1, 1, 1});

  gltf["materials"][1]["pbrMetallicRoughness"]["baseColorFactor"] = {0.5, -1, 0.5, 1};
  EXPECT_TRUE(
      contains(load_error(write_triangle_scene(dir, gltf)), "materials[1].pbrMetallicRoughness.baseColorFactor"));
}

TEST(GltfFiles, ImagesAreNeverDecoded) {
  TempDir dir;
  json gltf = triangle_json();
  // Neither "image" is a PNG: a decoder would fail (tinygltf's default one makes that an error).
  dir.write("garbage.png", "this is not a PNG");
  gltf["images"] = json::array({{{"uri", "garbage.png"}},
                                {{"uri", "data:image/png;base64," + base64("still not a PNG")}},
                                {{"uri", "../outside.png"}}});
  const irvol::Scene scene = irvol::load_gltf(write_triangle_scene(dir, gltf));
  EXPECT_EQ(scene.triangle_count(), 1u);

  // tinygltf hands an image's bufferView to the image loader without checking it lies inside its buffer;
  // irvol's loader never touches those bytes, so this still loads.
  gltf["images"] = json::array({{{"bufferView", 2}, {"mimeType", "image/png"}}});
  gltf["bufferViews"].push_back({{"buffer", 0}, {"byteOffset", 1000000}, {"byteLength", 64}});
  EXPECT_EQ(irvol::load_gltf(write_triangle_scene(dir, gltf)).triangle_count(), 1u);
}

TEST(GltfFiles, MissingFileIsRefused) {
  TempDir dir;
  const std::string error = load_error(dir.path() / "nowhere.gltf");
  EXPECT_TRUE(contains(error, "nowhere.gltf")) << error;
  EXPECT_TRUE(contains(load_error(dir.path()), dir.path().string())) << "a directory is not a scene";
}

// ---------------------------------------------------------------------------------------------------------------
// Animations

/// triangle_json() with animation data appended to its buffer: each add_* call adds a tightly packed bufferView
/// and an accessor over it, and animate() an animation with one sampler per channel.
struct AnimatedScene {
  json gltf = triangle_json();
  Bytes bin{triangle_bin()};

  /// Node 0 a parent at rest at (9, 9, 9) holding node 1, which holds the triangle 2 above it.
  AnimatedScene() {
    gltf["nodes"] =
        json::array({{{"translation", {9, 9, 9}}, {"children", {1}}}, {{"mesh", 0}, {"translation", {0, 2, 0}}}});
  }

  template <typename T>
  int add(const std::vector<T>& values, const std::string& type, int component_type, bool normalized = false) {
    bin.pad4();
    const std::size_t offset = bin.data.size();
    for (T v : values) bin.add(v);
    const std::size_t components = type == "SCALAR" ? 1 : type == "VEC3" ? 3 : 4;
    gltf["bufferViews"].push_back({{"buffer", 0}, {"byteOffset", offset}, {"byteLength", values.size() * sizeof(T)}});
    json accessor = {{"bufferView", gltf["bufferViews"].size() - 1},
                     {"componentType", component_type},
                     {"count", values.size() / components},
                     {"type", type}};
    if (normalized) accessor["normalized"] = true;
    gltf["accessors"].push_back(accessor);
    return static_cast<int>(gltf["accessors"].size() - 1);
  }
  int times(const std::vector<float>& seconds) { return add(seconds, "SCALAR", 5126); }
  int vec3s(const std::vector<float>& values) { return add(values, "VEC3", 5126); }
  int vec4s(const std::vector<float>& values) { return add(values, "VEC4", 5126); }

  struct Channel {
    int node;
    std::string path;
    int input;
    int output;
    std::string interpolation = "LINEAR";
  };
  /// Adds an animation (named unless `name` is empty) and returns its index.
  std::size_t animate(const std::vector<Channel>& channels, const std::string& name = "") {
    json animation = {{"channels", json::array()}, {"samplers", json::array()}};
    if (!name.empty()) animation["name"] = name;
    for (const Channel& c : channels) {
      animation["channels"].push_back(
          {{"sampler", animation["samplers"].size()}, {"target", {{"node", c.node}, {"path", c.path}}}});
      animation["samplers"].push_back({{"input", c.input}, {"output", c.output}, {"interpolation", c.interpolation}});
    }
    gltf["animations"].push_back(animation);
    return gltf["animations"].size() - 1;
  }

  fs::path write(const TempDir& dir) {
    gltf["buffers"][0]["byteLength"] = bin.data.size();
    return write_triangle_scene(dir, gltf, bin.data);
  }
};

/// The world position of the triangle's first corner (the mesh's local origin).
glm::vec3 origin_at(const fs::path& file, std::optional<double> time) {
  const irvol::Scene scene = irvol::load_gltf(file, time);
  return corners(scene, 0).at(0);
}

TEST(GltfAnimations, LinearTranslationOfAParentMovesItsChildWithItsOwnOffsetAndClamps) {
  TempDir dir;
  AnimatedScene a;
  a.animate({{0, "translation", a.times({1, 3}), a.vec3s({0, 0, 0, 4, 0, 0})}}, "slide");
  const fs::path file = a.write(dir);
  expect_vec3_eq(origin_at(file, std::nullopt), {9, 11, 9});  // no time: the rest pose
  expect_vec3_eq(origin_at(file, 1.0), {0, 2, 0});            // the start
  expect_vec3_eq(origin_at(file, 2.0), {2, 2, 0});            // the middle
  expect_vec3_eq(origin_at(file, 2.5), {3, 2, 0});
  expect_vec3_eq(origin_at(file, 3.0), {4, 2, 0});   // the end
  expect_vec3_eq(origin_at(file, 10.0), {4, 2, 0});  // after the end: clamped
  expect_vec3_eq(origin_at(file, 0.0), {0, 2, 0});   // before the start: clamped
  expect_vec3_eq(origin_at(file, -5.0), {0, 2, 0});
  const irvol::Scene scene = irvol::load_gltf(file, 2.0);
  EXPECT_TRUE(scene.warnings.empty()) << scene.warnings.front();
  ASSERT_EQ(scene.animations.size(), 1u);
  EXPECT_EQ(scene.animations[0].name, "slide");
  EXPECT_EQ(scene.animations[0].start, 1.0);
  EXPECT_EQ(scene.animations[0].end, 3.0);
  EXPECT_EQ(scene.animations[0].channel_count, 1u);
}

TEST(GltfAnimations, WithoutATimeTheRestPoseLoadsAndTheAnimationsAreListed) {
  TempDir dir;
  AnimatedScene a;
  a.animate({{0, "translation", a.times({1, 3}), a.vec3s({0, 0, 0, 4, 0, 0})}}, "walk");
  a.animate({{0, "scale", a.times({0, 0.5f}), a.vec3s({1, 1, 1, 2, 2, 2})},
             {1, "rotation", a.times({0.25f}), a.vec4s({0, 0, 0, 1})}});
  const irvol::Scene scene = irvol::load_gltf(a.write(dir));
  expect_vec3_eq(corners(scene, 0)[0], {9, 11, 9});
  expect_vec3_eq(corners(scene, 0)[1], {10, 11, 9});
  EXPECT_TRUE(scene.warnings.empty());
  ASSERT_EQ(scene.animations.size(), 2u);
  EXPECT_EQ(scene.animations[0].name, "walk");
  EXPECT_EQ(scene.animations[0].start, 1.0);
  EXPECT_EQ(scene.animations[0].end, 3.0);
  EXPECT_EQ(scene.animations[0].channel_count, 1u);
  EXPECT_EQ(scene.animations[1].name, "animation 1");
  EXPECT_EQ(scene.animations[1].start, 0.0);  // the earliest and latest keyframe over both samplers
  EXPECT_EQ(scene.animations[1].end, 0.5);
  EXPECT_EQ(scene.animations[1].channel_count, 2u);
  EXPECT_TRUE(irvol::load_gltf(write_triangle_scene(dir, triangle_json())).animations.empty());
}

TEST(GltfAnimations, EachAnimationClampsToItsOwnRange) {
  TempDir dir;
  AnimatedScene a;
  // The parent's animation ends at 1 s, the child's runs to 4 s: at 2 s the parent holds its last value.
  a.animate({{0, "translation", a.times({0, 1}), a.vec3s({0, 0, 0, 1, 0, 0})}});
  a.animate({{1, "translation", a.times({0, 4}), a.vec3s({0, 0, 0, 0, 0, 8})}});
  const fs::path file = a.write(dir);
  expect_vec3_eq(origin_at(file, 2.0), {1, 0, 4});
  expect_vec3_eq(origin_at(file, 0.5), {0.5, 0, 1});
}

TEST(GltfAnimations, StepHoldsTheLastKeyframeAtOrBeforeTheTime) {
  TempDir dir;
  AnimatedScene a;
  a.animate({{0, "translation", a.times({0, 1, 2}), a.vec3s({0, 0, 0, 5, 0, 0, 7, 0, 0}), "STEP"}});
  const fs::path file = a.write(dir);
  expect_vec3_eq(origin_at(file, 0.0), {0, 2, 0});
  expect_vec3_eq(origin_at(file, 0.5), {0, 2, 0});
  expect_vec3_eq(origin_at(file, 1.0), {5, 2, 0});
  expect_vec3_eq(origin_at(file, 1.99), {5, 2, 0});
  expect_vec3_eq(origin_at(file, 2.0), {7, 2, 0});
  expect_vec3_eq(origin_at(file, 9.0), {7, 2, 0});
}

TEST(GltfAnimations, CubicSplineFollowsTheHermiteFormulaWithTangentsScaledByTheInterval) {
  TempDir dir;
  AnimatedScene a;
  // Keyframes at 0, 2 and 3 s; per keyframe an in-tangent, a value and an out-tangent (VEC3 each).
  const std::vector<glm::vec3> in = {{9, 9, 9}, {-3, 2, 1}, {1, -1, 2}};
  const std::vector<glm::vec3> value = {{1, 0, 0}, {5, 4, -2}, {2, 2, 2}};
  const std::vector<glm::vec3> out = {{2, 1, 0}, {0.5f, -1, 3}, {9, 9, 9}};
  std::vector<float> triples;
  for (std::size_t k = 0; k < 3; ++k) {
    for (const glm::vec3* v : {&in[k], &value[k], &out[k]}) triples.insert(triples.end(), {v->x, v->y, v->z});
  }
  a.animate({{1, "translation", a.times({0, 2, 3}), a.vec3s(triples), "CUBICSPLINE"}});
  a.gltf["nodes"][0].erase("translation");
  const fs::path file = a.write(dir);
  // p(s) = (2s^3 - 3s^2 + 1) v_k + d (s^3 - 2s^2 + s) b_k + (-2s^3 + 3s^2) v_k+1 + d (s^3 - s^2) a_k+1,
  // with d the interval's length, b_k keyframe k's out-tangent and a_k+1 keyframe k+1's in-tangent.
  auto expected = [&](std::size_t k, double s, double d) {
    const double h00 = 2 * s * s * s - 3 * s * s + 1, h10 = s * s * s - 2 * s * s + s;
    const double h01 = -2 * s * s * s + 3 * s * s, h11 = s * s * s - s * s;
    return glm::vec3(glm::dvec3(value[k]) * h00 + glm::dvec3(out[k]) * (d * h10) + glm::dvec3(value[k + 1]) * h01 +
                     glm::dvec3(in[k + 1]) * (d * h11));
  };
  expect_vec3_eq(origin_at(file, 0.5), expected(0, 0.25, 2.0));
  expect_vec3_eq(origin_at(file, 1.5), expected(0, 0.75, 2.0));
  expect_vec3_eq(origin_at(file, 2.5), expected(1, 0.5, 1.0));
  expect_vec3_eq(origin_at(file, 0.0), value[0]);
  expect_vec3_eq(origin_at(file, 2.0), value[1]);
  expect_vec3_eq(origin_at(file, 7.0), value[2]);
  // By hand, at 0.5 s (s = 1/4, d = 2): 0.84375 v0 + 0.28125 b0 + 0.15625 v1 - 0.09375 a1.
  expect_vec3_eq(origin_at(file, 0.5),
                 {0.84375f + 0.5625f + 0.78125f + 0.28125f, 0.28125f + 0.625f - 0.1875f, -0.3125f - 0.09375f});
}

TEST(GltfAnimations, LinearRotationIsASlerpAlongTheShorterArc) {
  TempDir dir;
  const float h = static_cast<float>(std::sqrt(0.5));
  const auto about_y = [](double degrees) {
    const double r = degrees * 3.14159265358979323846 / 180.0;
    return glm::vec3(static_cast<float>(std::cos(r)), 0.0f, static_cast<float>(-std::sin(r)));  // R_y (1, 0, 0)
  };
  // Identity to 90 degrees about +y, written as q and (the same rotation) as -q, and as normalized shorts.
  for (int form = 0; form < 3; ++form) {
    AnimatedScene a;
    a.gltf["nodes"][1].erase("translation");
    const float sign = form == 1 ? -1.0f : 1.0f;
    int output = 0;
    if (form < 2) {
      output = a.vec4s({0, 0, 0, 1, 0, sign * h, 0, sign * h});
    } else {
      const auto q = static_cast<std::int16_t>(std::lround(32767 * h));
      output = a.add(std::vector<std::int16_t>{0, 0, 0, 32767, 0, q, 0, q}, "VEC4", 5122, true);
    }
    a.animate({{1, "rotation", a.times({0, 1}), output}});
    a.gltf["nodes"][0]["translation"] = {0, 0, 0};
    const fs::path file = a.write(dir);
    const float tolerance = form == 2 ? 1e-4f : 1e-5f;
    SCOPED_TRACE(form);
    expect_vec3_eq(corners(irvol::load_gltf(file, 0.5), 0)[1], about_y(45), tolerance);
    // A quarter of the way is 22.5 degrees (a normalized linear blend of the two would give 21.6).
    expect_vec3_eq(corners(irvol::load_gltf(file, 0.25), 0)[1], about_y(22.5), tolerance);
    expect_vec3_eq(corners(irvol::load_gltf(file, 1.0), 0)[1], about_y(90), tolerance);
    expect_vec3_eq(corners(irvol::load_gltf(file, std::nullopt), 0)[1], {1, 0, 0}, tolerance);
  }
}

TEST(GltfAnimations, CubicSplineRotationIsNormalized) {
  TempDir dir;
  AnimatedScene a;
  const float h = static_cast<float>(std::sqrt(0.5));
  a.gltf["nodes"][0]["translation"] = {0, 0, 0};
  a.gltf["nodes"][1].erase("translation");
  // Zero tangents: half way the spline is the average of the two keyframes, of length cos(22.5 degrees).
  a.animate({{1, "rotation", a.times({0, 2}), a.vec4s({0, 0, 0, 0, 0, 0, 0, 1, 0, 0, 0, 0,  //
                                                       0, 0, 0, 0, 0, h, 0, h, 0, 0, 0, 0}),
              "CUBICSPLINE"}});
  const irvol::Scene scene = irvol::load_gltf(a.write(dir), 1.0);
  expect_vec3_eq(corners(scene, 0)[1], {h, 0, -h});  // 45 degrees, and no scaling by the shorter quaternion
}

TEST(GltfAnimations, ScaleIsInterpolatedLinearly) {
  TempDir dir;
  AnimatedScene a;
  a.animate({{1, "scale", a.times({0, 2}), a.vec3s({1, 1, 1, 3, 1, 1})}});
  a.gltf["nodes"][1]["scale"] = {7, 7, 7};  // replaced by the animation
  const fs::path file = a.write(dir);
  const irvol::Scene scene = irvol::load_gltf(file, 1.0);
  expect_vec3_eq(corners(scene, 0)[1], {9 + 2, 11, 9});
  expect_vec3_eq(corners(scene, 0)[2], {9, 12, 9});
  expect_vec3_eq(corners(irvol::load_gltf(file), 0)[1], {9 + 7, 11, 9});
}

TEST(GltfAnimations, LightsOnAnimatedNodesFollowThem) {
  TempDir dir;
  AnimatedScene a;
  a.gltf = with_lights(a.gltf, json::array({{{"type", "point"}, {"intensity", 2}}, {{"type", "directional"}}}));
  a.gltf["nodes"] =
      json::array({{{"translation", {9, 9, 9}}, {"children", {1, 2}}},
                   {{"mesh", 0}},
                   {{"translation", {0, 1, 0}}, {"extensions", {{"KHR_lights_punctual", {{"light", 0}}}}}},
                   {{"extensions", {{"KHR_lights_punctual", {{"light", 1}}}}}}});
  a.gltf["scenes"][0]["nodes"] = {0, 3};
  const float h = static_cast<float>(std::sqrt(0.5));
  a.animate({{0, "translation", a.times({0, 2}), a.vec3s({0, 0, 0, 4, 0, 0})},
             {3, "rotation", a.times({0, 2}), a.vec4s({0, 0, 0, 1, 0, h, 0, h})}});
  const fs::path file = a.write(dir);
  const irvol::Scene posed = irvol::load_gltf(file, 1.0);
  ASSERT_EQ(posed.lights.size(), 2u);
  expect_vec3_eq(posed.lights[0].position, {2, 1, 0});  // the parent's animation plus the light node's offset
  // The directional light's -Z turned 45 degrees about +y: (-sin 45, 0, -cos 45).
  expect_vec3_eq(posed.lights[1].direction, {-h, 0, -h});
  const irvol::Scene rest = irvol::load_gltf(file);
  expect_vec3_eq(rest.lights[0].position, {9, 10, 9});
  expect_vec3_eq(rest.lights[1].direction, {0, 0, -1});
}

TEST(GltfAnimations, LoadSceneForwardsTheTimeAndBuiltinScenesIgnoreIt) {
  TempDir dir;
  AnimatedScene a;
  a.animate({{0, "translation", a.times({0, 2}), a.vec3s({0, 0, 0, 4, 0, 0})}});
  const fs::path file = a.write(dir);
  expect_vec3_eq(corners(irvol::load_scene(file.string(), 1.0), 0)[0], {2, 2, 0});
  expect_vec3_eq(corners(irvol::load_scene(file.string()), 0)[0], {9, 11, 9});
  const irvol::Scene cornell = irvol::load_scene("builtin:cornell");
  const irvol::Scene cornell_at_3 = irvol::load_scene("builtin:cornell", 3.0);
  EXPECT_EQ(cornell_at_3.positions, cornell.positions);
  EXPECT_EQ(cornell_at_3.indices, cornell.indices);
  EXPECT_TRUE(cornell_at_3.animations.empty());
  for (double bad : {std::numeric_limits<double>::quiet_NaN(), std::numeric_limits<double>::infinity()}) {
    EXPECT_THROW(irvol::load_gltf(file, bad), irvol::UsageError);
    EXPECT_THROW(irvol::load_scene("builtin:cornell", bad), irvol::UsageError);
  }
}

TEST(GltfAnimations, BrokenAnimationsAreRefusedWithOrWithoutATime) {
  TempDir dir;
  const float nan = std::numeric_limits<float>::quiet_NaN();
  // Accessors 2 (times 0 and 1) and 3 (two translations) drive node 0's translation; each case breaks one thing.
  struct Case {
    std::function<void(AnimatedScene&)> mutate;
    std::string expected;
  };
  const std::vector<Case> cases = {
      {[](AnimatedScene& a) { a.gltf["animations"][0]["channels"][0]["target"]["node"] = 7; },
       "animations[0].channels[0].target.node: node 7 does not exist (2 nodes)"},
      {[](AnimatedScene& a) { a.gltf["animations"][0]["channels"][0]["target"]["node"] = 0.5; },
       "animations[0].channels[0].target.node: must be an integer index"},
      {[](AnimatedScene& a) { a.gltf["animations"][0]["channels"][0]["target"]["path"] = "color"; },
       "animations[0].channels[0].target.path: \"color\" is not translation, rotation, scale or weights"},
      {[](AnimatedScene& a) { a.gltf["animations"][0]["channels"][0]["sampler"] = 3; },
       "animations[0].channels[0].sampler: sampler 3 does not exist (1 samplers in animations[0])"},
      {[](AnimatedScene& a) { a.gltf["animations"][0]["channels"][0].erase("sampler"); },
       "animations[0].channels[0]: needs \"sampler\" (the spec requires it)"},
      {[](AnimatedScene& a) { a.gltf["animations"][0]["samplers"][0].erase("input"); },
       "animations[0].samplers[0]: needs \"input\" (the spec requires it)"},
      {[](AnimatedScene& a) { a.gltf["animations"][0].erase("samplers"); },
       "animations[0]: needs a \"samplers\" array (the spec requires it)"},
      {[](AnimatedScene& a) { a.gltf["animations"][0]["samplers"][0]["interpolation"] = "SMOOTH"; },
       "animations[0].samplers[0].interpolation: \"SMOOTH\" is not LINEAR, STEP or CUBICSPLINE"},
      {[](AnimatedScene& a) { a.gltf["animations"][0]["samplers"][0]["interpolation"] = 1; },
       "animations[0].samplers[0].interpolation: must be a string"},
      {[](AnimatedScene& a) { a.gltf["animations"][0]["samplers"][0]["input"] = 9; },
       "animations[0].samplers[0].input: accessor 9 does not exist (4 accessors)"},
      {[](AnimatedScene& a) { a.gltf["animations"][0]["samplers"][0]["input"] = 1; },
       "animations[0].samplers[0].input: accessors[1] must be SCALAR FLOAT (componentType 5126), got SCALAR "
       "componentType 5123"},
      {[](AnimatedScene& a) { a.gltf["accessors"][2]["count"] = 0; },
       "animations[0].samplers[0].input: accessors[2] has no elements; a sampler needs at least one keyframe"},
      {[nan](AnimatedScene& a) {
         a.gltf["animations"][0]["samplers"][0]["input"] = a.times({0, nan});
       },
       "animations[0].samplers[0].input: accessors[4] element 1 is not finite"},
      {[](AnimatedScene& a) {
         a.gltf["animations"][0]["samplers"][0]["input"] = a.times({-1, 1});
       },
       "animations[0].samplers[0].input: accessors[4] element 0 is -1; keyframe times must not be negative"},
      {[](AnimatedScene& a) {
         a.gltf["animations"][0]["samplers"][0]["input"] = a.times({0, 1, 1});
         a.gltf["animations"][0]["samplers"][0]["output"] = a.vec3s({0, 0, 0, 1, 1, 1, 2, 2, 2});
       },
       "animations[0].samplers[0].input: accessors[4] element 2 (1) is not greater than element 1 (1); keyframe "
       "times must increase strictly"},
      {[](AnimatedScene& a) { a.gltf["accessors"][2].erase("bufferView"); },
       "animations[0].samplers[0].input: accessors[2] has no bufferView, so its 2 times are all 0"},
      {[](AnimatedScene& a) {
         a.gltf["animations"][0]["samplers"][0]["output"] = a.vec4s({0, 0, 0, 1, 0, 0, 0, 1});
       },
       "animations[0].samplers[0].output: accessors[4] must be VEC3 FLOAT (componentType 5126) to animate "
       "nodes[0].translation (channels[0]), got VEC4 componentType 5126"},
      {[](AnimatedScene& a) {
         a.gltf["animations"][0]["samplers"][0]["output"] = a.vec3s({0, 0, 0, 1, 1, 1, 2, 2, 2});
       },
       "animations[0].samplers[0].output: accessors[4] has 3 elements, but the 2 keyframes of its input need 2"},
      {[](AnimatedScene& a) { a.gltf["animations"][0]["samplers"][0]["interpolation"] = "CUBICSPLINE"; },
       "animations[0].samplers[0].output: accessors[3] has 2 elements, but the 2 keyframes of its input need 6 (an "
       "in-tangent, a value and an out-tangent each: CUBICSPLINE)"},
      {[](AnimatedScene& a) {
         a.gltf["animations"][0]["samplers"][0]["interpolation"] = "CUBICSPLINE";
         a.gltf["animations"][0]["samplers"][0]["input"] = a.times({0});
       },
       "animations[0].samplers[0].input: accessors[4] has 1 element; CUBICSPLINE needs at least 2 keyframes"},
      {[nan](AnimatedScene& a) {
         a.gltf["animations"][0]["samplers"][0]["output"] = a.vec3s({0, 0, 0, 1, nan, 1});
       },
       "animations[0].samplers[0].output: accessors[4] element 1 has a non-finite or absurd value (magnitude above "
       "1e12)"},
      {[](AnimatedScene& a) {
         a.gltf["animations"][0]["channels"][0]["target"]["path"] = "rotation";
         a.gltf["animations"][0]["samplers"][0]["output"] = a.vec4s({0, 0, 0, 1, 0, 0, 0, 2});
       },
       "animations[0].channels[0]: keyframe 1 of nodes[0].rotation (accessors[4] element 1) is not a unit quaternion "
       "(length 2); glTF requires unit rotations"},
      {[](AnimatedScene& a) {
         a.gltf["animations"][0]["channels"][0]["target"]["path"] = "rotation";
         a.gltf["animations"][0]["samplers"][0]["output"] =
             a.add(std::vector<std::int16_t>{0, 0, 0, 32767, 0, 0, 0, 32767}, "VEC4", 5122);
       },
       "animations[0].samplers[0].output: accessors[4] must be VEC4 FLOAT, or VEC4 normalized BYTE, UNSIGNED_BYTE, "
       "SHORT or UNSIGNED_SHORT to animate nodes[0].rotation (channels[0]), got VEC4 componentType 5122"},
      {[](AnimatedScene& a) {
         a.gltf["nodes"][0].erase("translation");
         a.gltf["nodes"][0]["matrix"] = {1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1};
       },
       "animations[0].channels[0].target.node: nodes[0] has a matrix; an animated node must use translation, "
       "rotation and scale instead (the spec forbids animating a matrix)"},
      {[](AnimatedScene& a) { a.gltf["animations"][0]["channels"].push_back(a.gltf["animations"][0]["channels"][0]); },
       "animations[0].channels[1]: animates nodes[0].translation like channels[0]; one animation may animate a "
       "node's property only once"},
      {[](AnimatedScene& a) { a.gltf["accessors"][2]["count"] = 50; },
       "accessors[2]: count 50 x 4 bytes (byteOffset 0) exceeds bufferView 2 (8 bytes)"},
      {[](AnimatedScene& a) { a.gltf["accessors"][3]["count"] = 50; },
       "accessors[3]: count 50 x 12 bytes (byteOffset 0) exceeds bufferView 3 (24 bytes)"},
      {[](AnimatedScene& a) { a.gltf["bufferViews"][2]["byteOffset"] = 4000; },
       "bufferViews[2]: byteOffset 4000 + byteLength 8 exceeds buffer 0"},
      {[](AnimatedScene& a) { a.gltf["bufferViews"][2]["byteStride"] = 4; },
       "bufferViews[2].byteStride: must not be defined for animation data (accessors[2])"},
      {[](AnimatedScene& a) {
         // A sampler no channel uses is still range-checked.
         const int unused = a.vec3s({0, 0, 0, 1, 1, 1});
         a.gltf["accessors"][unused]["count"] = 5;
         a.gltf["animations"][0]["samplers"].push_back({{"input", 2}, {"output", unused}});
       },
       "accessors[4]: count 5 x 12 bytes (byteOffset 0) exceeds bufferView 4 (24 bytes)"},
  };
  for (std::size_t i = 0; i < cases.size(); ++i) {
    AnimatedScene a;
    a.animate({{0, "translation", a.times({0, 1}), a.vec3s({0, 0, 0, 1, 0, 0})}});
    cases[i].mutate(a);
    const fs::path file = a.write(dir);
    for (const std::optional<double> time : {std::optional<double>(), std::optional<double>(0.5)}) {
      std::string error;
      try {
        irvol::load_gltf(file, time);
        ADD_FAILURE() << "case " << i << " loaded: " << cases[i].expected;
      } catch (const irvol::SceneError& e) {
        error = e.what();
      }
      EXPECT_TRUE(contains(error, file.string() + ": ")) << error;
      EXPECT_TRUE(contains(error, cases[i].expected)) << "case " << i << ": " << error;
    }
  }
}

TEST(GltfAnimations, AZeroQuaternionOnTheSplineIsRefusedWhenPosed) {
  TempDir dir;
  AnimatedScene a;
  // q and -q with zero tangents: half way, the spline passes through 0.
  a.animate({{1, "rotation", a.times({0, 2}),
              a.vec4s({0, 0, 0, 0, 0, 0, 0, 1, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, -1, 0, 0, 0, 0}), "CUBICSPLINE"}});
  const fs::path file = a.write(dir);
  EXPECT_EQ(irvol::load_gltf(file, 0.5).triangle_count(), 1u);
  try {
    irvol::load_gltf(file, 1.0);
    ADD_FAILURE() << "posed through a zero quaternion";
  } catch (const irvol::SceneError& e) {
    EXPECT_TRUE(contains(e.what(), "animations[0].channels[0]: nodes[1].rotation at 1 s is a zero quaternion"))
        << e.what();
  }
}

TEST(GltfAnimations, WeightsSkinsAndOverlappingAnimationsAreWarnedAboutWhenPosed) {
  TempDir dir;
  AnimatedScene a;
  a.gltf["nodes"][1]["skin"] = 0;
  a.gltf["nodes"].push_back({{"translation", {0, 0, 5}}});  // node 2: the skin's joint
  a.gltf["nodes"][0]["children"].push_back(2);
  a.gltf["skins"] = json::array({{{"joints", {2}}}});
  a.animate({{1, "translation", a.times({0, 1}), a.vec3s({0, 0, 0, 1, 0, 0})},
             {1, "weights", a.times({0, 1}), a.add(std::vector<float>{0, 1}, "SCALAR", 5126)},
             {2, "translation", a.times({0, 1}), a.vec3s({0, 0, 0, 0, 1, 0})},
             {0, "translation", a.times({0, 1}), a.vec3s({0, 0, 0, 1, 0, 0})}},
            "wave");
  a.animate({{0, "translation", a.times({0, 1}), a.vec3s({0, 0, 0, 0, 3, 0})}});
  const fs::path file = a.write(dir);
  // tinygltf notes each time that the skin has no inverseBindMatrices (which irvol does not read either).
  auto irvol_warnings = [](const irvol::Scene& scene) {
    std::vector<std::string> warnings;
    for (const std::string& w : scene.warnings) {
      if (!contains(w, "tinygltf: ")) warnings.push_back(w);
    }
    return warnings;
  };
  const irvol::Scene posed = irvol::load_gltf(file, 1.0);
  // The skinned node stays where it rests, under its parent, whose later animation wins.
  expect_vec3_eq(corners(posed, 0)[0], {0, 3 + 2, 0});
  const std::vector<std::string> warnings = irvol_warnings(posed);
  const std::vector<std::string> expected = {
      "animations[0] (\"wave\"): channels[0] animates nodes[1], which has a skin; skinning is not supported, so the "
      "channel is ignored and the mesh keeps its rest pose",
      "animations[0] (\"wave\"): channels[1] animates nodes[1].weights (morph targets), which irvol does not "
      "support; the mesh keeps its rest shape",
      "animations[0] (\"wave\"): moves joints of skins[0], the skin of nodes[1]; skinning is not supported, so that "
      "mesh keeps its rest pose",
      "nodes[0].translation: animated by animations[0] (\"wave\") and by animations[1]; the later in the file, "
      "animations[1], is used",
  };
  for (const std::string& warning : expected) {
    EXPECT_NE(std::find(warnings.begin(), warnings.end(), warning), warnings.end()) << "missing: " << warning;
  }
  EXPECT_EQ(warnings.size(), expected.size());
  const irvol::Scene rest = irvol::load_gltf(file);
  EXPECT_TRUE(irvol_warnings(rest).empty()) << "without a time nothing is posed, so nothing is left out";
  expect_vec3_eq(corners(rest, 0)[0], {9, 11, 9});
}

TEST(GltfAnimations, ChannelsWithoutATargetNodeAreIgnored) {
  TempDir dir;
  AnimatedScene a;
  a.animate({{0, "translation", a.times({0, 1}), a.vec3s({0, 0, 0, 1, 0, 0})}});
  a.gltf["animations"][0]["channels"][0]["target"].erase("node");
  const irvol::Scene scene = irvol::load_gltf(a.write(dir), 1.0);
  expect_vec3_eq(corners(scene, 0)[0], {9, 11, 9});
  ASSERT_EQ(scene.animations.size(), 1u);
  EXPECT_EQ(scene.animations[0].channel_count, 1u);
}

// The nodes a viewer moves by hand: the glTF hierarchy as visited (parents first, each with the vertices and lights
// it placed and its origin), the built-in Cornell box's room and blocks; move_node moves a node with everything
// below it, turned about its origin, and nothing else.
TEST(SceneNodes, RecordTheHierarchyAndMoveANodeWithItsChildren) {
  const irvol::test::TempDir dir("nodes");
  const fs::path file = irvol::test::write_carried_block_scene(dir.path());
  const irvol::Scene scene = irvol::load_gltf(file);
  ASSERT_EQ(scene.nodes.size(), 5u);
  std::size_t vertices = 0;
  for (const irvol::SceneNode& n : scene.nodes) vertices += n.vertex_count;
  EXPECT_EQ(vertices, scene.positions.size());
  const irvol::SceneNode& parent = scene.nodes[1];
  const irvol::SceneNode& child = scene.nodes[2];
  EXPECT_EQ(parent.name, "node 1");
  EXPECT_EQ(parent.vertex_count, 0u);
  EXPECT_EQ(child.parent, 1);
  EXPECT_EQ(child.vertex_count, 8u);
  EXPECT_EQ(scene.nodes[3].light_count, 1u);
  EXPECT_EQ(parent.origin, glm::vec3(-1.0f, 0.0f, 0.0f));

  irvol::Scene moved = scene;
  irvol::move_node(moved, 1, glm::vec3(0.5f, 0.0f, 0.0f), 0.0f);
  for (std::size_t v = 0; v < scene.positions.size(); ++v) {
    const bool in_child = v >= child.first_vertex && v < child.first_vertex + child.vertex_count;
    EXPECT_EQ(moved.positions[v], in_child ? scene.positions[v] + glm::vec3(0.5f, 0.0f, 0.0f) : scene.positions[v]);
  }
  // A quarter turn about the parent's origin takes the child's offset (+0.6 along x) to -z.
  irvol::Scene turned = scene;
  irvol::move_node(turned, 1, glm::vec3(0.0f), 1.5707963267948966f);
  glm::vec3 before(0.0f), after(0.0f);
  for (std::size_t v = child.first_vertex; v < child.first_vertex + child.vertex_count; ++v) {
    before += scene.positions[v] / 8.0f;
    after += turned.positions[v] / 8.0f;
  }
  EXPECT_NEAR(before.x - parent.origin.x, 0.6f, 1e-5f);
  EXPECT_NEAR(after.x - parent.origin.x, 0.0f, 1e-5f);
  EXPECT_NEAR(after.z - parent.origin.z, -0.6f, 1e-5f);
  EXPECT_THROW(irvol::move_node(turned, 5, glm::vec3(1.0f), 0.0f), irvol::UsageError);

  const irvol::Scene cornell = irvol::builtin_scene("cornell");
  ASSERT_EQ(cornell.nodes.size(), 3u);
  EXPECT_EQ(cornell.nodes[2].name, "tall block");
  EXPECT_EQ(cornell.nodes[0].vertex_count + cornell.nodes[1].vertex_count + cornell.nodes[2].vertex_count,
            cornell.positions.size());
}

// The grid of a scene that moves is fitted to the bounds of all its poses: they hold every pose's bounds over the
// animation's range (the block carried from x = -1 to +1).
TEST(SceneNodes, AnimationBoundsHoldEveryPose) {
  const irvol::test::TempDir dir("animation-bounds");
  const fs::path file = irvol::test::write_carried_block_scene(dir.path());
  const irvol::Bounds all = irvol::animation_bounds(file.string());
  for (const double t : {0.0, 0.37, 1.0, 1.5, 2.0, 5.0}) {
    const irvol::Bounds b = irvol::load_gltf(file, t).bounds();
    for (int a = 0; a < 3; ++a) {
      EXPECT_LE(all.lo[a], b.lo[a] + 1e-6f) << "t " << t << " axis " << a;
      EXPECT_GE(all.hi[a], b.hi[a] - 1e-6f) << "t " << t << " axis " << a;
    }
  }
  const irvol::Bounds cornell = irvol::animation_bounds("builtin:cornell");
  EXPECT_EQ(cornell.lo, irvol::builtin_scene("cornell").bounds().lo);
  EXPECT_THROW(irvol::gltf_animation_bounds(file, 1), irvol::UsageError);
}

}  // namespace
