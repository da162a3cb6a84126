// CL/GL interop (cl_khr_gl_sharing, docs/interop.md): the choice between interop and the host copy, the copy
// kernel of kernels/interop.cl on every device (into a plain buffer, which needs no sharing), and, on every device
// that shares the headless EGL context, the interop upload against the host copy. Where no device reports the
// extension (PoCL, Mesa 22's rusticl) the last test skips and says so.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <cstring>
#include <sstream>

#include "cl/device_impl.hpp"
#include "cl/typed_kernel.hpp"
#include "headless_context.hpp"
#include "irvol/gl_sharing.hpp"
#include "irvol/layout.hpp"
#include "irvol/voxelize.hpp"
#include "renderer.hpp"
#include "test_support.hpp"
#include "volume_upload.hpp"

namespace irvol {
namespace {

/// Why no headless OpenGL context can be made here ("" when one can).
const std::string& no_gl_reason() {
  static const std::string reason = [] {
    try {
      viewer::HeadlessContext context;
      return std::string();
    } catch (const std::exception& e) {
      return std::string(e.what());
    }
  }();
  return reason;
}

std::vector<DeviceInfo> listed_devices() {
  try {
    return list_devices();
  } catch (const Error&) {
    return {};
  }
}

/// "NAME (PLATFORM, DRIVER)" of every device, separated by "; ".
std::string describe(const std::vector<DeviceInfo>& devices) {
  std::string text;
  for (const DeviceInfo& d : devices) {
    text += (text.empty() ? "" : "; ") + d.name + " (" + d.platform_name + " " + d.platform_version + ")";
  }
  return text.empty() ? "none" : text;
}

DeviceInfo device_named(const std::string& name, bool gl_sharing) {
  DeviceInfo info;
  info.platform_index = 1;
  info.device_index = 0;
  info.platform_name = "Test Platform";
  info.name = name;
  info.gl_sharing = gl_sharing;
  return info;
}

TEST(InteropChoice, DeviceWithoutTheExtensionGetsTheHostCopy) {
  const DeviceInfo cpu = device_named("cpu-device", false);
  const viewer::UploadChoice choice = viewer::choose_upload_path(cpu, {cpu}, false);
  EXPECT_EQ(choice.path, viewer::UploadPath::HostCopy);
  EXPECT_EQ(choice.reason, "cpu-device (Test Platform) does not report cl_khr_gl_sharing");
}

TEST(InteropChoice, DeviceThatSharesTheContextGetsInterop) {
  const DeviceInfo gpu = device_named("gpu-device", true);
  DeviceInfo other = gpu;
  other.device_index = 1;
  const viewer::UploadChoice chosen = viewer::choose_upload_path(gpu, {other, gpu}, false);
  EXPECT_EQ(chosen.path, viewer::UploadPath::Interop);
  EXPECT_NE(chosen.reason.find("gpu-device (Test Platform) shares the OpenGL context"), std::string::npos)
      << chosen.reason;

  // The extension alone is not enough: the context must be one the device shares.
  const viewer::UploadChoice elsewhere =
      viewer::choose_upload_path(gpu, {other}, false, {"Test Platform: clGetGLContextInfoKHR: CL_INVALID_OPERATION"});
  EXPECT_EQ(elsewhere.path, viewer::UploadPath::HostCopy);
  EXPECT_EQ(elsewhere.reason,
            "gpu-device (Test Platform) reports cl_khr_gl_sharing but does not share this OpenGL context: Test "
            "Platform: clGetGLContextInfoKHR: CL_INVALID_OPERATION");

  const viewer::UploadChoice forced = viewer::choose_upload_path(gpu, {gpu}, true);
  EXPECT_EQ(forced.path, viewer::UploadPath::HostCopy);
  EXPECT_NE(forced.reason.find("forced"), std::string::npos) << forced.reason;
}

/// Every device present, under a real headless context: one without the extension gets the host copy and the
/// reason, devices_for_gl_context() names none of them (and asks no runtime without the extension), and the
/// renderer's upload works by the path chosen.
TEST(InteropChoice, EveryDeviceHereGetsAPathAndAReason) {
  const std::vector<DeviceInfo> devices = listed_devices();
  if (devices.empty()) GTEST_SKIP() << "no OpenCL device: " << test::no_device_reason();
  if (!no_gl_reason().empty()) GTEST_SKIP() << "no headless OpenGL: " << no_gl_reason();
  viewer::HeadlessContext context;
  const GlContextHandles gl = viewer::current_gl_context();
  EXPECT_EQ(gl.api, GlContextHandles::Api::Egl) << "a HeadlessContext is EGL's";
  EXPECT_NE(gl.context, nullptr);
  std::vector<std::string> notes;
  const std::vector<DeviceInfo> sharing = devices_for_gl_context(gl, &notes);
  for (const DeviceInfo& d : sharing) EXPECT_TRUE(d.gl_sharing) << d.name << " shares without the extension";
  for (const DeviceInfo& d : devices) {
    SCOPED_TRACE(d.name + " (" + d.platform_name + ")");
    viewer::VolumeUpload upload(d, DeviceOptions{}, false);
    if (!d.gl_sharing) {
      EXPECT_EQ(upload.choice().path, viewer::UploadPath::HostCopy);
      EXPECT_EQ(upload.choice().reason, d.name + " (" + d.platform_name + ") does not report cl_khr_gl_sharing");
      EXPECT_EQ(upload.description(), viewer::HostCopyUpload::description());
    }
    const viewer::VolumeUpload forced(d, DeviceOptions{}, true);
    EXPECT_EQ(forced.choice().path, viewer::UploadPath::HostCopy);
  }
  // A device that was not opened shared with OpenGL cannot have its buffers shared.
  EXPECT_FALSE(shares_gl(test::all_devices().front()));
  EXPECT_THROW(SharedGlBuffer(test::all_devices().front(), 1u), UsageError);
}

/// kernels/interop.cl on every device, into a plain buffer (the layout copy_light_to writes into the shared
/// one): the light of download_light() (the solid cells' sign dropped), alpha 1, exactly for RGBA32F and rounded
/// to the nearest half (clamped to 65504) for RGBA16F.
IRVOL_DEVICE_TEST_SUITE(InteropKernel);

TEST_P(InteropKernel, CopiesTheLightAsTexels) {
  Device& device = device_under_test();
  Device::Impl& dev = device.impl();
  const glm::ivec3 dims(7, 5, 3);
  const GridLayout layout(dims);
  const std::size_t cells = static_cast<std::size_t>(dims.x) * dims.y * dims.z;
  std::uint32_t state = 2024u;
  const auto next = [&state] {
    state = state * 1664525u + 1013904223u;
    return float(state >> 8) / float(1u << 24);
  };
  for (const Storage storage : {Storage::Float, Storage::Half}) {
    SCOPED_TRACE(to_string(storage));
    const StorageFormat format = StorageFormat::of(storage);
    std::vector<float> light(cells * 3);
    std::vector<unsigned char> raw(layout.buffer_bytes(format.light_bytes_per_cell), 0);
    for (std::size_t c = 0; c < cells; ++c) {
      for (int ch = 0; ch < 3; ++ch)
        light[3 * c + std::size_t(ch)] = format.round(next() < 0.1f ? 0.0f : 8.0f * next());
      if (c == 5) light[3 * c] = storage == Storage::Float ? 1.0e6f : 65504.0f;  // beyond half range as float
      const float sign = next() < 0.3f ? -1.0f : 1.0f;
      format.encode_light(&light[3 * c], sign, raw.data() + layout.padded_index(c) * format.light_bytes_per_cell);
    }
    std::string options = GridLayout::device_defines();
    if (!format.device_defines().empty()) options += " " + format.device_defines();
    const cl::Program program = dev.program("interop.cl", options);
    cl::Buffer in = dev.create_buffer(CL_MEM_READ_ONLY, raw.size());
    dev.queue.enqueueWriteBuffer(in, CL_TRUE, 0, raw.size(), raw.data());
    for (const LightTexels texels : {LightTexels::Rgba32F, LightTexels::Rgba16F}) {
      const bool half = texels == LightTexels::Rgba16F;
      SCOPED_TRACE(half ? "RGBA16F" : "RGBA32F");
      TypedKernel<cl::Buffer, cl_int, cl_int, cl_int, cl_int, cl_long, cl::Buffer> kernel(
          program, half ? "light_to_rgba16f" : "light_to_rgba32f");
      cl::Buffer out = dev.create_buffer(CL_MEM_WRITE_ONLY, cells * bytes_per_texel(texels));
      kernel.bind(in, dims.x, dims.y, dims.z, static_cast<cl_int>(layout.pitch()), static_cast<cl_long>(layout.plane()),
                  out);
      dev.enqueue(kernel.get(), cl::NDRange(std::size_t(dims.x), std::size_t(dims.y), std::size_t(dims.z)));
      std::vector<float> texels_read(cells * 4);
      if (half) {
        std::vector<cl_half> halves(cells * 4);
        dev.queue.enqueueReadBuffer(out, CL_TRUE, 0, halves.size() * sizeof(cl_half), halves.data());
        // Decoded through a half-storage format: its decode is the library's half-to-float.
        const StorageFormat half_format = StorageFormat::of(Storage::Half);
        for (std::size_t c = 0; c < cells; ++c) {
          const glm::vec3 v = half_format.decode_light(&halves[4 * c]);
          texels_read[4 * c] = v.x;
          texels_read[4 * c + 1] = v.y;
          texels_read[4 * c + 2] = v.z;
          EXPECT_EQ(halves[4 * c + 3], cl_half(0x3c00)) << "alpha of cell " << c << " is not 1";
        }
      } else {
        dev.queue.enqueueReadBuffer(out, CL_TRUE, 0, texels_read.size() * sizeof(float), texels_read.data());
      }
      std::size_t wrong = 0;
      for (std::size_t c = 0; c < cells; ++c) {
        for (std::size_t ch = 0; ch < 3; ++ch) {
          const float v = light[3 * c + ch];
          const float expected = half ? round_to_half(std::min(v, 65504.0f)) : v;
          if (texels_read[4 * c + ch] != expected) ++wrong;
        }
        if (!half && texels_read[4 * c + 3] != 1.0f) ++wrong;
      }
      EXPECT_EQ(wrong, 0u) << "texel values differ from the light";
    }
  }
}

/// Reads the renderer's light texture back as RGBA floats.
std::vector<float> texture_contents(const viewer::Renderer& renderer) {
  std::vector<float> texture(renderer.grid().cell_count() * 4, -1.0f);
  glBindTexture(GL_TEXTURE_3D, renderer.light_texture());
  glPixelStorei(GL_PACK_ALIGNMENT, 1);
  glGetTexImage(GL_TEXTURE_3D, 0, GL_RGBA, GL_FLOAT, texture.data());
  viewer::check_gl("reading the light texture back");
  return texture;
}

/// On every device that shares the headless EGL context: the interop upload leaves the texture the host copy
/// leaves, within half-float rounding (the two paths may round a float to half in different places), for both
/// storages and both texel formats. Skipped, saying why, where no device reports cl_khr_gl_sharing or none
/// shares the context.
TEST(InteropUpload, EqualsTheHostCopyOnEverySharingDevice) {
  const std::vector<DeviceInfo> devices = listed_devices();
  if (devices.empty()) GTEST_SKIP() << "no OpenCL device: " << test::no_device_reason();
  std::vector<DeviceInfo> with_extension;
  for (const DeviceInfo& d : devices) {
    if (d.gl_sharing) with_extension.push_back(d);
  }
  if (with_extension.empty()) {
    GTEST_SKIP() << "no OpenCL device reports cl_khr_gl_sharing: " << describe(devices)
                 << " (the interop path needs a GPU driver that shares OpenGL; docs/interop.md)";
  }
  if (!no_gl_reason().empty()) GTEST_SKIP() << "no headless OpenGL: " << no_gl_reason();
  viewer::HeadlessContext context;
  std::vector<std::string> notes;
  const std::vector<DeviceInfo> sharing = devices_for_gl_context(viewer::current_gl_context(), &notes);
  if (sharing.empty()) {
    std::string why;
    for (const std::string& n : notes) why += (why.empty() ? "" : "; ") + n;
    GTEST_SKIP() << "devices report cl_khr_gl_sharing (" << describe(with_extension) << ") but none shares the "
                 << context.platform() << " context (" << viewer::gl_description() << "): " << why
                 << " (NVIDIA shares GLX contexts only; docs/interop.md)";
  }

  const Scene scene = builtin_scene("cornell");
  const GridSpec grid = fit_grid(scene.bounds(), 20);
  const std::vector<std::uint8_t> solid = voxelize_reference(scene, grid);
  viewer::Renderer renderer;
  renderer.set_scene(scene, grid, solid);
  for (const DeviceInfo& info : sharing) {
    SCOPED_TRACE(info.name + " (" + info.platform_name + ")");
    const Device device =
        open_device_shared_with_gl({info.platform_index, info.device_index}, viewer::current_gl_context());
    ASSERT_TRUE(shares_gl(device));
    const viewer::VolumeUpload chosen(info, DeviceOptions{}, false);
    EXPECT_EQ(chosen.choice().path, viewer::UploadPath::Interop) << chosen.choice().reason;
    for (const Storage storage : {Storage::Half, Storage::Float}) {
      SimulationParams params;
      params.storage = storage;
      Simulation simulation(device, grid, solid, params);
      simulation.set_lights(scene.lights);
      simulation.reset();
      simulation.step(37);
      viewer::HostCopyUpload().upload(simulation, renderer);
      const std::vector<float> host_copy = texture_contents(renderer);
      for (const LightTexels texels : {LightTexels::Rgba16F, LightTexels::Rgba32F}) {
        SCOPED_TRACE(std::string(to_string(storage)) + (texels == LightTexels::Rgba16F ? ", RGBA16F" : ", RGBA32F"));
        // Clear the texture first, so that a copy that writes nothing cannot pass.
        renderer.upload_light(std::vector<float>(grid.cell_count() * 3, 0.0f));
        viewer::SharedBufferUpload interop(device, texels);
        const viewer::UploadTimings timings = interop.upload(simulation, renderer);
        EXPECT_GE(timings.read_ms, 0.0);
        const std::vector<float> shared = texture_contents(renderer);
        std::size_t off = 0, nonzero = 0;
        float worst = 0.0f;
        for (std::size_t i = 0; i < host_copy.size(); ++i) {
          // One half ulp at the larger value (2^-10 relative), and the smallest half subnormal near zero.
          const float tolerance = std::max(std::max(std::fabs(host_copy[i]), std::fabs(shared[i])) / 1024.0f, 6e-8f);
          const float d = std::fabs(host_copy[i] - shared[i]);
          if (d > tolerance) ++off;
          worst = std::max(worst, d);
          if (host_copy[i] != 0.0f && i % 4 != 3) ++nonzero;
        }
        EXPECT_EQ(off, 0u) << "texels differ between interop and host copy, by up to " << worst;
        EXPECT_GT(nonzero, grid.cell_count() / 4) << "the light should reach most cells";
      }
    }
  }
}

}  // namespace
}  // namespace irvol
