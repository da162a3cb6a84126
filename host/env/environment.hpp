// The environment variables of irvol's executables (irvol, irvol-bench): read here, once, and turned into
// the library's options. The library itself never reads the environment.
//   IRVOL_DEVICE=P[.D]                 the OpenCL device, as `irvol devices` numbers them
//   IRVOL_CORE_SLABS=0|1|force         per-core slabs off, where they pay (default), on every update
//   IRVOL_HUGE_PAGES=0                 no transparent huge pages for CPU device buffers
//   IRVOL_WORK_GROUP=X,Y               the update kernels' work-group
//   IRVOL_UPDATE_SHAPE=auto|runs|cells  the diffusion kernel's cells per work-item
//   IRVOL_LIGHT_READS=auto|buffer|image  how one-cell work-items read the light (buffer loads or images)
//   IRVOL_KERNEL_DIR=DIR               kernel sources from DIR instead of the embedded copies
//   IRVOL_SHADER_DIR=DIR               the renderer's GLSL sources from DIR instead of the embedded copies
//   IRVOL_INJECT_FAULT=alloc:N[:CODE]  the N+1-th buffer allocation (or enqueue:N[:CODE], kernel launch)
//                                      fails with OpenCL error CODE, for testing failure reports
#pragma once
#include "irvol/device.hpp"

namespace irvol::env {

/// IRVOL_DEVICE=P.D (or P); defaults when unset. Throws UsageError naming the variable on junk.
DeviceSelection device_selection();

/// The device variables above; defaults for those unset. Throws UsageError naming the variable on junk.
DeviceOptions device_options();

/// IRVOL_SHADER_DIR, or empty.
std::string shader_dir();

}  // namespace irvol::env
