#include "renderer.hpp"

#include <algorithm>
#include <array>
#include <cmath>
#include <cstring>
#include <iostream>
#include <numeric>

#include <glm/geometric.hpp>
#include <glm/gtc/matrix_transform.hpp>
#include <glm/gtc/type_ptr.hpp>
#include <glm/mat4x4.hpp>

#include "irvol/error.hpp"
#include "irvol/gather.hpp"

namespace irvol::viewer {

std::string to_string(LightingMode mode) {
  switch (mode) {
    case LightingMode::Volume:
      return "volume";
    case LightingMode::Direct:
      return "direct";
    case LightingMode::DirectAndVolume:
      return "both";
  }
  return "both";
}

std::string to_string(ToneMap tone_map) {
  switch (tone_map) {
    case ToneMap::Filmic:
      return "filmic";
    case ToneMap::Reinhard:
      return "reinhard";
    case ToneMap::Clamp:
      return "clamp";
  }
  return "filmic";
}

namespace {

constexpr GLuint kLightUnit = 0;
constexpr GLuint kSolidUnit = 1;
constexpr GLuint kFirstShadowUnit = 2;
constexpr GLuint kRadianceUnit = 10;
constexpr GLuint kVisibilityUnit = 11;
constexpr GLuint kOrthoShadowUnit = 12;  // under GL 3.3's 16 units, with the 8 cube maps
constexpr GLuint kFirstGatherUnit = 13;  // 13, 14, 15: the gather field's R, G and B coefficients

/// A unit cube (-1..1) as 36 vertices of position and face normal.
std::vector<float> unit_cube() {
  std::vector<float> v;
  for (int axis = 0; axis < 3; ++axis) {
    for (float side : {-1.0f, 1.0f}) {
      glm::vec3 n(0.0f);
      n[axis] = side;
      const int a = (axis + 1) % 3, b = (axis + 2) % 3;
      const std::array<glm::vec2, 6> corners = {glm::vec2(-1, -1), glm::vec2(1, -1), glm::vec2(1, 1),
                                                glm::vec2(-1, -1), glm::vec2(1, 1),  glm::vec2(-1, 1)};
      for (const glm::vec2& c : corners) {
        glm::vec3 p = n;
        p[a] = c.x;
        p[b] = c.y;
        v.insert(v.end(), {p.x, p.y, p.z, n.x, n.y, n.z});
      }
    }
  }
  return v;
}

void set_texture_sampling(GLenum target, GLint filter) {
  glTexParameteri(target, GL_TEXTURE_MIN_FILTER, filter);
  glTexParameteri(target, GL_TEXTURE_MAG_FILTER, filter);
  glTexParameteri(target, GL_TEXTURE_WRAP_S, GL_CLAMP_TO_EDGE);
  glTexParameteri(target, GL_TEXTURE_WRAP_T, GL_CLAMP_TO_EDGE);
  glTexParameteri(target, GL_TEXTURE_WRAP_R, GL_CLAMP_TO_EDGE);
}

void check_framebuffer(const char* what) {
  const GLenum status = glCheckFramebufferStatus(GL_FRAMEBUFFER);
  if (status != GL_FRAMEBUFFER_COMPLETE) {
    throw GraphicsError(std::string(what) + ": framebuffer incomplete (status 0x" + [status] {
      char buffer[16];
      std::snprintf(buffer, sizeof(buffer), "%x", static_cast<unsigned>(status));
      return std::string(buffer);
    }() + ")");
  }
}

float luminance(float r, float g, float b) { return 0.2126f * r + 0.7152f * g + 0.0722f * b; }
float luminance(const glm::vec3& c) { return luminance(c.x, c.y, c.z); }

bool is_positional(const Light& light) { return light.type != LightType::Directional; }

/// Which lights to keep past the limit: the luminance of what each delivers at the scene's scale (a positional
/// light's intensity over the scene's radius squared, a directional light's irradiance), cones and shadows left
/// out.
float brightness(const Light& light, float scene_radius) {
  const float y = luminance(light.color);
  return is_positional(light) ? y / (scene_radius * scene_radius) : y;
}

/// The shadow maps depend on these only (a change of colour or cone keeps them).
bool same_shadow_caster(const Light& a, const Light& b) {
  return a.type == b.type && (is_positional(a) ? a.position == b.position : a.direction == b.direction);
}

/// A directional light's orthographic projection, fitted to `bounds` across and along `direction`.
glm::mat4 fitted_orthographic(const glm::vec3& direction, const Bounds& bounds) {
  const glm::vec3 centre = 0.5f * (bounds.lo + bounds.hi);
  const float radius = std::max(0.5f * glm::length(bounds.extent()), 1e-6f);
  const glm::vec3 up = std::fabs(direction.y) < 0.99f ? glm::vec3(0, 1, 0) : glm::vec3(1, 0, 0);
  const glm::mat4 view = glm::lookAt(centre - direction * (2.0f * radius), centre, up);
  glm::vec3 lo(1e30f), hi(-1e30f);
  for (int corner = 0; corner < 8; ++corner) {
    const glm::vec3 p((corner & 1) ? bounds.hi.x : bounds.lo.x, (corner & 2) ? bounds.hi.y : bounds.lo.y,
                      (corner & 4) ? bounds.hi.z : bounds.lo.z);
    const glm::vec3 v = glm::vec3(view * glm::vec4(p, 1.0f));
    lo = glm::min(lo, v);
    hi = glm::max(hi, v);
  }
  // A margin, so that surfaces on the bounds are inside the map and its depth range.
  const float pad = 0.01f * radius;
  return glm::ortho(lo.x - pad, hi.x + pad, lo.y - pad, hi.y + pad, -hi.z - pad, -lo.z + pad) * view;
}

}  // namespace

std::vector<Light> emitter_proxies(const Scene& scene) {
  const Bounds bounds = scene.bounds();
  const float diagonal = glm::length(bounds.extent());
  if (!(diagonal > 0.0f) || !std::isfinite(diagonal)) return {};
  struct Group {
    std::uint32_t material = 0;
    glm::vec3 normal{0.0f}, u{0.0f}, v{0.0f};
    float offset = 0.0f;  // dot(normal, p) of the plane
    glm::vec2 lo{1e30f}, hi{-1e30f};
    std::vector<std::size_t> triangles;
  };
  std::vector<Group> groups;
  const auto corner = [&scene](std::size_t t, int c) { return scene.positions[scene.indices[3 * t + std::size_t(c)]]; };
  for (std::size_t t = 0; t < scene.triangle_count(); ++t) {
    const std::uint32_t m = scene.triangle_material[t];
    if (m >= scene.materials.size()) continue;
    const glm::vec3& e = scene.materials[m].emission;
    if (!(e.x > 0.0f || e.y > 0.0f || e.z > 0.0f)) continue;
    const glm::vec3 a = corner(t, 0), b = corner(t, 1), c = corner(t, 2);
    const glm::vec3 cross = glm::cross(b - a, c - a);
    const float twice_area = glm::length(cross);
    if (!(twice_area > 0.0f) || !std::isfinite(twice_area)) continue;
    const glm::vec3 n = cross / twice_area;
    Group* group = nullptr;
    for (Group& g : groups) {
      if (g.material == m && glm::dot(g.normal, n) > 0.9999f &&
          std::fabs(glm::dot(g.normal, a) - g.offset) <= 1e-4f * diagonal) {
        group = &g;
        break;
      }
    }
    if (group == nullptr) {
      Group g;
      g.material = m;
      g.normal = n;
      g.offset = glm::dot(n, a);
      g.u = glm::normalize(b - a);
      g.v = glm::cross(n, g.u);
      groups.push_back(g);
      group = &groups.back();
    }
    for (const glm::vec3& p : {a, b, c}) {
      const glm::vec2 uv(glm::dot(p, group->u), glm::dot(p, group->v));
      group->lo = glm::min(group->lo, uv);
      group->hi = glm::max(group->hi, uv);
    }
    group->triangles.push_back(t);
  }

  std::vector<Light> proxies;
  for (const Group& g : groups) {
    const glm::vec2 size = g.hi - g.lo;
    const int split = std::max(size.x, size.y) > 0.1f * diagonal ? 2 : 1;
    std::array<double, 4> area{};
    std::array<glm::dvec3, 4> moment{};
    for (const std::size_t t : g.triangles) {
      const glm::vec3 a = corner(t, 0), b = corner(t, 1), c = corner(t, 2);
      // Cut into n x n similar pieces (as emitter_lights does) fine enough to share the area out by quarter.
      const float longest = std::max({glm::length(b - a), glm::length(c - b), glm::length(a - c)});
      const int n = split == 1 ? 1 : std::clamp(int(std::ceil(longest / (std::max(size.x, size.y) / 16.0f))), 1, 16);
      const float piece = 0.5f * glm::length(glm::cross(b - a, c - a)) / float(n * n);
      const glm::vec3 du = (b - a) / float(n), dv = (c - a) / float(n);
      const auto add = [&](const glm::vec3& centroid) {
        const glm::vec2 uv(glm::dot(centroid, g.u), glm::dot(centroid, g.v));
        const glm::vec2 f = (uv - g.lo) / glm::max(size, glm::vec2(1e-30f)) * float(split);
        const int q = std::clamp(int(f.x), 0, split - 1) + split * std::clamp(int(f.y), 0, split - 1);
        area[std::size_t(q)] += double(piece);
        moment[std::size_t(q)] += glm::dvec3(centroid) * double(piece);
      };
      for (int i = 0; i < n; ++i) {
        for (int j = 0; i + j < n; ++j) {
          add(a + du * (float(i) + 1.0f / 3.0f) + dv * (float(j) + 1.0f / 3.0f));
          if (i + j + 1 < n) add(a + du * (float(i) + 2.0f / 3.0f) + dv * (float(j) + 2.0f / 3.0f));
        }
      }
    }
    const Material& material = scene.materials[g.material];
    for (std::size_t q = 0; q < 4; ++q) {
      if (!(area[q] > 0.0)) continue;
      const glm::vec3 centroid(moment[q] / area[q]);
      for (const float side : {1.0f, -1.0f}) {
        if (side < 0.0f && !material.double_sided) break;
        Light l;
        l.name = material.name + " emitter";
        l.type = LightType::Emitter;
        l.direction = side * g.normal;
        l.position = centroid + l.direction * (0.002f * diagonal);
        l.color = material.emission * float(area[q]);
        l.radius = static_cast<float>(std::sqrt(area[q] / 3.14159265358979323846));
        proxies.push_back(l);
      }
    }
  }
  return proxies;
}

struct Renderer::State {
  Program scene_program, shadow_program, tonemap_program, cubes_program, slice_program;

  BufferObject mesh_buffer;
  VertexArray mesh_vao;
  GLsizei mesh_vertices = 0;

  BufferObject cube_buffer, solid_instances, light_instances, slice_buffer;
  VertexArray solid_vao, light_vao, slice_vao, empty_vao;
  GLsizei solid_count = 0, light_marker_count = 0;

  Texture light_texture, solid_texture, visibility_texture;
  /// The gather field (irvol/gather.hpp): per channel (c0, c1x, c1y, c1z) as RGBA16F, R, G, B.
  std::array<Texture, 3> gather_textures;
  std::array<Texture, kMaxDirectLights> shadow_maps;  // cube maps of the positional lights, by slot
  Texture ortho_maps;                                 // a 2D array: the directional lights' maps, one layer each
  int ortho_layers = 0, ortho_size = 0;
  std::array<glm::mat4, kMaxDirectLights> ortho_matrices{};  // by slot
  std::array<int, kMaxDirectLights> ortho_layer{};           // by slot
  float ortho_texel = 0.0f;
  Framebuffer shadow_framebuffer;
  int shadow_size = 0;
  bool shadows_dirty = true;

  Texture radiance_texture;
  Renderbuffer depth_buffer, result_buffer;
  Framebuffer hdr_framebuffer, result_framebuffer;
  int width = 0, height = 0;

  GridSpec grid;
  glm::mat4 world_to_grid{1.0f};
  glm::vec3 scene_centre{0.0f};
  float scene_radius = 1.0f;
  Bounds scene_bounds;
  std::vector<Light> punctual;  // set_lights()
  std::vector<Light> emitters;  // emitter_proxies() of the scene
  std::vector<Light> lights;    // what the direct term draws: both, at most kMaxDirectLights
  bool warned_light_limit = false;
  float max_luminance = 0.0f;
  bool has_scene = false;

  GLuint upload_cube_vao(VertexArray& vao, BufferObject& instances) {
    vao = make_vertex_array();
    instances = make_buffer();
    glBindVertexArray(vao.get());
    glBindBuffer(GL_ARRAY_BUFFER, cube_buffer.get());
    glEnableVertexAttribArray(0);
    glVertexAttribPointer(0, 3, GL_FLOAT, GL_FALSE, 6 * sizeof(float), nullptr);
    glEnableVertexAttribArray(1);
    glVertexAttribPointer(1, 3, GL_FLOAT, GL_FALSE, 6 * sizeof(float), reinterpret_cast<void*>(3 * sizeof(float)));
    glBindBuffer(GL_ARRAY_BUFFER, instances.get());
    glEnableVertexAttribArray(2);
    glVertexAttribPointer(2, 4, GL_FLOAT, GL_FALSE, 7 * sizeof(float), nullptr);
    glVertexAttribDivisor(2, 1);
    glEnableVertexAttribArray(3);
    glVertexAttribPointer(3, 3, GL_FLOAT, GL_FALSE, 7 * sizeof(float), reinterpret_cast<void*>(4 * sizeof(float)));
    glVertexAttribDivisor(3, 1);
    glBindVertexArray(0);
    return vao.get();
  }

  void ensure_targets(int w, int h) {
    if (w == width && h == height && hdr_framebuffer.get() != 0) return;
    width = w;
    height = h;
    radiance_texture = make_texture();
    glBindTexture(GL_TEXTURE_2D, radiance_texture.get());
    glTexImage2D(GL_TEXTURE_2D, 0, GL_RGBA16F, w, h, 0, GL_RGBA, GL_FLOAT, nullptr);
    glTexParameteri(GL_TEXTURE_2D, GL_TEXTURE_MIN_FILTER, GL_NEAREST);
    glTexParameteri(GL_TEXTURE_2D, GL_TEXTURE_MAG_FILTER, GL_NEAREST);
    depth_buffer = make_renderbuffer();
    glBindRenderbuffer(GL_RENDERBUFFER, depth_buffer.get());
    glRenderbufferStorage(GL_RENDERBUFFER, GL_DEPTH_COMPONENT24, w, h);
    result_buffer = make_renderbuffer();
    glBindRenderbuffer(GL_RENDERBUFFER, result_buffer.get());
    glRenderbufferStorage(GL_RENDERBUFFER, GL_RGBA8, w, h);

    hdr_framebuffer = make_framebuffer();
    glBindFramebuffer(GL_FRAMEBUFFER, hdr_framebuffer.get());
    glFramebufferTexture2D(GL_FRAMEBUFFER, GL_COLOR_ATTACHMENT0, GL_TEXTURE_2D, radiance_texture.get(), 0);
    glFramebufferRenderbuffer(GL_FRAMEBUFFER, GL_DEPTH_ATTACHMENT, GL_RENDERBUFFER, depth_buffer.get());
    check_framebuffer("HDR target");
    // The result shares the scene's depth so debug overlays drawn after tone mapping are occluded properly.
    result_framebuffer = make_framebuffer();
    glBindFramebuffer(GL_FRAMEBUFFER, result_framebuffer.get());
    glFramebufferRenderbuffer(GL_FRAMEBUFFER, GL_COLOR_ATTACHMENT0, GL_RENDERBUFFER, result_buffer.get());
    glFramebufferRenderbuffer(GL_FRAMEBUFFER, GL_DEPTH_ATTACHMENT, GL_RENDERBUFFER, depth_buffer.get());
    check_framebuffer("result target");
    glBindFramebuffer(GL_FRAMEBUFFER, 0);
    check_gl("creating render targets");
  }

  float shadow_far() const {
    float far = 0.0f;
    for (const Light& light : lights) {
      if (is_positional(light)) far = std::max(far, glm::length(light.position - scene_centre) + scene_radius);
    }
    return std::max(far, 1e-6f) * 1.01f;
  }

  /// The direct term's lights from `punctual` and `emitters`, and the markers.
  void select_lights() {
    std::vector<Light> all = punctual;
    all.insert(all.end(), emitters.begin(), emitters.end());
    if (all.size() > std::size_t(kMaxDirectLights)) {
      if (!warned_light_limit) {
        std::cerr << "irvol: warning: renderer: " << all.size() << " lights (" << punctual.size() << " and "
                  << emitters.size() << " emitter proxies), more than the direct term's " << kMaxDirectLights
                  << ": it draws the " << kMaxDirectLights << " brightest" << std::endl;
        warned_light_limit = true;
      }
      std::vector<std::size_t> order(all.size());
      std::iota(order.begin(), order.end(), std::size_t(0));
      std::stable_sort(order.begin(), order.end(), [&](std::size_t a, std::size_t b) {
        return brightness(all[a], scene_radius) > brightness(all[b], scene_radius);
      });
      order.resize(kMaxDirectLights);
      std::sort(order.begin(), order.end());  // the lights' own order among those kept
      std::vector<Light> kept;
      for (std::size_t i : order) kept.push_back(all[i]);
      all = std::move(kept);
    }
    bool moved = all.size() != lights.size();
    for (std::size_t i = 0; !moved && i < all.size(); ++i) moved = !same_shadow_caster(all[i], lights[i]);
    lights = std::move(all);
    if (moved) shadows_dirty = true;

    // Markers at the lights; a directional light's outside the scene, up its light.
    std::vector<float> markers;
    const float half = 0.01f * scene_radius;
    for (const Light& light : lights) {
      const float peak = std::max({light.color.x, light.color.y, light.color.z, 1e-6f});
      const glm::vec3 c = light.color / peak;
      const glm::vec3 p =
          is_positional(light) ? light.position : scene_centre - light.direction * (1.2f * scene_radius);
      markers.insert(markers.end(), {p.x, p.y, p.z, half, c.x, c.y, c.z});
    }
    light_marker_count = static_cast<GLsizei>(markers.size() / 7);
    glBindBuffer(GL_ARRAY_BUFFER, light_instances.get());
    glBufferData(GL_ARRAY_BUFFER, static_cast<GLsizeiptr>(std::max<std::size_t>(markers.size(), 1) * sizeof(float)),
                 markers.empty() ? nullptr : markers.data(), GL_DYNAMIC_DRAW);
    glBindBuffer(GL_ARRAY_BUFFER, 0);
  }

  void render_shadow_maps(int size) {
    if (size != shadow_size) {
      for (Texture& t : shadow_maps) t.reset();
      shadow_size = size;
    }
    const int count = static_cast<int>(lights.size());
    const float far = shadow_far();
    const glm::mat4 projection = glm::perspective(glm::radians(90.0f), 1.0f, far * 1e-4f, far);
    // The cube-map face order and orientation of the GL specification's table 8.19.
    const std::array<std::pair<glm::vec3, glm::vec3>, 6> faces = {
        std::pair{glm::vec3(1, 0, 0), glm::vec3(0, -1, 0)}, std::pair{glm::vec3(-1, 0, 0), glm::vec3(0, -1, 0)},
        std::pair{glm::vec3(0, 1, 0), glm::vec3(0, 0, 1)},  std::pair{glm::vec3(0, -1, 0), glm::vec3(0, 0, -1)},
        std::pair{glm::vec3(0, 0, 1), glm::vec3(0, -1, 0)}, std::pair{glm::vec3(0, 0, -1), glm::vec3(0, -1, 0)}};
    if (shadow_framebuffer.get() == 0) shadow_framebuffer = make_framebuffer();
    glBindFramebuffer(GL_FRAMEBUFFER, shadow_framebuffer.get());
    glDrawBuffer(GL_NONE);
    glReadBuffer(GL_NONE);
    glViewport(0, 0, size, size);
    glEnable(GL_DEPTH_TEST);
    glDepthMask(GL_TRUE);
    shadow_program.use();
    glUniform1f(shadow_program.uniform("u_shadow_far"), far);
    glUniform1i(shadow_program.uniform("u_orthographic"), 0);
    glBindVertexArray(mesh_vao.get());
    int directional = 0;
    for (int i = 0; i < count; ++i) {
      if (!is_positional(lights[static_cast<std::size_t>(i)])) {
        ortho_layer[static_cast<std::size_t>(i)] = directional++;
        continue;
      }
      Texture& map = shadow_maps[static_cast<std::size_t>(i)];
      if (map.get() == 0) {
        map = make_texture();
        glBindTexture(GL_TEXTURE_CUBE_MAP, map.get());
        for (int f = 0; f < 6; ++f) {
          glTexImage2D(static_cast<GLenum>(GL_TEXTURE_CUBE_MAP_POSITIVE_X + f), 0, GL_DEPTH_COMPONENT32F, size, size, 0,
                       GL_DEPTH_COMPONENT, GL_FLOAT, nullptr);
        }
        set_texture_sampling(GL_TEXTURE_CUBE_MAP, GL_NEAREST);
      }
      const glm::vec3 position = lights[static_cast<std::size_t>(i)].position;
      glUniform3fv(shadow_program.uniform("u_light_position"), 1, glm::value_ptr(position));
      for (int f = 0; f < 6; ++f) {
        glFramebufferTexture2D(GL_FRAMEBUFFER, GL_DEPTH_ATTACHMENT,
                               static_cast<GLenum>(GL_TEXTURE_CUBE_MAP_POSITIVE_X + f), map.get(), 0);
        if (f == 0) check_framebuffer("shadow map");
        glClear(GL_DEPTH_BUFFER_BIT);
        const auto& [direction, up] = faces[static_cast<std::size_t>(f)];
        const glm::mat4 face = projection * glm::lookAt(position, position + direction, up);
        glUniformMatrix4fv(shadow_program.uniform("u_face_view_projection"), 1, GL_FALSE, glm::value_ptr(face));
        glDrawArrays(GL_TRIANGLES, 0, mesh_vertices);
      }
    }
    if (directional > 0) render_orthographic_maps(std::min(2 * size, 4096), directional);
    glBindVertexArray(0);
    glBindFramebuffer(GL_FRAMEBUFFER, 0);
    shadows_dirty = false;
    check_gl("rendering shadow maps");
  }

  /// The directional lights' maps (`layers` of them, `size` square), with the shadow framebuffer and the mesh
  /// bound: depth along each light through an orthographic projection fitted to the scene's bounds.
  void render_orthographic_maps(int size, int layers) {
    if (ortho_maps.get() == 0 || layers != ortho_layers || size != ortho_size) {
      ortho_maps = make_texture();
      glBindTexture(GL_TEXTURE_2D_ARRAY, ortho_maps.get());
      glTexImage3D(GL_TEXTURE_2D_ARRAY, 0, GL_DEPTH_COMPONENT32F, size, size, layers, 0, GL_DEPTH_COMPONENT, GL_FLOAT,
                   nullptr);
      set_texture_sampling(GL_TEXTURE_2D_ARRAY, GL_NEAREST);
      ortho_layers = layers;
      ortho_size = size;
    }
    glViewport(0, 0, size, size);
    glUniform1i(shadow_program.uniform("u_orthographic"), 1);
    float widest = 0.0f;
    for (std::size_t i = 0; i < lights.size(); ++i) {
      if (is_positional(lights[i])) continue;
      const float length = glm::length(lights[i].direction);
      const glm::vec3 direction = length > 0.0f ? lights[i].direction / length : glm::vec3(0, -1, 0);
      ortho_matrices[i] = fitted_orthographic(direction, scene_bounds);
      // The map's width across the light: 2 / the x scale of the orthographic matrix's rows.
      const glm::vec3 across(ortho_matrices[i][0][0], ortho_matrices[i][1][0], ortho_matrices[i][2][0]);
      const glm::vec3 up(ortho_matrices[i][0][1], ortho_matrices[i][1][1], ortho_matrices[i][2][1]);
      widest = std::max({widest, 2.0f / glm::length(across), 2.0f / glm::length(up)});
      glFramebufferTextureLayer(GL_FRAMEBUFFER, GL_DEPTH_ATTACHMENT, ortho_maps.get(), 0, ortho_layer[i]);
      check_framebuffer("directional shadow map");
      glClear(GL_DEPTH_BUFFER_BIT);
      glUniformMatrix4fv(shadow_program.uniform("u_face_view_projection"), 1, GL_FALSE,
                         glm::value_ptr(ortho_matrices[i]));
      glDrawArrays(GL_TRIANGLES, 0, mesh_vertices);
    }
    ortho_texel = widest / static_cast<float>(size);
  }
};

Renderer::Renderer(const std::string& shader_dir) : state_(std::make_unique<State>()) {
  GLint major = 0, minor = 0;
  glGetIntegerv(GL_MAJOR_VERSION, &major);
  glGetIntegerv(GL_MINOR_VERSION, &minor);
  if (major * 10 + minor < 33) {
    throw GraphicsError("OpenGL " + std::to_string(major) + "." + std::to_string(minor) +
                        " context; the renderer needs 3.3 core at least (" + gl_description() + ")");
  }
  State& s = *state_;
  s.scene_program = Program("scene.vert", "scene.frag", shader_dir);
  s.shadow_program = Program("shadow.vert", "shadow.frag", shader_dir);
  s.tonemap_program = Program("fullscreen.vert", "tonemap.frag", shader_dir);
  s.cubes_program = Program("cubes.vert", "cubes.frag", shader_dir);
  s.slice_program = Program("slice.vert", "slice.frag", shader_dir);

  s.cube_buffer = make_buffer();
  const std::vector<float> cube = unit_cube();
  glBindBuffer(GL_ARRAY_BUFFER, s.cube_buffer.get());
  glBufferData(GL_ARRAY_BUFFER, static_cast<GLsizeiptr>(cube.size() * sizeof(float)), cube.data(), GL_STATIC_DRAW);
  s.upload_cube_vao(s.solid_vao, s.solid_instances);
  s.upload_cube_vao(s.light_vao, s.light_instances);

  s.slice_buffer = make_buffer();
  const float quad[] = {0, 0, 1, 0, 0, 1, 1, 1};
  s.slice_vao = make_vertex_array();
  glBindVertexArray(s.slice_vao.get());
  glBindBuffer(GL_ARRAY_BUFFER, s.slice_buffer.get());
  glBufferData(GL_ARRAY_BUFFER, sizeof(quad), quad, GL_STATIC_DRAW);
  glEnableVertexAttribArray(0);
  glVertexAttribPointer(0, 2, GL_FLOAT, GL_FALSE, 0, nullptr);
  s.empty_vao = make_vertex_array();
  glBindVertexArray(0);
  glEnable(GL_TEXTURE_CUBE_MAP_SEAMLESS);
  check_gl("creating the renderer");
}

Renderer::~Renderer() = default;

void Renderer::set_scene(const Scene& scene, const GridSpec& grid, const std::vector<std::uint8_t>& solid) {
  State& s = *state_;
  if (solid.size() != grid.cell_count()) throw UsageError("renderer: solid mask does not match the grid");
  s.grid = grid;
  s.world_to_grid = glm::inverse(grid.grid_to_world);
  const Bounds bounds = scene.bounds();
  s.scene_centre = bounds.empty() ? glm::vec3(0.0f) : 0.5f * (bounds.lo + bounds.hi);
  s.scene_radius = bounds.empty() ? 1.0f : std::max(0.5f * glm::length(bounds.extent()), 1e-6f);
  s.scene_bounds = bounds;

  // Flat-shaded, unindexed: each triangle's normal and its material's colour, emission and double-sidedness on
  // its three vertices.
  constexpr std::size_t kFloats = 13;
  std::vector<float> vertices;
  vertices.reserve(scene.triangle_count() * 3 * kFloats);
  for (std::size_t t = 0; t < scene.triangle_count(); ++t) {
    const glm::vec3 a = scene.positions[scene.indices[3 * t]];
    const glm::vec3 b = scene.positions[scene.indices[3 * t + 1]];
    const glm::vec3 c = scene.positions[scene.indices[3 * t + 2]];
    glm::vec3 n = glm::cross(b - a, c - a);
    const float length = glm::length(n);
    n = length > 0.0f && std::isfinite(length) ? n / length : glm::vec3(0.0f, 1.0f, 0.0f);
    const std::size_t m = t < scene.triangle_material.size() ? scene.triangle_material[t] : 0;
    Material material;
    material.base_color = glm::vec3(0.8f);
    if (m < scene.materials.size()) material = scene.materials[m];
    const glm::vec3& color = material.base_color;
    const glm::vec3& e = material.emission;
    const float double_sided = material.double_sided ? 1.0f : 0.0f;
    for (const glm::vec3& p : {a, b, c}) {
      vertices.insert(vertices.end(),
                      {p.x, p.y, p.z, n.x, n.y, n.z, color.x, color.y, color.z, e.x, e.y, e.z, double_sided});
    }
  }
  s.mesh_vertices = static_cast<GLsizei>(vertices.size() / kFloats);
  s.mesh_buffer = make_buffer();
  s.mesh_vao = make_vertex_array();
  glBindVertexArray(s.mesh_vao.get());
  glBindBuffer(GL_ARRAY_BUFFER, s.mesh_buffer.get());
  glBufferData(GL_ARRAY_BUFFER, static_cast<GLsizeiptr>(vertices.size() * sizeof(float)), vertices.data(),
               GL_STATIC_DRAW);
  for (GLuint attribute = 0; attribute < 5; ++attribute) {
    glEnableVertexAttribArray(attribute);
    glVertexAttribPointer(attribute, attribute < 4 ? 3 : 1, GL_FLOAT, GL_FALSE, kFloats * sizeof(float),
                          reinterpret_cast<void*>(static_cast<std::size_t>(attribute) * 3 * sizeof(float)));
  }
  glBindVertexArray(0);

  glPixelStorei(GL_UNPACK_ALIGNMENT, 1);
  s.solid_texture = make_texture();
  glBindTexture(GL_TEXTURE_3D, s.solid_texture.get());
  std::vector<std::uint8_t> solid_bytes(solid.size());
  for (std::size_t c = 0; c < solid.size(); ++c) solid_bytes[c] = solid[c] ? 255 : 0;
  glTexImage3D(GL_TEXTURE_3D, 0, GL_R8, grid.dims.x, grid.dims.y, grid.dims.z, 0, GL_RED, GL_UNSIGNED_BYTE,
               solid_bytes.data());
  set_texture_sampling(GL_TEXTURE_3D, GL_NEAREST);

  s.light_texture = make_texture();
  glBindTexture(GL_TEXTURE_3D, s.light_texture.get());
  const std::vector<float> zero(grid.cell_count() * 4, 0.0f);
  glTexImage3D(GL_TEXTURE_3D, 0, GL_RGBA16F, grid.dims.x, grid.dims.y, grid.dims.z, 0, GL_RGBA, GL_FLOAT, zero.data());
  set_texture_sampling(GL_TEXTURE_3D, GL_NEAREST);
  s.max_luminance = 0.0f;

  for (Texture& t : s.gather_textures) {
    t = make_texture();
    glBindTexture(GL_TEXTURE_3D, t.get());
    glTexImage3D(GL_TEXTURE_3D, 0, GL_RGBA16F, grid.dims.x, grid.dims.y, grid.dims.z, 0, GL_RGBA, GL_FLOAT,
                 zero.data());
    set_texture_sampling(GL_TEXTURE_3D, GL_NEAREST);
  }

  s.visibility_texture = make_texture();
  glBindTexture(GL_TEXTURE_3D, s.visibility_texture.get());
  glTexImage3D(GL_TEXTURE_3D, 0, GL_R16F, grid.dims.x, grid.dims.y, grid.dims.z, 0, GL_RED, GL_FLOAT, zero.data());
  set_texture_sampling(GL_TEXTURE_3D, GL_NEAREST);

  std::vector<float> cubes;
  const float half = 0.5f * grid.cell_size;
  for (int k = 0; k < grid.dims.z; ++k) {
    for (int j = 0; j < grid.dims.y; ++j) {
      for (int i = 0; i < grid.dims.x; ++i) {
        if (!solid[grid.index(i, j, k)]) continue;
        const glm::vec3 centre = grid.grid_to_world_point(glm::vec3(i, j, k) + 0.5f);
        cubes.insert(cubes.end(), {centre.x, centre.y, centre.z, half * 0.9f, 0.75f, 0.75f, 0.78f});
      }
    }
  }
  s.solid_count = static_cast<GLsizei>(cubes.size() / 7);
  glBindBuffer(GL_ARRAY_BUFFER, s.solid_instances.get());
  glBufferData(GL_ARRAY_BUFFER, static_cast<GLsizeiptr>(std::max<std::size_t>(cubes.size(), 1) * sizeof(float)),
               cubes.empty() ? nullptr : cubes.data(), GL_STATIC_DRAW);
  glBindBuffer(GL_ARRAY_BUFFER, 0);
  s.emitters = emitter_proxies(scene);
  s.has_scene = true;
  s.shadows_dirty = true;
  s.select_lights();
  check_gl("uploading the scene");
}

void Renderer::set_lights(const std::vector<Light>& lights) {
  State& s = *state_;
  s.punctual = lights;
  s.select_lights();
}

const std::vector<Light>& Renderer::direct_lights() const { return state_->lights; }

void Renderer::upload_light(const std::vector<float>& rgb) {
  State& s = *state_;
  if (rgb.size() != s.grid.cell_count() * 3) {
    throw UsageError("renderer: light has " + std::to_string(rgb.size()) + " floats, the grid needs " +
                     std::to_string(s.grid.cell_count() * 3));
  }
  float peak = 0.0f;
  for (std::size_t c = 0; c < s.grid.cell_count(); ++c)
    peak = std::max(peak, luminance(rgb[3 * c], rgb[3 * c + 1], rgb[3 * c + 2]));
  s.max_luminance = peak;
  glPixelStorei(GL_UNPACK_ALIGNMENT, 1);
  glBindTexture(GL_TEXTURE_3D, s.light_texture.get());
  glTexSubImage3D(GL_TEXTURE_3D, 0, 0, 0, 0, s.grid.dims.x, s.grid.dims.y, s.grid.dims.z, GL_RGB, GL_FLOAT, rgb.data());
  check_gl("uploading the light volume");
}

void Renderer::upload_light_from_buffer(GLuint pixel_buffer, GLenum type, float peak_luminance) {
  State& s = *state_;
  if (type != GL_HALF_FLOAT && type != GL_FLOAT) throw UsageError("renderer: light texels must be half or float");
  s.max_luminance = peak_luminance;
  glBindBuffer(GL_PIXEL_UNPACK_BUFFER, pixel_buffer);
  glPixelStorei(GL_UNPACK_ALIGNMENT, 1);
  glBindTexture(GL_TEXTURE_3D, s.light_texture.get());
  // With a pixel-unpack buffer bound, the last argument is an offset into it.
  glTexSubImage3D(GL_TEXTURE_3D, 0, 0, 0, 0, s.grid.dims.x, s.grid.dims.y, s.grid.dims.z, GL_RGBA, type, nullptr);
  glBindBuffer(GL_PIXEL_UNPACK_BUFFER, 0);
  check_gl("uploading the light volume from a pixel buffer");
}

void Renderer::upload_gather_field(const std::vector<float>& field) {
  State& s = *state_;
  const std::size_t cells = s.grid.cell_count();
  if (field.size() != cells * kGatherCoefficients) {
    throw UsageError("renderer: the gather field has " + std::to_string(field.size()) + " floats, the grid needs " +
                     std::to_string(cells * kGatherCoefficients));
  }
  std::vector<float> planes(cells * kGatherCoefficients);
  for (std::size_t ch = 0; ch < 3; ++ch) {
    for (std::size_t c = 0; c < cells; ++c) {
      for (std::size_t q = 0; q < 4; ++q)
        planes[(ch * cells + c) * 4 + q] = field[c * kGatherCoefficients + 4 * ch + q];
    }
  }
  upload_gather_planes(planes);
}

void Renderer::upload_gather_planes(const std::vector<float>& planes) {
  State& s = *state_;
  const std::size_t cells = s.grid.cell_count();
  if (planes.size() != cells * kGatherCoefficients) {
    throw UsageError("renderer: the gather field has " + std::to_string(planes.size()) + " floats, the grid needs " +
                     std::to_string(cells * kGatherCoefficients));
  }
  glPixelStorei(GL_UNPACK_ALIGNMENT, 1);
  for (std::size_t ch = 0; ch < 3; ++ch) {
    glBindTexture(GL_TEXTURE_3D, s.gather_textures[ch].get());
    glTexSubImage3D(GL_TEXTURE_3D, 0, 0, 0, 0, s.grid.dims.x, s.grid.dims.y, s.grid.dims.z, GL_RGBA, GL_FLOAT,
                    planes.data() + ch * cells * 4);
  }
  check_gl("uploading the gather field");
}

void Renderer::upload_visibility(const std::vector<float>& visibility) {
  State& s = *state_;
  if (visibility.size() != s.grid.cell_count()) throw UsageError("renderer: visibility does not match the grid");
  glPixelStorei(GL_UNPACK_ALIGNMENT, 1);
  glBindTexture(GL_TEXTURE_3D, s.visibility_texture.get());
  glTexSubImage3D(GL_TEXTURE_3D, 0, 0, 0, 0, s.grid.dims.x, s.grid.dims.y, s.grid.dims.z, GL_RED, GL_FLOAT,
                  visibility.data());
  check_gl("uploading visibility");
}

GLuint Renderer::light_texture() const { return state_->light_texture.get(); }
const GridSpec& Renderer::grid() const { return state_->grid; }
GLuint Renderer::result_framebuffer() const { return state_->result_framebuffer.get(); }
int Renderer::width() const { return state_->width; }
int Renderer::height() const { return state_->height; }

void Renderer::render(const Camera& camera, const RenderSettings& settings, int width, int height) {
  State& s = *state_;
  if (!s.has_scene) throw UsageError("renderer: no scene set");
  if (width < 1 || height < 1) throw UsageError("renderer: image size must be positive");
  const bool use_direct = settings.lighting != LightingMode::Volume;
  const bool use_volume = settings.lighting != LightingMode::Direct;
  const int light_count = static_cast<int>(s.lights.size());
  const bool shadows = use_direct && settings.shadows && light_count > 0;
  const int shadow_size = std::clamp(settings.shadow_map_size, 16, 4096);
  if (shadows && (s.shadows_dirty || shadow_size != s.shadow_size)) s.render_shadow_maps(shadow_size);

  s.ensure_targets(width, height);
  const float aspect = static_cast<float>(width) / static_cast<float>(height);
  const glm::mat4 view_projection = camera.view_projection(aspect);

  glBindFramebuffer(GL_FRAMEBUFFER, s.hdr_framebuffer.get());
  glViewport(0, 0, width, height);
  glDisable(GL_CULL_FACE);
  glDisable(GL_BLEND);
  glEnable(GL_DEPTH_TEST);
  glDepthMask(GL_TRUE);
  glClearColor(0.0f, 0.0f, 0.0f, 1.0f);
  glClear(GL_COLOR_BUFFER_BIT | GL_DEPTH_BUFFER_BIT);
  if (!settings.show_solid_cells) {
    const Program& p = s.scene_program;
    p.use();
    glActiveTexture(GL_TEXTURE0 + kLightUnit);
    glBindTexture(GL_TEXTURE_3D, s.light_texture.get());
    glActiveTexture(GL_TEXTURE0 + kSolidUnit);
    glBindTexture(GL_TEXTURE_3D, s.solid_texture.get());
    for (int i = 0; i < kMaxDirectLights; ++i) {
      glActiveTexture(GL_TEXTURE0 + kFirstShadowUnit + static_cast<GLuint>(i));
      glBindTexture(GL_TEXTURE_CUBE_MAP, s.shadow_maps[static_cast<std::size_t>(i)].get());
      const std::string name = "u_shadow" + std::to_string(i);
      glUniform1i(p.uniform(name.c_str()), static_cast<GLint>(kFirstShadowUnit) + i);
    }
    glActiveTexture(GL_TEXTURE0 + kOrthoShadowUnit);
    glBindTexture(GL_TEXTURE_2D_ARRAY, s.ortho_maps.get());
    glUniform1i(p.uniform("u_shadow_ortho"), kOrthoShadowUnit);
    const char* gather_names[3] = {"u_directional_r", "u_directional_g", "u_directional_b"};
    for (GLuint ch = 0; ch < 3; ++ch) {
      glActiveTexture(GL_TEXTURE0 + kFirstGatherUnit + ch);
      glBindTexture(GL_TEXTURE_3D, s.gather_textures[ch].get());
      glUniform1i(p.uniform(gather_names[ch]), static_cast<GLint>(kFirstGatherUnit + ch));
    }
    glUniform1i(p.uniform("u_directional"), settings.gather);
    glUniform1i(p.uniform("u_light"), kLightUnit);
    glUniform1i(p.uniform("u_solid"), kSolidUnit);
    glUniformMatrix4fv(p.uniform("u_view_projection"), 1, GL_FALSE, glm::value_ptr(view_projection));
    glUniformMatrix4fv(p.uniform("u_world_to_grid"), 1, GL_FALSE, glm::value_ptr(s.world_to_grid));
    glUniform3i(p.uniform("u_dims"), s.grid.dims.x, s.grid.dims.y, s.grid.dims.z);
    glUniform3fv(p.uniform("u_eye"), 1, glm::value_ptr(camera.eye));
    glUniform1i(p.uniform("u_use_volume"), use_volume);
    glUniform1i(p.uniform("u_use_direct"), use_direct);
    glUniform1i(p.uniform("u_normal_aware"), settings.normal_aware);
    glUniform1f(p.uniform("u_normal_offset"), settings.normal_offset_cells);
    glUniform1i(p.uniform("u_record_facing_power"), kSurfaceRecordFacingPower);
    glUniform1f(p.uniform("u_record_field_weight"), kSurfaceRecordFieldWeight);
    glUniform1f(p.uniform("u_reach"), settings.reach_cells);
    glUniform1f(p.uniform("u_ambient"), settings.ambient);
    glUniform1i(p.uniform("u_light_count"), light_count);
    constexpr std::size_t kMax = kMaxDirectLights;
    std::array<GLint, kMax> types{}, layers{};
    std::array<float, 3 * kMax> positions{}, colors{}, directions{};
    std::array<float, kMax> ranges{};
    std::array<float, kMax> radii{};
    std::array<float, 2 * kMax> cones{};
    for (std::size_t i = 0; i < s.lights.size(); ++i) {
      const Light& light = s.lights[i];
      types[i] = static_cast<GLint>(light.type);
      layers[i] = s.ortho_layer[i];
      const float length = glm::length(light.direction);
      const glm::vec3 direction = length > 0.0f ? light.direction / length : glm::vec3(0.0f);
      for (std::size_t c = 0; c < 3; ++c) {
        positions[3 * i + c] = light.position[static_cast<int>(c)];
        colors[3 * i + c] = light.color[static_cast<int>(c)];
        directions[3 * i + c] = direction[static_cast<int>(c)];
      }
      ranges[i] = light.range;
      radii[i] = light.type == LightType::Emitter ? light.radius : 0.0f;
      cones[2 * i] = std::cos(light.outer_cone);
      cones[2 * i + 1] = std::cos(light.inner_cone);
    }
    static_assert(static_cast<int>(LightType::Point) == 0 && static_cast<int>(LightType::Spot) == 1 &&
                      static_cast<int>(LightType::Directional) == 2 && static_cast<int>(LightType::Emitter) == 3,
                  "scene.frag's kPoint, kSpot, kDirectional, kEmitter");
    glUniform1iv(p.uniform("u_light_type"), kMaxDirectLights, types.data());
    glUniform3fv(p.uniform("u_light_position"), kMaxDirectLights, positions.data());
    glUniform3fv(p.uniform("u_light_color"), kMaxDirectLights, colors.data());
    glUniform3fv(p.uniform("u_light_direction"), kMaxDirectLights, directions.data());
    glUniform1fv(p.uniform("u_light_range"), kMaxDirectLights, ranges.data());
    glUniform1fv(p.uniform("u_light_radius"), kMaxDirectLights, radii.data());
    glUniform2fv(p.uniform("u_light_cone"), kMaxDirectLights, cones.data());
    glUniformMatrix4fv(p.uniform("u_light_shadow_matrix"), kMaxDirectLights, GL_FALSE,
                       glm::value_ptr(s.ortho_matrices[0]));
    glUniform1iv(p.uniform("u_light_shadow_layer"), kMaxDirectLights, layers.data());
    glUniform1i(p.uniform("u_shadows"), shadows);
    glUniform1f(p.uniform("u_shadow_far"), s.shadow_far());
    glUniform1f(p.uniform("u_shadow_texel"), 2.0f / static_cast<float>(std::max(s.shadow_size, 1)));
    glUniform1f(p.uniform("u_ortho_texel"), s.ortho_texel);
    glBindVertexArray(s.mesh_vao.get());
    glDrawArrays(GL_TRIANGLES, 0, s.mesh_vertices);
  }

  glBindFramebuffer(GL_FRAMEBUFFER, s.result_framebuffer.get());
  glViewport(0, 0, width, height);
  glDisable(GL_DEPTH_TEST);
  glDepthMask(GL_FALSE);
  s.tonemap_program.use();
  glActiveTexture(GL_TEXTURE0 + kRadianceUnit);
  glBindTexture(GL_TEXTURE_2D, s.radiance_texture.get());
  glUniform1i(s.tonemap_program.uniform("u_radiance"), kRadianceUnit);
  glUniform1f(s.tonemap_program.uniform("u_exposure"), settings.exposure);
  glUniform1i(s.tonemap_program.uniform("u_tone_map"), static_cast<GLint>(settings.tone_map));
  glBindVertexArray(s.empty_vao.get());
  glDrawArrays(GL_TRIANGLES, 0, 3);

  // Overlays in display colours, depth-tested against the scene.
  glEnable(GL_DEPTH_TEST);
  glDepthMask(GL_TRUE);
  if (settings.show_solid_cells || settings.show_lights) {
    s.cubes_program.use();
    glUniformMatrix4fv(s.cubes_program.uniform("u_view_projection"), 1, GL_FALSE, glm::value_ptr(view_projection));
    if (settings.show_solid_cells && s.solid_count > 0) {
      glBindVertexArray(s.solid_vao.get());
      glDrawArraysInstanced(GL_TRIANGLES, 0, 36, s.solid_count);
    }
    if (settings.show_lights && s.light_marker_count > 0) {
      glBindVertexArray(s.light_vao.get());
      glDrawArraysInstanced(GL_TRIANGLES, 0, 36, s.light_marker_count);
    }
  }
  if (settings.show_slice) {
    const int axis = std::clamp(settings.slice_axis, 0, 2);
    const int cells = s.grid.dims[axis];
    const int layer = settings.slice_cell < 0 ? cells / 2 : std::min(settings.slice_cell, cells - 1);
    const Program& p = s.slice_program;
    p.use();
    glActiveTexture(GL_TEXTURE0 + kLightUnit);
    glBindTexture(GL_TEXTURE_3D, s.light_texture.get());
    glActiveTexture(GL_TEXTURE0 + kSolidUnit);
    glBindTexture(GL_TEXTURE_3D, s.solid_texture.get());
    glActiveTexture(GL_TEXTURE0 + kVisibilityUnit);
    glBindTexture(GL_TEXTURE_3D, s.visibility_texture.get());
    glUniform1i(p.uniform("u_light"), kLightUnit);
    glUniform1i(p.uniform("u_solid"), kSolidUnit);
    glUniform1i(p.uniform("u_visibility"), kVisibilityUnit);
    glUniformMatrix4fv(p.uniform("u_view_projection"), 1, GL_FALSE, glm::value_ptr(view_projection));
    glUniformMatrix4fv(p.uniform("u_grid_to_world"), 1, GL_FALSE, glm::value_ptr(s.grid.grid_to_world));
    glUniform3i(p.uniform("u_dims"), s.grid.dims.x, s.grid.dims.y, s.grid.dims.z);
    glUniform1i(p.uniform("u_axis"), axis);
    glUniform1f(p.uniform("u_plane"), static_cast<float>(layer) + 0.5f);
    glUniform1i(p.uniform("u_content"), static_cast<GLint>(settings.slice_content));
    glUniform1f(p.uniform("u_max_luminance"), s.max_luminance);
    glBindVertexArray(s.slice_vao.get());
    glDrawArrays(GL_TRIANGLE_STRIP, 0, 4);
  }
  glBindVertexArray(0);
  glBindFramebuffer(GL_FRAMEBUFFER, 0);
  check_gl("rendering a frame");
}

Image Renderer::read_image() const {
  const State& s = *state_;
  Image image;
  image.width = s.width;
  image.height = s.height;
  std::vector<std::uint8_t> rows(static_cast<std::size_t>(s.width) * static_cast<std::size_t>(s.height) * 3);
  glBindFramebuffer(GL_READ_FRAMEBUFFER, s.result_framebuffer.get());
  glPixelStorei(GL_PACK_ALIGNMENT, 1);
  glReadPixels(0, 0, s.width, s.height, GL_RGB, GL_UNSIGNED_BYTE, rows.data());
  glBindFramebuffer(GL_READ_FRAMEBUFFER, 0);
  check_gl("reading the image back");
  // GL's rows run bottom up.
  const std::size_t stride = static_cast<std::size_t>(s.width) * 3;
  image.rgb.resize(rows.size());
  for (int y = 0; y < s.height; ++y) {
    std::memcpy(&image.rgb[static_cast<std::size_t>(y) * stride],
                &rows[static_cast<std::size_t>(s.height - 1 - y) * stride], stride);
  }
  return image;
}

HdrImage Renderer::read_hdr() const {
  const State& s = *state_;
  HdrImage image;
  image.width = s.width;
  image.height = s.height;
  std::vector<float> rows(static_cast<std::size_t>(s.width) * static_cast<std::size_t>(s.height) * 3);
  glBindFramebuffer(GL_READ_FRAMEBUFFER, s.hdr_framebuffer.get());
  glPixelStorei(GL_PACK_ALIGNMENT, 1);
  glReadPixels(0, 0, s.width, s.height, GL_RGB, GL_FLOAT, rows.data());
  glBindFramebuffer(GL_READ_FRAMEBUFFER, 0);
  check_gl("reading the HDR image back");
  const std::size_t stride = static_cast<std::size_t>(s.width) * 3;
  image.rgb.resize(rows.size());
  for (int y = 0; y < s.height; ++y) {
    std::copy_n(&rows[static_cast<std::size_t>(s.height - 1 - y) * stride], stride,
                &image.rgb[static_cast<std::size_t>(y) * stride]);
  }
  return image;
}

}  // namespace irvol::viewer
