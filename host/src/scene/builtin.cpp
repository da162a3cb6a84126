// Built-in scenes, built in code from published numbers (cornell) or a documented layout (corridor).
#include <cstdint>
#include <string>
#include <vector>

#include <glm/vec3.hpp>

#include "irvol/error.hpp"
#include "irvol/scene.hpp"

namespace irvol {
namespace {

/// Appends triangles to a scene; vertices are not shared between calls.
class SceneBuilder {
 public:
  explicit SceneBuilder(Scene& scene) : scene_(scene) {}

  std::uint32_t add_material(const std::string& name, const glm::vec3& base_color,
                             const glm::vec3& emission = glm::vec3(0.0f)) {
    scene_.materials.push_back({name, base_color, emission, false});
    return static_cast<std::uint32_t>(scene_.materials.size() - 1);
  }

  /// A planar quad given in order around its edge, as the triangles (a, b, c) and (a, c, d).
  void add_quad(const glm::vec3& a, const glm::vec3& b, const glm::vec3& c, const glm::vec3& d,
                std::uint32_t material) {
    const std::uint32_t first = push_vertices({a, b, c, d});
    add_triangle(first, first + 1, first + 2, material);
    add_triangle(first, first + 2, first + 3, material);
  }

  /// A closed axis-aligned box [lo, hi] as 12 triangles wound counter-clockwise seen from outside.
  void add_box(const glm::vec3& lo, const glm::vec3& hi, std::uint32_t material) {
    // Corner c has x from bit 0, y from bit 1, z from bit 2 (0 = lo, 1 = hi).
    std::vector<glm::vec3> corners;
    for (int c = 0; c < 8; ++c) {
      corners.emplace_back((c & 1) ? hi.x : lo.x, (c & 2) ? hi.y : lo.y, (c & 4) ? hi.z : lo.z);
    }
    const std::uint32_t first = push_vertices(corners);
    // Each face as four corners counter-clockwise seen from outside.
    static const int kFaces[6][4] = {
        {0, 4, 6, 2},  // -x
        {1, 3, 7, 5},  // +x
        {0, 1, 5, 4},  // -y
        {2, 6, 7, 3},  // +y
        {0, 2, 3, 1},  // -z
        {4, 5, 7, 6},  // +z
    };
    for (const auto& face : kFaces) {
      add_triangle(first + static_cast<std::uint32_t>(face[0]), first + static_cast<std::uint32_t>(face[1]),
                   first + static_cast<std::uint32_t>(face[2]), material);
      add_triangle(first + static_cast<std::uint32_t>(face[0]), first + static_cast<std::uint32_t>(face[2]),
                   first + static_cast<std::uint32_t>(face[3]), material);
    }
  }

  void add_light(const std::string& name, const glm::vec3& position, const glm::vec3& color) {
    scene_.lights.push_back({name, position, color});
  }

 private:
  std::uint32_t push_vertices(const std::vector<glm::vec3>& vertices) {
    const auto first = static_cast<std::uint32_t>(scene_.positions.size());
    scene_.positions.insert(scene_.positions.end(), vertices.begin(), vertices.end());
    return first;
  }
  void add_triangle(std::uint32_t a, std::uint32_t b, std::uint32_t c, std::uint32_t material) {
    scene_.indices.insert(scene_.indices.end(), {a, b, c});
    scene_.triangle_material.push_back(material);
  }
  Scene& scene_;
};

/// The real Cornell box (Cornell University Program of Computer Graphics, "Cornell Box Data"), as recorded
/// in ../shared/data/cornell-box.md: millimetres, open towards -z. 19 quads (floor, ceiling as four quads
/// around the light, back wall, green wall, red wall, the top and four sides of each block (the blocks have no
/// bottom face), and the light), so 38 triangles. Reflectances are the Mitsuba RGB stand-ins of the measured spectra.
/// The light is the published 130 x 105 mm quad, emitting the Mitsuba emission RGB as radiance downwards (an emissive
/// surface with the measured reflectance 0.78); it is coplanar with the ceiling, so the ceiling is four quads
/// around it and nothing overlaps. The scene has no punctual light. The point light that stood in for the quad
/// before, 8.8 mm under its centre with the emission RGB as its intensity, is
/// `--light 278,540,279.5,18.387,10.9873,2.75357`; one as bright as the quad straight below it (emission x area,
/// 13650 mm^2) is `--light 278,540,279.5,250983,149977,37586`.
Scene cornell_box() {
  Scene scene;
  scene.name = "builtin:cornell";
  SceneBuilder b(scene);
  const std::uint32_t white = b.add_material("white", {0.885809f, 0.698859f, 0.666422f});
  const std::uint32_t red = b.add_material("red", {0.570068f, 0.0430135f, 0.0443706f});
  const std::uint32_t green = b.add_material("green", {0.105421f, 0.37798f, 0.076425f});
  const std::uint32_t light = b.add_material("light", glm::vec3(0.78f), {18.387f, 10.9873f, 2.75357f});

  enum Surface { White, Red, Green, Light };
  struct Quad {
    Surface surface;
    float corners[4][3];  // (x, y, z) in order around the edge, as listed in the data file
  };
  static const Quad kQuads[] = {
      // Room: floor, ceiling, back wall, green (x = 0) wall, red (x ~ 556) wall.
      {White, {{552.8f, 0.0f, 0.0f}, {0.0f, 0.0f, 0.0f}, {0.0f, 0.0f, 559.2f}, {549.6f, 0.0f, 559.2f}}},
      // The ceiling around the light's hole (x 213 .. 343, z 227 .. 332), wound as the published ceiling quad
      // (556, 548.8, 0) (556, 548.8, 559.2) (0, 548.8, 559.2) (0, 548.8, 0), facing down.
      {White, {{556.0f, 548.8f, 0.0f}, {556.0f, 548.8f, 227.0f}, {0.0f, 548.8f, 227.0f}, {0.0f, 548.8f, 0.0f}}},
      {White, {{556.0f, 548.8f, 332.0f}, {556.0f, 548.8f, 559.2f}, {0.0f, 548.8f, 559.2f}, {0.0f, 548.8f, 332.0f}}},
      {White, {{213.0f, 548.8f, 227.0f}, {213.0f, 548.8f, 332.0f}, {0.0f, 548.8f, 332.0f}, {0.0f, 548.8f, 227.0f}}},
      {White, {{556.0f, 548.8f, 227.0f}, {556.0f, 548.8f, 332.0f}, {343.0f, 548.8f, 332.0f}, {343.0f, 548.8f, 227.0f}}},
      // The light quad, as published.
      {Light, {{343.0f, 548.8f, 227.0f}, {343.0f, 548.8f, 332.0f}, {213.0f, 548.8f, 332.0f}, {213.0f, 548.8f, 227.0f}}},
      {White, {{549.6f, 0.0f, 559.2f}, {0.0f, 0.0f, 559.2f}, {0.0f, 548.8f, 559.2f}, {556.0f, 548.8f, 559.2f}}},
      {Green, {{0.0f, 0.0f, 559.2f}, {0.0f, 0.0f, 0.0f}, {0.0f, 548.8f, 0.0f}, {0.0f, 548.8f, 559.2f}}},
      {Red, {{552.8f, 0.0f, 0.0f}, {549.6f, 0.0f, 559.2f}, {556.0f, 548.8f, 559.2f}, {556.0f, 548.8f, 0.0f}}},
      // Short block: top at y = 165, then its four sides.
      {White, {{130.0f, 165.0f, 65.0f}, {82.0f, 165.0f, 225.0f}, {240.0f, 165.0f, 272.0f}, {290.0f, 165.0f, 114.0f}}},
      {White, {{290.0f, 0.0f, 114.0f}, {290.0f, 165.0f, 114.0f}, {240.0f, 165.0f, 272.0f}, {240.0f, 0.0f, 272.0f}}},
      {White, {{130.0f, 0.0f, 65.0f}, {130.0f, 165.0f, 65.0f}, {290.0f, 165.0f, 114.0f}, {290.0f, 0.0f, 114.0f}}},
      {White, {{82.0f, 0.0f, 225.0f}, {82.0f, 165.0f, 225.0f}, {130.0f, 165.0f, 65.0f}, {130.0f, 0.0f, 65.0f}}},
      {White, {{240.0f, 0.0f, 272.0f}, {240.0f, 165.0f, 272.0f}, {82.0f, 165.0f, 225.0f}, {82.0f, 0.0f, 225.0f}}},
      // Tall block: top at y = 330, then its four sides.
      {White, {{423.0f, 330.0f, 247.0f}, {265.0f, 330.0f, 296.0f}, {314.0f, 330.0f, 456.0f}, {472.0f, 330.0f, 406.0f}}},
      {White, {{423.0f, 0.0f, 247.0f}, {423.0f, 330.0f, 247.0f}, {472.0f, 330.0f, 406.0f}, {472.0f, 0.0f, 406.0f}}},
      {White, {{472.0f, 0.0f, 406.0f}, {472.0f, 330.0f, 406.0f}, {314.0f, 330.0f, 456.0f}, {314.0f, 0.0f, 456.0f}}},
      {White, {{314.0f, 0.0f, 456.0f}, {314.0f, 330.0f, 456.0f}, {265.0f, 330.0f, 296.0f}, {265.0f, 0.0f, 296.0f}}},
      {White, {{265.0f, 0.0f, 296.0f}, {265.0f, 330.0f, 296.0f}, {423.0f, 330.0f, 247.0f}, {423.0f, 0.0f, 247.0f}}},
  };
  const std::uint32_t materials[] = {white, red, green, light};
  // The room's nine quads, then each block's five: three parts a viewer can move.
  static_assert(sizeof(kQuads) / sizeof(kQuads[0]) == 19, "the room's 9 quads and the blocks' 5 each");
  const std::size_t part_quads[3][2] = {{0, 9}, {9, 14}, {14, 19}};
  const char* part_names[3] = {"room", "short block", "tall block"};
  for (int part = 0; part < 3; ++part) {
    SceneNode node;
    node.name = part_names[part];
    node.first_vertex = scene.positions.size();
    Bounds footprint;
    for (std::size_t quad = part_quads[part][0]; quad < part_quads[part][1]; ++quad) {
      const Quad& q = kQuads[quad];
      auto corner = [&q](int c) { return glm::vec3(q.corners[c][0], q.corners[c][1], q.corners[c][2]); };
      b.add_quad(corner(0), corner(1), corner(2), corner(3), materials[q.surface]);
      for (int c = 0; c < 4; ++c) footprint.add(corner(c));
    }
    node.vertex_count = scene.positions.size() - node.first_vertex;
    // A block turns about the centre of its base.
    node.origin = glm::vec3(0.5f * (footprint.lo.x + footprint.hi.x), footprint.lo.y, 0.5f * (footprint.lo.z + footprint.hi.z));
    scene.nodes.push_back(node);
  }

  return scene;
}

/// A thesis-style test of light flowing around corners (thesis figures 3.1-3.3: three coloured lights in a
/// maze, "the green light is able to flow around the corner"). Metres, y up; outer size 10 x 3 x 10.
///
/// Seen from above (x to the right, z downwards), a serpentine corridor of three legs (2.9, 3.0 and 2.9 m
/// wide), separated by two inner walls that each leave a 2.7 m gap at alternate ends:
///
///     z=0   +-------------------------------+
///           |  G                            |   leg A: z 0.3 .. 3.2, green light at its closed (left) end
///     z=3.2 |=======================        |   inner wall 1: x 0 .. 7
///           |               R               |   leg B: z 3.5 .. 6.5, red light near its middle
///     z=6.5 |         ======================|   inner wall 2: x 3 .. 10
///           |                            B  |   leg C: z 6.8 .. 9.7, blue light at its closed (right) end
///     z=10  +-------------------------------+
///
/// Every wall, the floor and the ceiling are closed boxes (12 triangles each), at least 0.2 m (more than one
/// cell at resolution 64) thick, so they voxelize as solid slabs. Green must turn the end of wall 1 to reach
/// leg B and both walls to reach leg C; blue must turn the end of wall 2 to reach leg B.
Scene corridor() {
  Scene scene;
  scene.name = "builtin:corridor";
  SceneBuilder b(scene);
  const std::uint32_t wall = b.add_material("white wall", {0.8f, 0.8f, 0.8f});
  const std::uint32_t grey = b.add_material("grey floor", {0.5f, 0.5f, 0.5f});
  const std::uint32_t inner = b.add_material("ochre wall", {0.8f, 0.6f, 0.3f});

  b.add_box({0.0f, 0.0f, 0.0f}, {10.0f, 0.2f, 10.0f}, grey);  // floor slab
  b.add_box({0.0f, 2.8f, 0.0f}, {10.0f, 3.0f, 10.0f}, wall);  // ceiling slab
  b.add_box({0.0f, 0.2f, 0.0f}, {10.0f, 2.8f, 0.3f}, wall);   // outer wall, z = 0 side
  b.add_box({0.0f, 0.2f, 9.7f}, {10.0f, 2.8f, 10.0f}, wall);  // outer wall, z = 10 side
  b.add_box({0.0f, 0.2f, 0.3f}, {0.3f, 2.8f, 9.7f}, wall);    // outer wall, x = 0 side
  b.add_box({9.7f, 0.2f, 0.3f}, {10.0f, 2.8f, 9.7f}, wall);   // outer wall, x = 10 side
  b.add_box({0.3f, 0.2f, 3.2f}, {7.0f, 2.8f, 3.5f}, inner);   // inner wall 1, open at x 7 .. 9.7
  b.add_box({3.0f, 0.2f, 6.5f}, {9.7f, 2.8f, 6.8f}, inner);   // inner wall 2, open at x 0.3 .. 3

  // Lights at 1.4 m, and red off the footprint's centre (5, 5): the grid's centre planes are cell boundaries
  // whenever a grid size is even, and a light exactly on one would sit in whichever cell rounding picks.
  b.add_light("green light", {1.5f, 1.4f, 1.75f}, {0.4f, 4.0f, 0.4f});
  b.add_light("red light", {5.4f, 1.4f, 4.9f}, {4.0f, 0.4f, 0.4f});
  b.add_light("blue light", {8.5f, 1.4f, 8.25f}, {0.4f, 0.4f, 4.0f});
  return scene;
}

}  // namespace

std::vector<std::string> builtin_scene_names() { return {"cornell", "corridor"}; }

Scene builtin_scene(const std::string& name) {
  if (name == "cornell") return cornell_box();
  if (name == "corridor") return corridor();
  std::string valid;
  for (const std::string& n : builtin_scene_names()) valid += (valid.empty() ? "" : ", ") + n;
  throw UsageError("unknown built-in scene \"" + name + "\" (valid names: " + valid + ")");
}

}  // namespace irvol
