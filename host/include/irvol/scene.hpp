// Scenes: world-space triangle soups with diffuse (optionally emissive) materials and punctual lights.
#pragma once
#include <cstdint>
#include <filesystem>
#include <optional>
#include <string>
#include <vector>

#include <glm/vec3.hpp>

namespace irvol {

/// Axis-aligned box; empty() until a point is added.
struct Bounds {
  glm::vec3 lo{1e30f};
  glm::vec3 hi{-1e30f};
  bool empty() const { return lo.x > hi.x || lo.y > hi.y || lo.z > hi.z; }
  void add(const glm::vec3& p);
  glm::vec3 extent() const { return empty() ? glm::vec3(0.0f) : hi - lo; }
};

/// A diffuse material; base_color is linear RGB reflectance (glTF baseColorFactor.rgb).
struct Material {
  std::string name;
  glm::vec3 base_color{1.0f};
  /// Emitted radiance, linear RGB (glTF emissiveFactor times KHR_materials_emissive_strength); the surface emits
  /// it as a Lambertian emitter from its front side (both sides when double-sided), an exitance of pi times it.
  glm::vec3 emission{0.0f};
  /// glTF doubleSided: the surface faces both ways (reflects and emits on both sides); otherwise only towards
  /// the normal of its counter-clockwise winding.
  bool double_sided = false;
};

/// The kinds of KHR_lights_punctual, plus the samples that stand in for emissive surfaces in direct light.
enum class LightType {
  Point,        ///< intensity in all directions
  Spot,         ///< a point light masked to a cone around `direction` (KHR_lights_punctual's falloff)
  Directional,  ///< parallel light travelling along `direction`; `color` is the irradiance at normal incidence
  Emitter,      ///< a piece of an emissive surface: intensity color * max(0, cos) around `direction` (its normal)
};

/// "point", "spot", "directional", "emitter".
std::string to_string(LightType type);

/// A light: HDR colour already multiplied by its intensity (candela for point, spot and emitter lights: the
/// intensity along the axis; lux for directional lights).
struct Light {
  std::string name;
  glm::vec3 position{0.0f};  ///< world position (not used by directional lights)
  glm::vec3 color{1.0f};
  LightType type = LightType::Point;
  glm::vec3 direction{0.0f, 0.0f, -1.0f};  ///< unit: where a spot or directional light shines; an emitter's normal
  float range = 0.0f;                      ///< glTF range: 0 is unlimited, else the light ends smoothly there
  float inner_cone = 0.0f;                 ///< spot: radians, 0 <= inner < outer <= pi/2
  float outer_cone = 0.7853981633974483f;  ///< spot: radians (glTF's default pi/4)
  /// Emitter: the radius of a disk of the emitting area it stands for, which the renderer softens its shadows to
  /// (0: a point, hard shadows). The light's delivery (incident_light) does not depend on it.
  float radius = 0.0f;
};

/// What one light delivers at a world point: the unit direction from the point towards the light, the distance
/// to it (infinite for directional lights), and the irradiance on a surface facing the light (normal along
/// `to_light`). The irradiance on a surface with unit normal n is `irradiance * max(0, dot(n, to_light))`
/// (|dot| for a double-sided one), times the light's visibility.
struct IncidentLight {
  glm::vec3 to_light{0.0f};
  float distance = 0.0f;
  glm::vec3 irradiance{0.0f};
};

/// The definition every consumer (radiosity, the device's direct light, the renderer's shaders) follows:
/// - point: I / d^2;
/// - spot: I / d^2 times KHR_lights_punctual's cone falloff, t^2 with
///   t = clamp((cos(angle to axis) - cos outer) / max(1e-3, cos inner - cos outer), 0, 1);
/// - directional: E along -direction, from infinitely far;
/// - emitter: I max(0, cos(angle to its normal)) / d^2;
/// - with a range r > 0 (not directional), times the spec's smooth window clamp(1 - (d / r)^4, 0, 1).
/// A point at the light's position (d = 0) receives nothing.
IncidentLight incident_light(const Light& light, const glm::vec3& point);

/// One glTF animation as the file describes it (what posing at a time chooses from).
struct SceneAnimation {
  std::string name;                ///< the file's name for it, or "animation N" (N its index in the file)
  double start = 0.0;              ///< seconds: the earliest keyframe time of its samplers (0 without samplers)
  double end = 0.0;                ///< seconds: the latest keyframe time of its samplers
  std::size_t channel_count = 0;  ///< channels, as in the file (also those irvol ignores)
};

/// A node of the scene as it was flattened: what a viewer lists to move by hand (move_node).
struct SceneNode {
  std::string name;               ///< the file's name for it, or "node N" (N its index in the file)
  int parent = -1;                ///< index into Scene::nodes; -1 for a root
  glm::vec3 origin{0.0f};         ///< world position of its origin (the pivot move_node turns it about)
  std::size_t first_vertex = 0;   ///< the positions its own meshes placed: [first_vertex, first_vertex + count)
  std::size_t vertex_count = 0;
  std::size_t first_light = 0;    ///< the punctual lights it placed
  std::size_t light_count = 0;
};

/// A scene flattened to world space: every triangle of every node, transforms applied.
struct Scene {
  std::string name;                              ///< file path or "builtin:NAME"
  std::vector<glm::vec3> positions;              ///< world-space vertex positions
  std::vector<std::uint32_t> indices;            ///< three per triangle, into positions
  std::vector<std::uint32_t> triangle_material;  ///< one per triangle, into materials
  std::vector<Material> materials;               ///< never empty once loaded (a default white one)
  std::vector<Light> lights;          ///< punctual lights (never of type Emitter: emissive materials emit instead)
  std::vector<std::string> warnings;  ///< things skipped while loading (non-triangle primitives, ...)
  std::vector<SceneAnimation> animations;  ///< the file's animations, in file order (posed or not)
  std::vector<SceneNode> nodes;  ///< the nodes visited, parents before their children (built-in scenes: their parts)

  std::size_t triangle_count() const { return indices.size() / 3; }
  /// Bounds of the vertices that triangles actually use.
  Bounds bounds() const;
};

/// Appends an axis-aligned box [lo, hi] of material `material`: 8 vertices and 12 triangles, each face wound
/// counter-clockwise seen from outside (its normal points out).
void append_box(Scene& scene, const glm::vec3& lo, const glm::vec3& hi, std::uint32_t material);

/// Moves node `node` of `scene` with everything below it: turned by `yaw` radians about the vertical (+y) through
/// its origin, then shifted by `offset` (world units); its vertices, and its punctual lights' positions and
/// directions. UsageError for a node that does not exist.
void move_node(Scene& scene, std::size_t node, const glm::vec3& offset, float yaw);

/// True when some material emits and some triangle uses it.
bool has_emissive_surfaces(const Scene& scene);

/// A warning for a scene whose lights can light no surface's lit side, or empty. A triangle faces a point or
/// spot light when the light's position lies strictly in front of the triangle's plane, a directional light when
/// dot(normal, -direction) > 0; only the front (counter-clockwise) side counts, both sides for a double-sided
/// material. Empty too when the scene has no lights, no triangle with an area, or an emissive surface (that
/// surface faces its own light). Exporters that flip the winding produce such scenes, which then stay dark.
std::string lights_facing_report(const Scene& scene);

/// The emissive triangles as emitter lights for direct lighting: each emitting face of each emissive triangle is
/// cut into n x n similar pieces, n the smallest count that leaves no edge longer than `spacing` (world units,
/// > 0), at most `max_per_triangle` pieces per side; each piece is an Emitter at its centroid with intensity
/// emission * piece area along its normal (a double-sided triangle gives one per side). Together they give the
/// exact irradiance of the surface in the limit of small pieces.
std::vector<Light> emitter_lights(const Scene& scene, float spacing, int max_per_triangle = 64);

/// Loads a .gltf (external or data-URI buffers) or .glb file. Checks every range itself and never decodes
/// images; throws SceneError naming the file and JSON path on anything invalid, animations included.
/// Without a time the nodes keep their own transforms (the rest pose). With a time T (seconds), every
/// animation is evaluated at T clamped to its own [start, end] and the animated translation, rotation and
/// scale replace the nodes' own before flattening; a later animation overrides an earlier one on the same
/// node property (with a warning). Morph-target weights and skinned nodes keep their rest pose (with a
/// warning). Throws UsageError for a time that is not finite.
Scene load_gltf(const std::filesystem::path& path, std::optional<double> time = std::nullopt);

/// The bounds of a glTF file's scene over its animations: the union of its poses at `samples` evenly spaced times
/// from the earliest animation's start to the latest one's end (the rest pose's bounds without animations). The
/// grid of a scene that moves is fitted to them, so that every pose is voxelized into the same grid. Reads the file
/// once.
Bounds gltf_animation_bounds(const std::filesystem::path& path, int samples = 65);
/// gltf_animation_bounds for "builtin:NAME" (which has no animations: its bounds) or a glTF path.
Bounds animation_bounds(const std::string& spec);

/// Names accepted by builtin_scene(): "cornell", "corridor".
std::vector<std::string> builtin_scene_names();

/// Builds a built-in scene by name (without the "builtin:" prefix); throws UsageError for unknown names.
Scene builtin_scene(const std::string& name);

/// Loads "builtin:NAME" or a glTF path, posed at `time` as load_gltf does (built-in scenes have no
/// animations: a time changes nothing there, but must still be finite).
Scene load_scene(const std::string& spec, std::optional<double> time = std::nullopt);

/// Throws SceneError naming the scene when it has no surface to voxelize: no triangles at all ("the scene has
/// no triangles to voxelize"), or only triangles of zero area, points and segments ("all N triangles have zero
/// area (degenerate mesh)"). Returns normally as soon as one triangle has an area.
void check_has_surface(const Scene& scene);

}  // namespace irvol
