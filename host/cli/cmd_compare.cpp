// irvol compare: the irradiance volume measured against progressive radiosity on the same scene and lights
// (METHOD.md section 8): metrics per kernel variant and lookup, a table, report.json and pictures.
#include <algorithm>
#include <cmath>
#include <iomanip>
#include <iostream>
#include <sstream>

#include <nlohmann/json.hpp>

#include "camera.hpp"
#include "commands.hpp"
#include "irvol/compare.hpp"
#include "irvol/error.hpp"
#include "irvol/io.hpp"
#include "radiosity_options.hpp"
#include "simulation_options.hpp"

namespace irvol::cli {

namespace {

struct CompareOptions {
  SimulationOptions simulation;
  RadiosityCliOptions radiosity;
  std::string variants = "all";
  std::string out;
  int width = 384;
  int height = 384;
  std::string camera;
  float fov = 0.0f;
};

/// One kernel configuration of METHOD.md sections 3 and 5.
struct Variant {
  std::string name;
  std::string description;
  SimulationParams params;
};

const char* const kVariantNames[] = {"blur", "contribution", "preservation", "diagonal", "final", "visibility"};

Variant make_variant(const std::string& name, const SimulationParams& given) {
  Variant v{name, "", given};
  SimulationParams& p = v.params;
  p.visibility = false;
  if (name == "blur") {
    p.kernel = KernelKind::Blur, p.neighbours = 6, p.preservation = 1.0f;
    v.description = "standard blur, 6 neighbours (3.1)";
  } else if (name == "contribution") {
    p.kernel = KernelKind::Contribution, p.neighbours = 6, p.preservation = 1.0f;
    v.description = "contribution, 6 neighbours, f = 1 (3.2)";
  } else if (name == "preservation") {
    p.kernel = KernelKind::Contribution, p.neighbours = 6;
    v.description = "contribution, 6 neighbours, preservation (3.3)";
  } else if (name == "diagonal") {
    p.kernel = KernelKind::Contribution, p.neighbours = 26;
    v.description = "contribution, 26 neighbours, preservation (3.4)";
  } else if (name == "final") {
    p.kernel = KernelKind::Final, p.neighbours = 26;
    v.description = "final contribution, 26 neighbours (3.5)";
  } else if (name == "visibility") {
    p.kernel = KernelKind::Final, p.neighbours = 26, p.visibility = true;
    v.description = "final, 26 neighbours, cell visibility (5)";
  } else if (name == "given") {
    p = given;
    v.description = "the --kernel/--neighbours/--preservation/--visibility options";
  } else {
    throw UsageError("--variants: unknown variant '" + name +
                     "'; expected all, given, or a comma list of blur, contribution, preservation, diagonal, final, "
                     "visibility");
  }
  return v;
}

std::vector<Variant> parse_variants(const std::string& text, const SimulationParams& given) {
  std::vector<Variant> variants;
  if (text == "all") {
    for (const char* name : kVariantNames) variants.push_back(make_variant(name, given));
    return variants;
  }
  std::stringstream list(text);
  std::string name;
  while (std::getline(list, name, ',')) {
    for (const Variant& v : variants) {
      if (v.name == name) throw UsageError("--variants: '" + name + "' is listed twice");
    }
    variants.push_back(make_variant(name, given));
  }
  if (variants.empty()) throw UsageError("--variants: empty list");
  return variants;
}

nlohmann::json metrics_json(const ComparisonMetrics& m) {
  auto number = [](double x) { return std::isfinite(x) ? nlohmann::json(x) : nlohmann::json(nullptr); };
  return {{"scale", number(m.scale)},
          {"relativeRmse", number(m.relative_rmse)},
          {"relativeRmseUnlit", number(m.relative_rmse_unlit)},
          {"leakRatio", number(m.leak_ratio)},
          {"correlation", number(m.correlation)},
          {"patches", m.patches},
          {"unlitPatches", m.unlit_patches}};
}

std::string fixed(double x, int digits) {
  if (!std::isfinite(x)) return "-";
  std::ostringstream s;
  s << std::fixed << std::setprecision(digits) << x;
  return s.str();
}

void validate(const CompareOptions& o) {
  o.simulation.validate();
  o.radiosity.validate();
  parse_variants(o.variants, o.simulation.params());
  if (o.out.empty()) throw UsageError("compare: --out DIR is required");
  if (o.width < 16 || o.width > 8192 || o.height < 16 || o.height > 8192) {
    throw UsageError("--width/--height " + std::to_string(o.width) + "x" + std::to_string(o.height) +
                     ": expected 16 to 8192");
  }
  if (!(o.fov >= 0.0f && o.fov < 179.0f)) throw UsageError("--fov " + std::to_string(o.fov) + ": expected 0 to 179");
}

int run_compare(const CompareOptions& o) {
  validate(o);
  const std::vector<Variant> variants = parse_variants(o.variants, o.simulation.params());
  const std::filesystem::path dir(o.out);
  ensure_writable_directory(dir);

  PreparedSimulation prepared = prepare_simulation(o.simulation);
  const Scene& scene = prepared.scene;
  if (scene.lights.empty()) throw UsageError(scene.name + " has no point lights to compare (--light x,y,z,r,g,b)");
  const viewer::Camera view =
      o.camera.empty() ? viewer::default_camera(scene, o.fov) : viewer::camera_from_text(o.camera, scene, o.fov);

  const RadiositySolution radiosity = solve_radiosity(scene, o.radiosity.options());
  std::cerr << "irvol: " << radiosity_summary(radiosity) << "\n";
  write_patches_csv(dir, radiosity);
  write_file_atomic(dir / "radiosity.json", radiosity_json(scene, radiosity, o.radiosity).dump(2) + "\n");

  // The exposed patches (not wholly inside closed geometry), sampled at their exposed centres.
  std::vector<float> areas;
  std::vector<glm::vec3> centres, normals, reference, indirect;
  std::vector<bool> unlit;
  for (std::size_t p = 0; p < radiosity.patches.size(); ++p) {
    const Patch& patch = radiosity.patches[p];
    if (patch.exposed_area <= 0.0f) continue;
    areas.push_back(patch.exposed_area);
    centres.push_back(patch.exposed_centre);
    normals.push_back(patch.normal);
    reference.push_back(radiosity.irradiance[p]);
    indirect.push_back(glm::max(radiosity.irradiance[p] - radiosity.direct[p], glm::vec3(0.0f)));
    const glm::vec3& d = radiosity.direct[p];
    unlit.push_back(d.x + d.y + d.z <= 0.0f);
  }

  // Pictures: both solutions at the same primary hits.
  const RayCaster caster(scene);
  const PictureCamera camera{view.eye, view.target, view.up, view.fov_y_degrees};
  const PrimaryHits hits = cast_primary_rays(caster, radiosity.patches, camera, o.width, o.height);
  std::vector<glm::vec3> reference_pixels(hits.patch.size(), glm::vec3(0.0f));
  for (std::size_t i = 0; i < hits.patch.size(); ++i) {
    if (hits.patch[i] >= 0) reference_pixels[i] = radiosity.irradiance[static_cast<std::size_t>(hits.patch[i])];
  }
  const Image radiosity_image = tone_mapped_pictures(hits, radiosity.patches, {reference_pixels}).at(0);
  write_file_atomic(dir / "radiosity.png", png_bytes(radiosity_image));

  Simulation& sim = *prepared.simulation;
  nlohmann::json variant_reports = nlohmann::json::array();
  std::ostringstream table;
  table << std::left << std::setw(14) << "variant" << std::setw(14) << "lookup" << std::right << std::setw(9) << "rRMSE"
        << std::setw(13) << "rRMSE unlit" << std::setw(8) << "leak" << std::setw(8) << "corr" << std::setw(11)
        << "ind rRMSE" << std::setw(10) << "ind corr" << std::setw(9) << "updates" << "\n";
  for (const Variant& variant : variants) {
    sim.set_params(variant.params);
    sim.reset();
    const RunReport report = run_updates(prepared, o.simulation);
    const ConvergenceReport& run = report.convergence;

    nlohmann::json lookups;
    ComparisonMetrics picture_metrics;
    for (const bool normal_aware : {false, true}) {
      LookupOptions lookup;
      lookup.normal_aware = normal_aware;
      const std::vector<glm::vec3> volume = sim.lookup(centres, normal_aware ? normals : std::vector<glm::vec3>{}, lookup);
      const ComparisonMetrics m = compare_irradiance(areas, reference, volume, unlit);
      // The volume as the indirect term only, as the renderer uses it beside shadow-mapped direct light.
      const ComparisonMetrics as_indirect = compare_irradiance(areas, indirect, volume, unlit);
      const char* name = normal_aware ? "normal-aware" : "plain";
      nlohmann::json entry = metrics_json(m);
      entry["againstIndirect"] = metrics_json(as_indirect);
      lookups[normal_aware ? "normalAware" : "plain"] = entry;
      table << std::left << std::setw(14) << variant.name << std::setw(14) << name << std::right << std::setw(9)
            << fixed(m.relative_rmse, 3) << std::setw(13) << fixed(m.relative_rmse_unlit, 3) << std::setw(8)
            << fixed(m.leak_ratio, 2) << std::setw(8) << fixed(m.correlation, 3) << std::setw(11)
            << fixed(as_indirect.relative_rmse, 3) << std::setw(10) << fixed(as_indirect.correlation, 3) << std::setw(9)
            << run.updates << "\n";
      if (normal_aware) picture_metrics = m;
    }

    // The volume's picture uses the normal-aware lookup at the hit points, scaled by its fitted scale.
    LookupOptions lookup;
    lookup.normal_aware = true;
    std::vector<glm::vec3> points, pixel_normals;
    for (std::size_t i = 0; i < hits.patch.size(); ++i) {
      if (hits.patch[i] < 0) continue;
      points.push_back(hits.points[i]);
      pixel_normals.push_back(hits.normals[i]);
    }
    const std::vector<glm::vec3> looked_up = sim.lookup(points, pixel_normals, lookup);
    std::vector<glm::vec3> volume_pixels(hits.patch.size(), glm::vec3(0.0f));
    for (std::size_t i = 0, k = 0; i < hits.patch.size(); ++i) {
      if (hits.patch[i] >= 0) volume_pixels[i] = looked_up[k++] * static_cast<float>(picture_metrics.scale);
    }
    const std::vector<Image> pictures = tone_mapped_pictures(hits, radiosity.patches, {reference_pixels, volume_pixels});
    const Image error = error_picture(hits, reference_pixels, volume_pixels);
    write_file_atomic(dir / ("volume-" + variant.name + ".png"), png_bytes(pictures[1]));
    write_file_atomic(dir / ("error-" + variant.name + ".png"), png_bytes(error));
    write_file_atomic(dir / ("compare-" + variant.name + ".png"), png_bytes(side_by_side({pictures[0], pictures[1], error})));

    const SimulationParams& p = variant.params;
    nlohmann::json v = {{"name", variant.name},
                        {"description", variant.description},
                        {"kernel", to_string(p.kernel)},
                        {"neighbours", p.neighbours},
                        {"preservation", p.preservation},
                        {"storage", to_string(p.storage)},
                        {"visibility", p.visibility},
                        {"updates", run.updates},
                        {"seconds", report.seconds},
                        {"lookups", lookups},
                        {"pictures", {"compare-" + variant.name + ".png", "volume-" + variant.name + ".png",
                                      "error-" + variant.name + ".png"}}};
    if (p.visibility) v["visibilityThreshold"] = p.visibility_threshold;
    if (o.simulation.converge > 0.0f) {
      v["converged"] = run.converged;
      v["lastChange"] = run.last_change;
    }
    variant_reports.push_back(v);
  }

  const GridSpec& grid = prepared.grid;
  const nlohmann::json report = {
      {"format", "irvol-compare-1"},
      {"scene", scene.name},
      {"device", sim.device_info().name},
      {"grid", {grid.dims.x, grid.dims.y, grid.dims.z}},
      {"convergeTolerance", o.simulation.converge},
      {"maxUpdates", o.simulation.updates},
      {"radiosity", radiosity_json(scene, radiosity, o.radiosity)},
      {"unlitPatches", std::count(unlit.begin(), unlit.end(), true)},
      {"metrics",
       "scale: area-weighted least-squares fit of the volume to radiosity irradiance; relativeRmse: sqrt(sum A |sV-R|^2 "
       "/ sum A |R|^2); unlit: patches without direct light; leakRatio: sum over unlit of A*sV / A*R (1 is right); "
       "correlation: area-weighted Pearson of the channel mean; againstIndirect: the same with radiosity's indirect "
       "irradiance (total - direct) as the reference, the volume taken as the indirect term beside exact direct light"},
      {"variants", variant_reports}};
  write_file_atomic(dir / "report.json", report.dump(2) + "\n");
  std::cout << table.str() << "irvol: " << scene.name << ": grid " << grid.dims.x << "x" << grid.dims.y << "x"
            << grid.dims.z << " against " << radiosity_summary(radiosity) << ": " << o.out << "/report.json"
            << std::endl;
  return 0;
}

}  // namespace

std::function<int()> add_compare_command(CLI::App& app) {
  auto options = std::make_shared<CompareOptions>();
  // The volume runs to convergence by default here: the comparison is of solutions, not of frames.
  options->simulation.converge = 1e-4f;
  options->simulation.updates = 5000;
  CLI::App* cmd = app.add_subcommand(
      "compare", "measure the irradiance volume against progressive radiosity on the same scene and lights");
  options->simulation.add_to(*cmd);
  options->radiosity.add_to(*cmd);
  cmd->add_option("--variants", options->variants,
                  "all, given, or a comma list of blur, contribution, preservation, diagonal, final, visibility")
      ->capture_default_str();
  cmd->add_option("--out", options->out, "directory for report.json, patches.csv and the pictures (required)");
  cmd->add_option("--width", options->width, "picture width")->capture_default_str();
  cmd->add_option("--height", options->height, "picture height")->capture_default_str();
  cmd->add_option("--camera", options->camera, "ex,ey,ez,tx,ty,tz: the pictures' camera (default: the scene's)");
  cmd->add_option("--fov", options->fov, "vertical field of view in degrees (0: the default)");
  return [options] { return run_compare(*options); };
}

}  // namespace irvol::cli
