// The radiosity files: a progressive radiosity solution as patches.csv and radiosity.json (what
// `irvol radiosity --out DIR` writes, and `irvol compare` beside its report; docs/formats.md).
#pragma once
#include <string>

#include "irvol/radiosity.hpp"
#include "irvol/scene.hpp"

namespace irvol {

/// The text of patches.csv: a header row, then one row per exposed patch (exposed_area > 0; a patch wholly
/// inside closed geometry is not a surface and is left out) in patch order: id (the index into
/// solution.patches), exposed centre cx,cy,cz, normal nx,ny,nz, exposed area, albedo, irradiance and its direct
/// part, emitted exitance (RGB each), numbers to 9 significant digits. A double-sided triangle's two sides are
/// two rows (opposite normals, same centre).
std::string patches_csv(const RadiositySolution& solution);

/// The text of radiosity.json (format "irvol-radiosity-1": JSON indented by two spaces, ending in a newline)
/// for `solution`, solved from `scene` with `options`: the scene's name and triangle count, the exposed and
/// buried patch counts, patch size, samples per patch, tolerance, maximum and actual shots, convergence,
/// emitted and unshot power, seconds, rays, the emitter shots and emissive patches, the scene's punctual lights
/// (name, type, position, intensity, power, and direction, cone angles and range where the type has them), and
/// the units and estimator in words.
std::string radiosity_json(const Scene& scene, const RadiositySolution& solution, const RadiosityOptions& options);

}  // namespace irvol
