#include "viewer_app.hpp"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <iostream>
#include <sstream>

#define GLFW_INCLUDE_NONE
#include <GLFW/glfw3.h>
#include <backends/imgui_impl_glfw.h>
#include <backends/imgui_impl_opengl3.h>
#include <imgui.h>

#include <glm/geometric.hpp>
#include <glm/gtc/constants.hpp>
#include <glm/trigonometric.hpp>

#include "gl.hpp"
#include "irvol/error.hpp"
#include "irvol/io.hpp"
#include "volume_upload.hpp"

namespace irvol::viewer {

namespace {

using Clock = std::chrono::steady_clock;

double ms_since(Clock::time_point t) { return std::chrono::duration<double, std::milli>(Clock::now() - t).count(); }

std::string& glfw_last_error() {
  static std::string text;
  return text;
}

void record_glfw_error(int code, const char* description) {
  glfw_last_error() = std::string(description ? description : "unknown") + " (GLFW error 0x" + [code] {
    char buffer[16];
    std::snprintf(buffer, sizeof(buffer), "%x", static_cast<unsigned>(code));
    return std::string(buffer);
  }() + ")";
}

/// glfwInit/glfwTerminate, the window, and Dear ImGui's context and backends, torn down in reverse.
struct WindowSession {
  GLFWwindow* window = nullptr;
  bool imgui = false;

  WindowSession(int width, int height, bool resizable) {
    glfwSetErrorCallback(record_glfw_error);
    if (glfwInit() != GLFW_TRUE) {
      throw GraphicsError("no display for the viewer: " + glfw_last_error() +
                          " (run under X11, e.g. xvfb-run, or use irvol render for headless images)");
    }
    for (const auto& [major, minor] : {std::pair{4, 5}, std::pair{3, 3}}) {
      glfwDefaultWindowHints();
      glfwWindowHint(GLFW_CONTEXT_VERSION_MAJOR, major);
      glfwWindowHint(GLFW_CONTEXT_VERSION_MINOR, minor);
      glfwWindowHint(GLFW_OPENGL_PROFILE, GLFW_OPENGL_CORE_PROFILE);
      glfwWindowHint(GLFW_OPENGL_FORWARD_COMPAT, GLFW_TRUE);
      glfwWindowHint(GLFW_RESIZABLE, resizable ? GLFW_TRUE : GLFW_FALSE);
      window = glfwCreateWindow(width, height, "irvol view", nullptr, nullptr);
      if (window != nullptr) break;
    }
    if (window == nullptr) {
      const std::string reason = glfw_last_error();
      glfwTerminate();
      throw GraphicsError("no OpenGL 3.3 core window: " + reason);
    }
    glfwMakeContextCurrent(window);
    IMGUI_CHECKVERSION();
    ImGui::CreateContext();
    ImGui::GetIO().IniFilename = nullptr;  // no imgui.ini left in the working directory
    ImGui::StyleColorsDark();
    ImGui_ImplGlfw_InitForOpenGL(window, true);
    ImGui_ImplOpenGL3_Init("#version 330 core");
    imgui = true;
  }
  ~WindowSession() {
    if (imgui) {
      ImGui_ImplOpenGL3_Shutdown();
      ImGui_ImplGlfw_Shutdown();
      ImGui::DestroyContext();
    }
    if (window != nullptr) glfwDestroyWindow(window);
    glfwTerminate();
  }
  WindowSession(const WindowSession&) = delete;
  WindowSession& operator=(const WindowSession&) = delete;
};

/// A fly camera: eye, yaw and pitch; the target stays a fixed distance ahead so the clip planes fit.
struct FlyCamera {
  glm::vec3 eye{0.0f};
  float yaw = 0.0f;
  float pitch = 0.0f;
  float focus = 1.0f;
  Camera base;

  explicit FlyCamera(const Camera& camera) : eye(camera.eye), base(camera) {
    const glm::vec3 d = camera.target - camera.eye;
    focus = std::max(glm::length(d), 1e-6f);
    const glm::vec3 f = d / focus;
    yaw = std::atan2(f.x, f.z);
    pitch = std::asin(std::clamp(f.y, -1.0f, 1.0f));
  }
  glm::vec3 forward() const {
    return {std::cos(pitch) * std::sin(yaw), std::sin(pitch), std::cos(pitch) * std::cos(yaw)};
  }
  Camera camera() const {
    Camera c = base;
    c.eye = eye;
    c.target = eye + forward() * focus;
    c.up = glm::vec3(0.0f, 1.0f, 0.0f);
    return c;
  }
};

glm::vec3 hue_color(float hue) {
  const float h = (hue - std::floor(hue)) * 6.0f;
  const float x = 1.0f - std::fabs(std::fmod(h, 2.0f) - 1.0f);
  if (h < 1.0f) return {1.0f, x, 0.0f};
  if (h < 2.0f) return {x, 1.0f, 0.0f};
  if (h < 3.0f) return {0.0f, 1.0f, x};
  if (h < 4.0f) return {0.0f, x, 1.0f};
  if (h < 5.0f) return {x, 0.0f, 1.0f};
  return {1.0f, 0.0f, x};
}

/// Running averages for the panel: smooth enough to read, quick enough to follow a change.
struct Smoothed {
  double value = 0.0;
  bool started = false;
  void add(double sample) {
    value = started ? 0.9 * value + 0.1 * sample : sample;
    started = true;
  }
};

/// The window's back buffer as displayed, panel included (row 0 at the top).
Image read_window(int width, int height) {
  Image image;
  image.width = width;
  image.height = height;
  std::vector<std::uint8_t> rows(static_cast<std::size_t>(width) * static_cast<std::size_t>(height) * 3);
  glBindFramebuffer(GL_READ_FRAMEBUFFER, 0);
  glReadBuffer(GL_BACK);
  glPixelStorei(GL_PACK_ALIGNMENT, 1);
  glReadPixels(0, 0, width, height, GL_RGB, GL_UNSIGNED_BYTE, rows.data());
  check_gl("reading the window back");
  const std::size_t stride = static_cast<std::size_t>(width) * 3;
  image.rgb.resize(rows.size());
  for (int y = 0; y < height; ++y) {
    std::copy_n(&rows[static_cast<std::size_t>(height - 1 - y) * stride], stride,
                &image.rgb[static_cast<std::size_t>(y) * stride]);
  }
  return image;
}

}  // namespace

void require_display() {
  glfwSetErrorCallback(record_glfw_error);
  if (glfwInit() != GLFW_TRUE) {
    throw GraphicsError("no display for the viewer: " + glfw_last_error() +
                        " (run under X11, e.g. xvfb-run, or use irvol render for headless images)");
  }
  glfwTerminate();
}

ViewerReport run_viewer(Volume volume, ViewerConfig config) {
  const bool scripted = config.frames > 0;
  WindowSession session(config.width, config.height, !scripted);
  glfwSwapInterval(scripted ? 0 : 1);

  Renderer renderer(config.shader_dir);
  renderer.set_scene(volume.scene(), volume.grid(), volume.solid());
  // The panel edits the scene's punctual lights; the volume keeps its emitter pieces beside them.
  std::vector<Light> lights = volume.scene().lights;
  std::vector<glm::vec3> base_colors;
  for (const Light& l : lights) base_colors.push_back(l.color);
  renderer.set_lights(lights);
  // Chosen once for the window's context: with interop, the diffusion moves to the device shared with it.
  VolumeUpload transfer(volume.device_info(), config.device_options, config.force_host_copy);
  const Simulation* adopted = nullptr;
  const auto adopt = [&](Volume& v) {
    if (v.engine() != Engine::Diffusion || v.diffusion() == adopted) return;
    adopt_volume(v, transfer);
    adopted = v.diffusion();
  };
  adopt(volume);
  const DeviceInfo device = volume.device_info();

  RenderSettings& settings = config.settings;
  FlyCamera fly(config.camera);
  const Bounds bounds = volume.scene().bounds();
  const glm::vec3 scene_centre = bounds.empty() ? glm::vec3(0.0f) : 0.5f * (bounds.lo + bounds.hi);
  const glm::vec3 scene_extent = bounds.extent();
  const float scene_radius = std::max(0.5f * glm::length(scene_extent), 1e-6f);

  VolumeSetup setup = volume.setup();
  SimulationParams& params = setup.diffusion;
  int resolution = config.resolution;
  int updates_per_frame = config.updates_per_frame;
  int selected = lights.empty() ? -1 : 0;
  bool roaming = config.roaming, disco = false, paused = false;
  glm::vec3 roam_anchor = selected >= 0 ? lights[0].position : scene_centre;
  std::string message;
  int screenshot_count = 0;

  ViewerReport report;
  report.transfer_path = transfer.description();
  report.transfer_reason = transfer.choice().reason;
  report.gl = gl_description();
  Smoothed frame_ms, simulate_ms, read_ms, upload_ms, render_ms, direct_ms, gather_ms;
  double total_frame = 0, total_simulate = 0, total_read = 0, total_upload = 0, total_render = 0;
  double total_direct = 0, total_gather = 0;
  Smoothed bounce_ms;
  double total_bounce = 0.0;

  // Motion: the animations' time and the nodes moved by hand (offset, turn in degrees), applied to the pose.
  const Scene rest_scene = volume.scene();
  const std::vector<SceneAnimation> animations = rest_scene.animations;
  double animation_start = 0.0, animation_end = 0.0;
  for (std::size_t a = 0; a < animations.size(); ++a) {
    animation_start = a == 0 ? animations[a].start : std::min(animation_start, animations[a].start);
    animation_end = a == 0 ? animations[a].end : std::max(animation_end, animations[a].end);
  }
  const bool animated = config.pose && !animations.empty();
  double animation_time = config.start_time;
  float animation_speed = 1.0f;
  bool playing = config.play && animated, looping = true;
  std::vector<glm::vec4> node_moves(rest_scene.nodes.size(), glm::vec4(0.0f));
  int selected_node = rest_scene.nodes.empty() ? -1 : 0;
  bool pose_changed = false;
  Smoothed geometry_ms;
  double total_geometry = 0.0;
  std::string geometry_status;

  bool field_changed = true;  // the gather's field differs from what the renderer has
  bool mean_stale = true;     // the light texture does not hold the field's c0 (uploaded only for the light slice)
  // The direct light at the surface cells was computed anew: counted per frame.
  const auto count_direct = [&](const Volume& v) {
    if (!v.surfaces() || (v.engine() == Engine::Diffusion && v.setup().sources == SourceModel::Lights)) return;
    const double ms = v.surfaces()->direct_seconds() * 1e3;
    direct_ms.add(ms);
    total_direct += ms;
    ++report.direct_frames;
  };
  // Another engine, source model or bounce count: the volume builds what it lacks and starts its light again.
  const auto reconfigure = [&](VolumeSetup changed) {
    changed.resolution = setup.resolution;
    changed.grid = setup.grid;
    volume.reconfigure(changed);
    adopt(volume);
    setup = volume.setup();
    field_changed = true;
    count_direct(volume);
  };
  const auto start = Clock::now();
  auto last_frame = Clock::now();
  double last_x = 0.0, last_y = 0.0;
  glfwGetCursorPos(session.window, &last_x, &last_y);

  while (!glfwWindowShouldClose(session.window)) {
    const auto frame_started = Clock::now();
    const float dt = static_cast<float>(std::chrono::duration<double>(frame_started - last_frame).count());
    last_frame = frame_started;
    const float time = static_cast<float>(std::chrono::duration<double>(frame_started - start).count());
    glfwPollEvents();
    ImGui_ImplOpenGL3_NewFrame();
    ImGui_ImplGlfw_NewFrame();
    ImGui::NewFrame();
    const ImGuiIO& io = ImGui::GetIO();

    // Fly camera: right mouse button looks around, WASD moves, Q/E down and up, shift runs.
    double x = 0.0, y = 0.0;
    glfwGetCursorPos(session.window, &x, &y);
    if (!io.WantCaptureMouse && glfwGetMouseButton(session.window, GLFW_MOUSE_BUTTON_RIGHT) == GLFW_PRESS) {
      fly.yaw -= static_cast<float>(x - last_x) * 0.004f;
      fly.pitch = std::clamp(fly.pitch - static_cast<float>(y - last_y) * 0.004f, -1.55f, 1.55f);
    }
    last_x = x;
    last_y = y;
    if (!io.WantCaptureKeyboard) {
      const auto down = [&](int key) { return glfwGetKey(session.window, key) == GLFW_PRESS; };
      const float speed = scene_radius * (down(GLFW_KEY_LEFT_SHIFT) ? 2.0f : 0.5f) * dt;
      const glm::vec3 f = fly.forward();
      const glm::vec3 right = glm::normalize(glm::cross(f, glm::vec3(0.0f, 1.0f, 0.0f)));
      if (down(GLFW_KEY_W)) fly.eye += f * speed;
      if (down(GLFW_KEY_S)) fly.eye -= f * speed;
      if (down(GLFW_KEY_D)) fly.eye += right * speed;
      if (down(GLFW_KEY_A)) fly.eye -= right * speed;
      if (down(GLFW_KEY_E)) fly.eye.y += speed;
      if (down(GLFW_KEY_Q)) fly.eye.y -= speed;
    }
    // Dear ImGui 1.86's GLFW backend indexes keys by GLFW key code.
    bool take_screenshot = !io.WantCaptureKeyboard && ImGui::IsKeyPressed(GLFW_KEY_F12, false);

    bool lights_changed = false;
    bool params_changed = false;
    {
      ImGui::SetNextWindowPos(ImVec2(8, 8), ImGuiCond_FirstUseEver);
      ImGui::SetNextWindowSize(ImVec2(340, 0), ImGuiCond_FirstUseEver);
      ImGui::Begin("irvol");
      ImGui::Text("%s", device.name.c_str());
      const GridSpec& grid = volume.grid();
      if (volume.engine() == Engine::Gather) {
        ImGui::Text("grid %dx%dx%d, gather volume, %d bounces run", grid.dims.x, grid.dims.y, grid.dims.z,
                    volume.gather()->bounces_run());
      } else {
        ImGui::Text("grid %dx%dx%d, diffusion, %d updates run", grid.dims.x, grid.dims.y, grid.dims.z,
                    volume.diffusion()->updates_run());
      }
      const double cells = static_cast<double>(grid.cell_count());
      ImGui::Text("frame %.1f ms, simulation %.1f ms (%d updates)", frame_ms.value, simulate_ms.value,
                  updates_per_frame);
      ImGui::Text("cell updates/s %.3g",
                  simulate_ms.value > 0.0 ? cells * updates_per_frame / (simulate_ms.value * 1e-3) : 0.0);
      ImGui::Text("transfer: %s", report.transfer_path.c_str());
      ImGui::Text("  read %.2f ms, upload %.2f ms, render %.1f ms", read_ms.value, upload_ms.value, render_ms.value);
      ImGui::TextWrapped("%s, because %s", to_string(transfer.choice().path).c_str(), report.transfer_reason.c_str());
      if (ImGui::CollapsingHeader("Simulation", ImGuiTreeNodeFlags_DefaultOpen)) {
        ImGui::Checkbox("pause", &paused);
        ImGui::SameLine();
        if (ImGui::Button("reset light")) {
          volume.restart();
          field_changed = true;
        }
        ImGui::SliderInt("updates/frame", &updates_per_frame, 0, 16);
        // The diffusion's parameters (the gather volume has its rays, set on the command line).
        ImGui::BeginDisabled(volume.engine() != Engine::Diffusion);
        const char* kernels[] = {"blur", "contribution", "final"};
        int kernel = static_cast<int>(params.kernel);
        if (ImGui::Combo("kernel", &kernel, kernels, 3)) {
          params.kernel = static_cast<KernelKind>(kernel);
          params_changed = true;
        }
        const char* neighbourhoods[] = {"6", "18", "26"};
        int neighbourhood = params.neighbours == 6 ? 0 : params.neighbours == 18 ? 1 : 2;
        if (ImGui::Combo("neighbours", &neighbourhood, neighbourhoods, 3)) {
          params.neighbours = neighbourhood == 0 ? 6 : neighbourhood == 1 ? 18 : 26;
          params_changed = true;
        }
        params_changed |= ImGui::SliderFloat("preservation", &params.preservation, 0.9f, 1.0f, "%.4f");
        const char* storages[] = {"float", "half"};
        int storage = params.storage == Storage::Half ? 1 : 0;
        if (ImGui::Combo("storage", &storage, storages, 2)) {
          params.storage = storage == 1 ? Storage::Half : Storage::Float;
          params_changed = true;
        }
        ImGui::BeginDisabled(setup.sources == SourceModel::Surfaces);
        params_changed |=
            ImGui::Checkbox(setup.sources == SourceModel::Surfaces ? "visibility (lights model only)" : "visibility",
                            &params.visibility);
        params_changed |= ImGui::SliderFloat("threshold", &params.visibility_threshold, 0.0f, 1.0f);
        ImGui::EndDisabled();
        ImGui::EndDisabled();
        ImGui::SliderInt("resolution", &resolution, 8, 192);
        if (config.rebuild && ImGui::Button("re-voxelize")) {
          try {
            VolumeSetup changed = setup;
            changed.resolution = resolution;
            changed.grid.reset();
            Volume rebuilt = config.rebuild(changed);
            rebuilt.set_lights(lights);
            adopt(rebuilt);
            report.transfer_path = transfer.description();
            report.transfer_reason = transfer.choice().reason;
            volume = std::move(rebuilt);
            setup = volume.setup();
            field_changed = true;
            renderer.set_scene(volume.scene(), volume.grid(), volume.solid());
            renderer.set_lights(lights);
            pose_changed = true;  // the new volume is voxelized in the rest pose
            message.clear();
          } catch (const std::exception& e) {
            message = e.what();
          }
        }
      }
      if (ImGui::CollapsingHeader("Volume", ImGuiTreeNodeFlags_DefaultOpen)) {
        bool gather = volume.engine() == Engine::Gather;
        if (ImGui::Checkbox("gather volume (rays through the grid; off: the diffusion)", &gather)) {
          try {
            VolumeSetup changed = setup;
            changed.engine = gather ? Engine::Gather : Engine::Diffusion;
            // The visibility extension is the diffusion's alone.
            if (gather) changed.diffusion.visibility = false;
            reconfigure(changed);
            message.clear();
          } catch (const std::exception& e) {
            message = std::string(gather ? "gather: " : "diffusion: ") + e.what();
          }
        }
        if (const GatherVolume* d = volume.engine() == Engine::Gather ? volume.gather() : nullptr) {
          ImGui::TextWrapped("%s", d->description().c_str());
          if (setup.sources == SourceModel::Surfaces) {
            ImGui::Text("%d bounces (updates/frame per frame), %.2f ms each", d->bounces_run(), bounce_ms.value);
            ImGui::Text("last change %.2e of the radiosity", static_cast<double>(report.last_change));
          } else {
            ImGui::Text("the lights' direct light, %.2f ms per change", d->last_seconds() * 1e3);
          }
        }
      }
      if (ImGui::CollapsingHeader("Sources", ImGuiTreeNodeFlags_DefaultOpen)) {
        const char* models[] = {"lights", "surfaces"};
        int model = static_cast<int>(setup.sources);
        if (ImGui::Combo("sources", &model, models, 2) && model != static_cast<int>(setup.sources)) {
          try {
            VolumeSetup changed = setup;
            changed.sources = static_cast<SourceModel>(model);
            // Each model's own preservation factor (the surfaces model's calibration needs f = 1); the visibility
            // extension tracks the nearest light of held light cells, which the surfaces hold none of.
            changed.diffusion.preservation = default_preservation(changed.sources);
            if (changed.sources == SourceModel::Surfaces) changed.diffusion.visibility = false;
            reconfigure(changed);
            message.clear();
          } catch (const std::exception& e) {
            message = std::string("surfaces: ") + e.what();
          }
        }
        const int bounces = setup.bounce.bounces;
        ImGui::BeginDisabled(volume.engine() != Engine::Diffusion);
        const std::string shown = bounces == 0 ? "all" : std::to_string(bounces);
        if (ImGui::BeginCombo("bounces", shown.c_str())) {
          for (int b = 0; b <= 8; ++b) {
            if (ImGui::Selectable(b == 0 ? "all (continuous feedback)" : std::to_string(b).c_str(),
                                  b == bounces) &&
                b != bounces) {
              VolumeSetup changed = setup;
              changed.bounce.bounces = b;
              reconfigure(changed);
            }
          }
          ImGui::EndCombo();
        }
        ImGui::EndDisabled();
        if (setup.sources == SourceModel::Surfaces) {
          const SurfaceSources& surfaces = *volume.surfaces();
          ImGui::Text("%zu surface cells, direct light %.2f ms", surfaces.cells().size(),
                      direct_ms.started ? direct_ms.value : surfaces.direct_seconds() * 1e3);
          if (volume.engine() == Engine::Diffusion) {
            if (bounces == 0) {
              ImGui::Text("%d gathers (every frame), %.2f ms each", volume.gathers(), gather_ms.value);
            } else {
              ImGui::Text("%d of %d gathers", volume.gathers(), bounces - 1);
            }
            ImGui::Text("reflected power %.4g", surfaces.reflected_power());
          }
        } else {
          ImGui::TextDisabled("bounces: with surfaces (lights carry all)");
        }
      }
      if (ImGui::CollapsingHeader("Motion", ImGuiTreeNodeFlags_DefaultOpen)) {
        if (animated) {
          ImGui::Checkbox("play", &playing);
          ImGui::SameLine();
          ImGui::Checkbox("loop", &looping);
          float t = static_cast<float>(animation_time);
          if (ImGui::SliderFloat("time", &t, static_cast<float>(animation_start), static_cast<float>(animation_end),
                                 "%.3f s")) {
            animation_time = t;
            pose_changed = true;
          }
          ImGui::SliderFloat("speed", &animation_speed, 0.1f, 4.0f, "%.2fx", ImGuiSliderFlags_Logarithmic);
        } else {
          ImGui::TextDisabled("no animations in the scene");
        }
        if (selected_node >= 0) {
          const auto& nodes = rest_scene.nodes;
          if (ImGui::BeginCombo("node", nodes[static_cast<std::size_t>(selected_node)].name.c_str())) {
            for (int n = 0; n < static_cast<int>(nodes.size()); ++n) {
              if (ImGui::Selectable(nodes[static_cast<std::size_t>(n)].name.c_str(), n == selected_node)) selected_node = n;
            }
            ImGui::EndCombo();
          }
          glm::vec4& move = node_moves[static_cast<std::size_t>(selected_node)];
          pose_changed |= ImGui::DragFloat3("offset", &move.x, scene_radius * 0.002f);
          pose_changed |= ImGui::SliderFloat("turn", &move.w, -180.0f, 180.0f, "%.1f deg");
          if (ImGui::Button("reset node")) {
            move = glm::vec4(0.0f);
            pose_changed = true;
          }
        }
        if (!geometry_status.empty()) ImGui::TextWrapped("%s", geometry_status.c_str());
      }
      if (ImGui::CollapsingHeader("Lights", ImGuiTreeNodeFlags_DefaultOpen)) {
        if (ImGui::Button("add light")) {
          Light light;
          light.name = "light " + std::to_string(lights.size());
          light.position = selected >= 0 ? lights[static_cast<std::size_t>(selected)].position : scene_centre;
          light.color = selected >= 0 ? base_colors[static_cast<std::size_t>(selected)] : glm::vec3(10.0f);
          lights.push_back(light);
          base_colors.push_back(light.color);
          selected = static_cast<int>(lights.size()) - 1;
          lights_changed = true;
        }
        ImGui::SameLine();
        if (selected >= 0 && ImGui::Button("remove")) {
          lights.erase(lights.begin() + selected);
          base_colors.erase(base_colors.begin() + selected);
          selected = lights.empty() ? -1 : std::min(selected, static_cast<int>(lights.size()) - 1);
          lights_changed = true;
        }
        for (int i = 0; i < static_cast<int>(lights.size()); ++i) {
          if (ImGui::Selectable(lights[static_cast<std::size_t>(i)].name.c_str(), selected == i)) {
            selected = i;
            roam_anchor = lights[static_cast<std::size_t>(i)].position;
          }
        }
        if (selected >= 0) {
          Light& light = lights[static_cast<std::size_t>(selected)];
          if (ImGui::DragFloat3("position", &light.position.x, scene_radius * 0.005f)) {
            roam_anchor = light.position;
            lights_changed = true;
          }
          glm::vec3& base = base_colors[static_cast<std::size_t>(selected)];
          float intensity = std::max({base.x, base.y, base.z, 1e-6f});
          glm::vec3 hue = base / intensity;
          const bool recoloured = ImGui::ColorEdit3("colour", &hue.x);
          const bool rescaled = ImGui::SliderFloat("intensity", &intensity, 0.0f, 100.0f, "%.2f");
          if (recoloured || rescaled) {
            base = hue * intensity;
            light.color = base;
            lights_changed = true;
          }
        }
        ImGui::Checkbox("roam (selected light on a path)", &roaming);
        ImGui::Checkbox("disco (cycling colours)", &disco);
      }
      if (ImGui::CollapsingHeader("View", ImGuiTreeNodeFlags_DefaultOpen)) {
        const char* modes[] = {"volume only", "direct only", "direct + volume"};
        int mode = static_cast<int>(settings.lighting);
        if (ImGui::Combo("lighting", &mode, modes, 3)) settings.lighting = static_cast<LightingMode>(mode);
        ImGui::Checkbox("shadows", &settings.shadows);
        ImGui::SameLine();
        ImGui::Checkbox("normal-aware lookup", &settings.normal_aware);
        ImGui::SliderFloat("normal offset", &settings.normal_offset_cells, 0.0f, 2.0f, "%.2f cells");
        const char* tone_maps[] = {"filmic", "reinhard", "clamp"};
        int tone_map = static_cast<int>(settings.tone_map);
        if (ImGui::Combo("tone map", &tone_map, tone_maps, 3)) settings.tone_map = static_cast<ToneMap>(tone_map);
        ImGui::SliderFloat("exposure", &settings.exposure, 0.05f, 20.0f, "%.2f", ImGuiSliderFlags_Logarithmic);
        ImGui::SliderFloat("ambient", &settings.ambient, 0.0f, 0.2f);
        ImGui::Checkbox("solid cells", &settings.show_solid_cells);
        ImGui::SameLine();
        ImGui::Checkbox("lights", &settings.show_lights);
        ImGui::Checkbox("slice", &settings.show_slice);
        const char* axes[] = {"x", "y", "z"};
        ImGui::Combo("slice axis", &settings.slice_axis, axes, 3);
        const int layers = volume.grid().dims[std::clamp(settings.slice_axis, 0, 2)];
        if (settings.slice_cell < 0) settings.slice_cell = layers / 2;
        ImGui::SliderInt("slice cell", &settings.slice_cell, 0, layers - 1);
        const char* contents[] = {"light", "solid", "visibility"};
        int content = static_cast<int>(settings.slice_content);
        if (ImGui::Combo("slice shows", &content, contents, 3))
          settings.slice_content = static_cast<SliceContent>(content);
        take_screenshot |= ImGui::Button("screenshot (F12)");
      }
      if (!message.empty()) ImGui::TextWrapped("%s", message.c_str());
      ImGui::End();
    }

    // Lights that move or change colour by themselves.
    if (roaming && selected >= 0) {
      const float t = time * 0.5f;
      lights[static_cast<std::size_t>(selected)].position =
          glm::vec3(scene_centre.x + 0.35f * scene_extent.x * std::sin(t), roam_anchor.y,
                    scene_centre.z + 0.35f * scene_extent.z * std::sin(2.0f * t));
      lights_changed = true;
    }
    if (disco) {
      for (std::size_t i = 0; i < lights.size(); ++i) {
        const float intensity = std::max({base_colors[i].x, base_colors[i].y, base_colors[i].z});
        lights[i].color =
            intensity * hue_color(time * 0.3f + static_cast<float>(i) / static_cast<float>(lights.size()));
      }
      lights_changed = true;
    }
    if (params_changed) {
      try {
        volume.set_diffusion_params(params);
        message.clear();
      } catch (const std::exception& e) {
        message = e.what();
        params = volume.setup().diffusion;
      }
    }
    // The animations' clock: wall time while playing, 1/30 s a frame in scripted runs (the same frames every run).
    if (playing) {
      animation_time += static_cast<double>(animation_speed) * (scripted ? 1.0 / 30.0 : static_cast<double>(dt));
      if (animation_time > animation_end) {
        if (looping && animation_end > animation_start) {
          animation_time = animation_start + std::fmod(animation_time - animation_start, animation_end - animation_start);
        } else {
          animation_time = animation_end;
          playing = false;
        }
      }
      pose_changed = true;
    }
    if (pose_changed) {
      pose_changed = false;
      try {
        Scene posed = animated ? config.pose(animation_time) : rest_scene;
        for (std::size_t n = 0; n < node_moves.size() && n < posed.nodes.size(); ++n) {
          const glm::vec4& m = node_moves[n];
          if (m != glm::vec4(0.0f)) move_node(posed, n, glm::vec3(m), glm::radians(m.w));
        }
        posed.lights = lights;  // the panel's lights stay as the panel has them
        const GeometryUpdate update = volume.update_geometry(posed);
        if (update.triangles_moved > 0 || update.lights_changed) {
          const double ms = update.seconds * 1e3;
          geometry_ms.add(ms);
          total_geometry += ms;
          ++report.geometry_updates;
          renderer.set_scene(volume.scene(), volume.grid(), volume.solid());
          field_changed = true;
          count_direct(volume);
        }
        std::ostringstream status;
        status.setf(std::ios::fixed);
        status.precision(1);
        status << "geometry " << geometry_ms.value << " ms: " << update.cells_changed << " cells, "
               << update.surface_cells_changed << " surface cells changed, " << update.rays_traced << " of "
               << update.rays << " rays traced again";
        geometry_status = status.str();
        message.clear();
      } catch (const std::exception& e) {
        message = e.what();
        playing = false;
      }
    }
    if (lights_changed) {
      volume.set_lights(lights, true);
      count_direct(volume);
      field_changed = true;
      renderer.set_lights(lights);
    }

    auto stage = Clock::now();
    const int ran = paused ? 0 : updates_per_frame;
    const bool gather = volume.engine() == Engine::Gather;
    const VolumeRun step = volume.advance(ran);
    const double sim = ms_since(stage);
    if (gather && step.convergence.updates > 0) {
      const double ms = step.seconds * 1e3 / step.convergence.updates;
      for (int b = 0; b < step.convergence.updates; ++b) bounce_ms.add(ms);
      total_bounce += step.seconds * 1e3;
      report.gather_bounces += step.convergence.updates;
      report.last_change = step.convergence.last_change;
      field_changed = true;
    }
    if (step.bounces.gathers > 0) {
      const double ms = step.gather_seconds * 1e3;
      gather_ms.add(ms);
      total_gather += ms;
      report.gathers += step.bounces.gathers;
    }
    UploadTimings transfer_timings;
    const bool slice_shows_light = settings.show_slice && settings.slice_content == SliceContent::Light;
    if (gather && slice_shows_light && mean_stale) field_changed = true;
    // V is read back only while a slice shows it (an extra copy per frame).
    const bool with_visibility = settings.show_slice && settings.slice_content == SliceContent::Visibility;
    if (!gather || field_changed) {
      // The gather's field by a host copy, only when it changed; its c0 (the irradiance averaged over directions)
      // also as the light texture while the light slice shows it.
      transfer_timings = upload_volume(volume, transfer, renderer, slice_shows_light, with_visibility);
      if (gather) {
        mean_stale = !slice_shows_light;
        field_changed = false;
      }
    }

    int fb_width = 0, fb_height = 0;
    glfwGetFramebufferSize(session.window, &fb_width, &fb_height);
    stage = Clock::now();
    if (fb_width > 0 && fb_height > 0) {
      // The surfaces model's diffusion is read at the reach points, as its gather reads it.
      set_lookup(volume, settings);
      renderer.render(fly.camera(), settings, fb_width, fb_height);
      glFinish();
    }
    const double render = ms_since(stage);

    glBindFramebuffer(GL_READ_FRAMEBUFFER, renderer.result_framebuffer());
    glBindFramebuffer(GL_DRAW_FRAMEBUFFER, 0);
    glBlitFramebuffer(0, 0, fb_width, fb_height, 0, 0, fb_width, fb_height, GL_COLOR_BUFFER_BIT, GL_NEAREST);
    glBindFramebuffer(GL_FRAMEBUFFER, 0);
    ImGui::Render();
    ImGui_ImplOpenGL3_RenderDrawData(ImGui::GetDrawData());

    ++report.frames;
    const bool last = scripted && report.frames >= config.frames;
    if ((take_screenshot || last) && fb_width > 0) {
      // The scripted run's last frame goes to --screenshot; the key writes numbered files in the working directory.
      const std::string path =
          last ? config.screenshot : "irvol-screenshot-" + std::to_string(screenshot_count) + ".png";
      if (!path.empty()) {
        try {
          write_file_atomic(
              path, png_bytes(config.screenshot_panel ? read_window(fb_width, fb_height) : renderer.read_image()));
          message = "wrote " + path;
          if (!scripted) std::cerr << "irvol: screenshot " << path << "\n";
        } catch (const Error& e) {
          if (last) throw;
          message = e.what();
        }
      }
      ++screenshot_count;
    }
    glfwSwapBuffers(session.window);
    const double frame = ms_since(frame_started);
    frame_ms.add(frame);
    simulate_ms.add(sim);
    read_ms.add(transfer_timings.read_ms);
    upload_ms.add(transfer_timings.upload_ms);
    render_ms.add(render);
    total_frame += frame;
    total_simulate += sim;
    total_read += transfer_timings.read_ms;
    total_upload += transfer_timings.upload_ms;
    total_render += render;
    if (last) break;
  }
  if (report.frames > 0) {
    const double n = report.frames;
    report.mean_frame_ms = total_frame / n;
    report.mean_simulate_ms = total_simulate / n;
    report.mean_read_ms = total_read / n;
    report.mean_upload_ms = total_upload / n;
    report.mean_render_ms = total_render / n;
  }
  report.sources = to_string(volume.setup().sources);
  if (volume.setup().sources == SourceModel::Surfaces) {
    report.surface_cells = volume.surfaces()->cells().size();
    report.reflected_power = volume.surfaces()->reflected_power();
  }
  if (report.direct_frames > 0) report.mean_direct_ms = total_direct / report.direct_frames;
  if (report.gathers > 0) report.mean_gather_ms = total_gather / report.gathers;
  if (report.geometry_updates > 0) report.mean_geometry_ms = total_geometry / report.geometry_updates;
  report.animation_time = animation_time;
  report.gather = volume.engine() == Engine::Gather;
  if (report.gather_bounces > 0) report.mean_bounce_ms = total_bounce / report.gather_bounces;
  check_gl("the viewer's last frame");
  return report;
}

}  // namespace irvol::viewer
