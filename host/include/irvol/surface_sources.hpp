// The volume's `surfaces` source model (docs/method.md section 11): the light reflected by the scene's surfaces,
// held in the open cells in front of them, so that the diffusion carries indirect light only.
#pragma once
#include <cstdint>
#include <functional>
#include <memory>
#include <string>
#include <vector>

#include <glm/vec3.hpp>

#include "irvol/device.hpp"
#include "irvol/grid.hpp"
#include "irvol/scene.hpp"
#include "irvol/simulation.hpp"
#include "irvol/surfaces.hpp"

namespace irvol {

/// What the volume's held sources are: the lights themselves, in their cells (the thesis's model), or the light
/// reflected by the surfaces (indirect light only; direct light is computed exactly beside it).
enum class SourceModel { Lights, Surfaces };

/// "lights", "surfaces".
std::string to_string(SourceModel model);

/// The preservation factor f each source model is meant for: 0.999 for lights (the thesis's: light fades with
/// distance from its cell), 1 for surfaces (the volume holds calibrated irradiance: nothing may be lost in the
/// air; docs/method.md section 11).
float default_preservation(SourceModel model);

/// Which open cells the surface cells hold, and with what weights: each open face neighbour in front of a surface
/// cell (on its normal's side, either side where double-sided) holds the area-weighted mean radiosity of the
/// surface cells it is in front of; every other open cell of the grid's outermost layer is held at 0 (the black
/// outside, where light leaving an open scene is lost), with no entries.
struct HeldCells {
  std::vector<std::int32_t> cells;     ///< ascending linear indices of the held open cells
  std::vector<std::uint32_t> first;    ///< per held cell, its first entry in `surface`/`weight`; size cells + 1
  std::vector<std::uint32_t> surface;  ///< index into SurfaceCells
  std::vector<float> weight;  ///< the surface cell's area over the held cell's total; they sum to 1 per held cell
                              ///< (to 0 for the outermost layer's cells held at 0)
};
HeldCells held_cells_of(const GridSpec& grid, const std::vector<std::uint8_t>& solid, const SurfaceCells& surfaces);

/// The held values for given per-surface-cell radiosity, as an injection (lights -1).
Injection held_injection(const HeldCells& held, const std::vector<glm::vec3>& radiosity);

/// For each world point with its unit normal (a patch of the radiosity reference), the surface cell that holds it:
/// among the point's cell and its 26 neighbours, the surface cells whose normal is within 45 degrees of the
/// point's, the nearest (centre to point, ties: the lowest index); failing that the one whose normal is closest to
/// it, if within 90 degrees; else -1. Returns indices into `surfaces`.
std::vector<std::int64_t> surface_cell_of_points(const GridSpec& grid, const SurfaceCells& surfaces,
                                                 const std::vector<glm::vec3>& points,
                                                 const std::vector<glm::vec3>& normals);

/// The reach of the surfaces model's lookup by default: a fifth of the grid's longest axis, in cells.
float default_reach_cells(const GridSpec& grid);

/// Where the surfaces model looks up the indirect light of a surface point with unit normal n (docs/method.md
/// section 11): p + n * min(reach, free / 2), in world space, with `free` the distance, in cells, to the first
/// solid cell (or the grid's edge) along n, tried from 1.5 cells out in steps of half a cell. Far enough in front
/// of the surface that its own radiosity, held in the cells right in front of it, no longer dominates; never
/// through a wall into the next room. The normal-aware lookup with offset 0 then samples there.
std::vector<glm::vec3> reach_points(const GridSpec& grid, const std::vector<std::uint8_t>& solid,
                                    const std::vector<glm::vec3>& points, const std::vector<glm::vec3>& normals,
                                    float reach_cells);

/// Options of the bounces.
struct BounceOptions {
  /// How many reflections the volume carries: 1 is the light reflected once (albedo x direct); each further bounce
  /// feeds the volume's irradiance at the surface cells back into their radiosity, after the volume has settled.
  /// 0: all of them, by continuous feedback: a gather every `gather_interval` updates, until the volume has settled
  /// and a gather changes the reflected power by less than `power_tolerance` of it.
  int bounces = 0;
  double power_tolerance = 1e-3;
  int gather_interval = 16;
  /// The indirect irradiance a surface cell receives is the volume's lookup at its reach point (reach_points);
  /// 0: default_reach_cells().
  float reach_cells = 0.0f;
  /// The power balance (SurfaceSources::rebalance), each time the volume has settled, until it changes the
  /// balance by less than `balance_tolerance`. Needs a tolerance for the settling (with a fixed number of updates
  /// and all bounces the volume is never known to have settled, and the balance stays as it was).
  bool balance = true;
  double balance_tolerance = 1e-3;
};

/// The surface cells of a voxelized scene, their direct light (on the device) and their radiosity.
class SurfaceSources {
 public:
  SurfaceSources(Device device, const Scene& scene, const GridSpec& grid, const std::vector<std::uint8_t>& solid);
  ~SurfaceSources();
  SurfaceSources(SurfaceSources&&) noexcept;
  SurfaceSources& operator=(SurfaceSources&&) noexcept;

  const SurfaceCells& cells() const;
  const HeldCells& held() const;
  /// Takes the surface cells of a changed solid mask (update_surface_cells, whose `region` holds every cell and
  /// surface cell that changed) and the direct light of `lights` on the new geometry: computed again for the
  /// surface cells that are new or changed and for those whose rays towards a light meet the region (a moved
  /// object's shadow can fall anywhere), kept for the others; equal to set_lights() on a fresh SurfaceSources.
  /// Each surface cell that stays keeps its indirect light (set_lights with `keep_indirect`); new ones start
  /// without.
  void update_geometry(const std::vector<std::uint8_t>& solid, SurfaceCellsUpdate update,
                       const std::vector<Light>& lights, const std::vector<CellBox>& region);
  /// Surface cells whose direct light the last update_geometry() computed (the others kept theirs).
  std::size_t last_direct_cells() const;
  /// Computes the direct light of `lights` at the surface cells on the device and restarts the radiosity at the
  /// first bounce: radiosity = albedo x direct, indirect = 0; with `keep_indirect`, radiosity = albedo x (direct +
  /// the indirect of the last gather) instead (a light that moves keeps its bounce light while it moves). The
  /// emitter lights' part is kept between calls while they stay the same (emissive surfaces do not move).
  void set_lights(const std::vector<Light>& lights, bool keep_indirect = false);
  /// Reads the indirect irradiance at every surface cell from `simulation`'s volume, at the cells' reach points
  /// (reach_points with `reach_cells`, 0: the default), and sets radiosity = albedo x (direct + indirect): one
  /// more bounce.
  void gather(const Simulation& simulation, float reach_cells);
  /// Power balance (docs/method.md section 11), with the volume settled on what it holds: reads the volume at
  /// the reach points as gather() does, and scales the balance k so that the power the surface cells receive from
  /// it, sum of area x indirect, equals the power their radiosity sends to surfaces, sum of area x radiosity x
  /// enclosed_share (per channel; where either is 0, k stays). Scales the simulation's volume by the change of k,
  /// which makes it the settled volume of the new held values (the volume is linear in them); with `feed_back`
  /// then sets radiosity = albedo x (direct + indirect), one more bounce, as gather() does. Holds the result in
  /// `simulation`. Returns the change of k per channel (new over old).
  glm::vec3 rebalance(Simulation& simulation, float reach_cells, bool feed_back);
  /// The balance k per channel: the volume holds k x radiosity. 1 until the first rebalance(); kept by
  /// set_lights() (a light that moves keeps its scene's balance).
  glm::vec3 balance() const;
  /// Per surface cell, enclosed_share() of the cells (computed on the first rebalance(), then kept).
  const std::vector<float>& enclosure() const;
  /// Holds k x the current radiosity in the simulation's open cells in front of the surfaces.
  void hold_in(Simulation& simulation) const;

  const std::vector<glm::vec3>& direct() const;
  const std::vector<glm::vec3>& indirect() const;
  const std::vector<glm::vec3>& radiosity() const;
  /// sum over surface cells and channels of albedo x direct x area: the power reflected on the first bounce.
  double first_bounce_power() const;
  /// The same of the current radiosity: sum of radiosity x area.
  double reflected_power() const;
  /// Seconds the last set_lights() spent computing the direct light (wall clock, transfers included).
  double direct_seconds() const;
  std::size_t light_count() const;

 private:
  struct State;
  std::unique_ptr<State> state_;
  /// The volume's irradiance at the surface cells' reach points (normal-aware, no further offset).
  std::vector<glm::vec3> look_up_at_reach(const Simulation& simulation, float reach_cells);
};

/// What run_bounces() did.
struct BounceReport {
  int bounces = 0;  ///< the volume settled this many times (fixed bounces); 0 with continuous feedback
  int gathers = 0;  ///< feedbacks from the volume to the surface cells
  int updates = 0;
  ConvergenceReport last;  ///< the last settle (fixed bounces) or the last update (continuous feedback)
  bool converged = false;  ///< fixed: every settle converged; continuous: volume and reflected power both settled
  std::vector<double> reflected_power;  ///< before the first gather (the first bounce's), then after each gather
  int rebalances = 0;                   ///< power balances run (each also a gather with continuous feedback)
  bool balanced = false;                ///< the last balance changed k by less than the tolerance
  glm::vec3 balance{1.0f};              ///< SurfaceSources::balance() at the end
};

/// Runs the bounces from the radiosity `sources` holds now. Fixed bounces: hold the radiosity, settle the volume
/// (run_until_converged(tolerance, max_updates) with a tolerance > 0, else max_updates updates), gather (with
/// options.balance and a tolerance: rebalance with feedback); the last bounce ends with the volume settled on
/// what it holds (rebalanced without feedback). Continuous feedback: at most max_updates updates in all, ending
/// when an update changes no cell by `tolerance` (> 0; without one, after max_updates), the last gather changed
/// the reflected power by less than options.power_tolerance, and (with options.balance) a rebalance then changed
/// the balance by less than options.balance_tolerance; a larger change goes on with the feedback.
BounceReport run_bounces(Simulation& simulation, SurfaceSources& sources, const BounceOptions& options, float tolerance,
                         int max_updates);

}  // namespace irvol
