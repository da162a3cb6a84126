#include "animated_scene.hpp"

#include <cmath>
#include <cstdint>
#include <fstream>
#include <string>

#include <nlohmann/json.hpp>

namespace irvol::test {

std::filesystem::path write_carried_block_scene(const std::filesystem::path& dir) {
  const float cube[8][3] = {{-0.5f, -0.5f, -0.5f}, {0.5f, -0.5f, -0.5f}, {0.5f, 0.5f, -0.5f}, {-0.5f, 0.5f, -0.5f},
                            {-0.5f, -0.5f, 0.5f},  {0.5f, -0.5f, 0.5f},  {0.5f, 0.5f, 0.5f},  {-0.5f, 0.5f, 0.5f}};
  const std::uint16_t faces[36] = {0, 2, 1, 0, 3, 2, 4, 5, 6, 4, 6, 7, 0, 1, 5, 0, 5, 4,
                                   3, 6, 2, 3, 7, 6, 0, 4, 7, 0, 7, 3, 1, 2, 6, 1, 6, 5};
  const float times[2] = {0.0f, 2.0f};
  const float moves[2][3] = {{-1.0f, 0.0f, 0.0f}, {1.0f, 0.0f, 0.3f}};
  const float h = std::sqrt(0.5f);
  const float turns[2][4] = {{0.0f, 0.0f, 0.0f, 1.0f}, {0.0f, h, 0.0f, h}};
  std::string bytes(reinterpret_cast<const char*>(cube), sizeof(cube));
  bytes.append(reinterpret_cast<const char*>(faces), sizeof(faces));
  bytes.append(reinterpret_cast<const char*>(times), sizeof(times));
  bytes.append(reinterpret_cast<const char*>(moves), sizeof(moves));
  bytes.append(reinterpret_cast<const char*>(turns), sizeof(turns));
  std::ofstream(dir / "carried.bin", std::ios::binary) << bytes;
  nlohmann::json gltf = {
      {"asset", {{"version", "2.0"}}},
      {"extensionsUsed", {"KHR_lights_punctual"}},
      {"extensions", {{"KHR_lights_punctual", {{"lights", {{{"type", "point"}, {"intensity", 40.0}}}}}}}},
      {"scene", 0},
      {"scenes", {{{"nodes", {0, 1, 3, 4}}}}},
      {"nodes",
       {{{"mesh", 0}, {"scale", {6.0, 0.2, 4.0}}, {"translation", {0.0, -0.1, 0.0}}},
        {{"children", {2}}, {"translation", {-1.0, 0.0, 0.0}}},
        {{"mesh", 0}, {"translation", {0.6, 0.5, 0.0}}, {"scale", {0.8, 1.0, 0.6}}},
        {{"translation", {0.0, 3.0, 0.0}}, {"extensions", {{"KHR_lights_punctual", {{"light", 0}}}}}},
        {{"mesh", 0}, {"scale", {0.2, 2.0, 4.0}}, {"translation", {-3.1, 1.0, 0.0}}}}},
      {"meshes", {{{"primitives", {{{"attributes", {{"POSITION", 0}}}, {"indices", 1}}}}}}},
      {"buffers", {{{"uri", "carried.bin"}, {"byteLength", bytes.size()}}}},
      {"bufferViews",
       {{{"buffer", 0}, {"byteOffset", 0}, {"byteLength", 96}},
        {{"buffer", 0}, {"byteOffset", 96}, {"byteLength", 72}},
        {{"buffer", 0}, {"byteOffset", 168}, {"byteLength", 8}},
        {{"buffer", 0}, {"byteOffset", 176}, {"byteLength", 24}},
        {{"buffer", 0}, {"byteOffset", 200}, {"byteLength", 32}}}},
      {"accessors",
       {{{"bufferView", 0}, {"componentType", 5126}, {"count", 8}, {"type", "VEC3"},
         {"min", {-0.5, -0.5, -0.5}}, {"max", {0.5, 0.5, 0.5}}},
        {{"bufferView", 1}, {"componentType", 5123}, {"count", 36}, {"type", "SCALAR"}},
        {{"bufferView", 2}, {"componentType", 5126}, {"count", 2}, {"type", "SCALAR"}, {"min", {0.0}}, {"max", {2.0}}},
        {{"bufferView", 3}, {"componentType", 5126}, {"count", 2}, {"type", "VEC3"}},
        {{"bufferView", 4}, {"componentType", 5126}, {"count", 2}, {"type", "VEC4"}}}}};
  nlohmann::json carry = {{"name", "carry"}};
  carry["samplers"] = nlohmann::json::array({{{"input", 2}, {"output", 3}, {"interpolation", "LINEAR"}},
                                             {{"input", 2}, {"output", 4}, {"interpolation", "LINEAR"}}});
  carry["channels"] = nlohmann::json::array({{{"sampler", 0}, {"target", {{"node", 1}, {"path", "translation"}}}},
                                             {{"sampler", 1}, {"target", {{"node", 1}, {"path", "rotation"}}}}});
  gltf["animations"] = nlohmann::json::array({carry});
  const std::filesystem::path file = dir / "carried.gltf";
  std::ofstream(file) << gltf.dump(1);
  return file;
}

}  // namespace irvol::test
