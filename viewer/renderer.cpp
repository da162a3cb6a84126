#include "renderer.hpp"

#include <algorithm>
#include <array>
#include <cmath>
#include <cstring>

#include <glm/geometric.hpp>
#include <glm/gtc/matrix_transform.hpp>
#include <glm/gtc/type_ptr.hpp>
#include <glm/mat4x4.hpp>

#include "irvol/error.hpp"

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

}  // namespace

struct Renderer::State {
  Program scene_program, shadow_program, tonemap_program, cubes_program, slice_program;

  BufferObject mesh_buffer;
  VertexArray mesh_vao;
  GLsizei mesh_vertices = 0;

  BufferObject cube_buffer, solid_instances, light_instances, slice_buffer;
  VertexArray solid_vao, light_vao, slice_vao, empty_vao;
  GLsizei solid_count = 0, light_marker_count = 0;

  Texture light_texture, solid_texture, visibility_texture;
  std::array<Texture, kMaxDirectLights> shadow_maps;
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
  std::vector<PointLight> lights;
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
    for (std::size_t i = 0; i < lights.size() && i < kMaxDirectLights; ++i) {
      far = std::max(far, glm::length(lights[i].position - scene_centre) + scene_radius);
    }
    return std::max(far, 1e-6f) * 1.01f;
  }

  void render_shadow_maps(int size) {
    if (size != shadow_size) {
      for (Texture& t : shadow_maps) t.reset();
      shadow_size = size;
    }
    const int count = static_cast<int>(std::min<std::size_t>(lights.size(), kMaxDirectLights));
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
    glBindVertexArray(mesh_vao.get());
    for (int i = 0; i < count; ++i) {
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
    glBindVertexArray(0);
    glBindFramebuffer(GL_FRAMEBUFFER, 0);
    shadows_dirty = false;
    check_gl("rendering shadow maps");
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

  // Flat-shaded, unindexed: each triangle's normal and material colour on its three vertices.
  std::vector<float> vertices;
  vertices.reserve(scene.triangle_count() * 27);
  for (std::size_t t = 0; t < scene.triangle_count(); ++t) {
    const glm::vec3 a = scene.positions[scene.indices[3 * t]];
    const glm::vec3 b = scene.positions[scene.indices[3 * t + 1]];
    const glm::vec3 c = scene.positions[scene.indices[3 * t + 2]];
    glm::vec3 n = glm::cross(b - a, c - a);
    const float length = glm::length(n);
    n = length > 0.0f && std::isfinite(length) ? n / length : glm::vec3(0.0f, 1.0f, 0.0f);
    const std::size_t m = t < scene.triangle_material.size() ? scene.triangle_material[t] : 0;
    const glm::vec3 color = m < scene.materials.size() ? scene.materials[m].base_color : glm::vec3(0.8f);
    for (const glm::vec3& p : {a, b, c})
      vertices.insert(vertices.end(), {p.x, p.y, p.z, n.x, n.y, n.z, color.x, color.y, color.z});
  }
  s.mesh_vertices = static_cast<GLsizei>(vertices.size() / 9);
  s.mesh_buffer = make_buffer();
  s.mesh_vao = make_vertex_array();
  glBindVertexArray(s.mesh_vao.get());
  glBindBuffer(GL_ARRAY_BUFFER, s.mesh_buffer.get());
  glBufferData(GL_ARRAY_BUFFER, static_cast<GLsizeiptr>(vertices.size() * sizeof(float)), vertices.data(),
               GL_STATIC_DRAW);
  for (GLuint attribute = 0; attribute < 3; ++attribute) {
    glEnableVertexAttribArray(attribute);
    glVertexAttribPointer(attribute, 3, GL_FLOAT, GL_FALSE, 9 * sizeof(float),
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
  s.has_scene = true;
  s.shadows_dirty = true;
  check_gl("uploading the scene");
}

void Renderer::set_lights(const std::vector<PointLight>& lights) {
  State& s = *state_;
  bool moved = lights.size() != s.lights.size();
  for (std::size_t i = 0; !moved && i < lights.size(); ++i) moved = lights[i].position != s.lights[i].position;
  s.lights = lights;
  if (moved) s.shadows_dirty = true;
  std::vector<float> markers;
  const float half = 0.01f * s.scene_radius;
  for (const PointLight& light : lights) {
    const float peak = std::max({light.color.x, light.color.y, light.color.z, 1e-6f});
    const glm::vec3 c = light.color / peak;
    markers.insert(markers.end(), {light.position.x, light.position.y, light.position.z, half, c.x, c.y, c.z});
  }
  s.light_marker_count = static_cast<GLsizei>(markers.size() / 7);
  glBindBuffer(GL_ARRAY_BUFFER, s.light_instances.get());
  glBufferData(GL_ARRAY_BUFFER, static_cast<GLsizeiptr>(std::max<std::size_t>(markers.size(), 1) * sizeof(float)),
               markers.empty() ? nullptr : markers.data(), GL_DYNAMIC_DRAW);
  glBindBuffer(GL_ARRAY_BUFFER, 0);
}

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
  const int light_count = static_cast<int>(std::min<std::size_t>(s.lights.size(), kMaxDirectLights));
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
    glUniform1f(p.uniform("u_ambient"), settings.ambient);
    glUniform1f(p.uniform("u_falloff_distance"), std::max(settings.falloff_fraction, 0.0f) * 2.0f * s.scene_radius);
    glUniform1i(p.uniform("u_light_count"), light_count);
    std::array<float, 3 * kMaxDirectLights> positions{}, colors{};
    for (int i = 0; i < light_count; ++i) {
      for (int c = 0; c < 3; ++c) {
        positions[static_cast<std::size_t>(3 * i + c)] = s.lights[static_cast<std::size_t>(i)].position[c];
        colors[static_cast<std::size_t>(3 * i + c)] = s.lights[static_cast<std::size_t>(i)].color[c];
      }
    }
    glUniform3fv(p.uniform("u_light_position"), kMaxDirectLights, positions.data());
    glUniform3fv(p.uniform("u_light_color"), kMaxDirectLights, colors.data());
    glUniform1i(p.uniform("u_shadows"), shadows);
    glUniform1f(p.uniform("u_shadow_far"), s.shadow_far());
    glUniform1f(p.uniform("u_shadow_texel"), 2.0f / static_cast<float>(std::max(s.shadow_size, 1)));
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
