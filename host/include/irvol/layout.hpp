// How a volume lives in device memory: the padded grid layout and the light storage format. Defined here
// once; the kernels receive these constants as -D options (GridLayout::device_defines(),
// StorageFormat::device_defines()) and keep only `#ifndef ... #error` checks. The plain C++ reference and
// the simulation both build on this header (docs/method.md section 1).
#pragma once
#include <array>
#include <cstddef>
#include <cstdint>
#include <string>
#include <vector>

#include <glm/vec3.hpp>

namespace irvol {

/// How light is stored per cell: float RGB (16 bytes, padded) or half RGB (8 bytes, padded).
enum class Storage { Float, Half };

/// "float", "half".
std::string to_string(Storage storage);

/// The float value half storage keeps of x: clamped to +-65504, rounded to nearest even half.
float round_to_half(float x);
/// The float value of half-precision bits (every half is exactly a float).
float half_bits_to_float(std::uint16_t bits);

/// Everything that differs between the storage formats. Light is never negative, so the stored sign marks
/// solid cells: a solid (or halo) cell holds its light negated and a neighbour's share is max(v, 0); the
/// fourth value of a cell is 0.
struct StorageFormat {
  Storage storage = Storage::Float;
  std::size_t light_bytes_per_cell = 16;      ///< four values per cell (RGB and the unused fourth)
  std::size_t visibility_bytes_per_cell = 4;  ///< one V value per cell
  float largest_value = 3.4028235e38f;        ///< what the format keeps of larger light (65504 for half)

  static StorageFormat of(Storage storage);
  /// "" or "-DSTORAGE_HALF": the storage variant of every kernel.
  std::string device_defines() const;
  /// The float value this format keeps of x (identity for float, round_to_half for half). Inline: the
  /// reference calls it for every value it stores.
  float round(float x) const { return storage == Storage::Half ? round_to_half(x) : x; }

  /// Writes one cell (light_bytes_per_cell bytes at `cell`): rgb * sign (sign 1 open, -1 solid), 0 fourth.
  void encode_light(const float* rgb, float sign, void* cell) const;
  /// Reads the light of one cell, |value| per channel.
  glm::vec3 decode_light(const void* cell) const;
  void encode_visibility(float v, void* value) const;
  float decode_visibility(const void* value) const;
};

/// The 26 neighbour offsets in the order every kernel and the reference sum them (rounding depends on the
/// order): 6 faces, 12 edges, 8 corners. A neighbourhood of 6, 18 or 26 takes a prefix. Inline, so that the
/// reference's neighbour loops see constant offsets.
inline const std::array<glm::ivec3, 26>& neighbour_offsets() {
  static const std::array<glm::ivec3, 26> offsets = {{
      {-1, 0, 0},   {1, 0, 0},   {0, -1, 0},  {0, 1, 0},  {0, 0, -1},  {0, 0, 1},  {0, -1, -1}, {-1, 0, -1}, {1, 0, -1},
      {0, 1, -1},   {-1, -1, 0}, {1, -1, 0},  {-1, 1, 0}, {1, 1, 0},   {0, -1, 1}, {-1, 0, 1},  {1, 0, 1},   {0, 1, 1},
      {-1, -1, -1}, {1, -1, -1}, {-1, 1, -1}, {1, 1, -1}, {-1, -1, 1}, {1, -1, 1}, {-1, 1, 1},  {1, 1, 1},
  }};
  return offsets;
}

/// Bits of the per-cell flag byte the kernels read.
struct CellFlags {
  static constexpr std::uint8_t solid = 0x80;       ///< the cell is solid (or halo)
  static constexpr std::uint8_t halo = 0x40;        ///< the cell is padding around the grid
  static constexpr std::uint8_t count_mask = 0x1f;  ///< count(c): inside, open neighbours
};

/// Per interior cell, x-fastest: the solid bit and count(c) for `neighbours` (6, 18 or 26).
std::vector<std::uint8_t> cell_flags(const glm::ivec3& dims, const std::vector<std::uint8_t>& solid, int neighbours);

/// The padded grid on the device. Interior cell (i, j, k) of a dims grid lives at
///   (i + halo_x) + pitch * (j + 1) + plane * (k + 1),
/// inside a halo of solid cells (at least one on every side) that is never written, so the kernels need no
/// bounds tests. In x the halo is halo_x cells wide and the pitch a multiple of cells_per_run, so that the
/// kernels' runs of cells_per_run cells start on 64-byte boundaries with float storage.
class GridLayout {
 public:
  static constexpr int halo_x = 4;
  static constexpr int halo = 1;           ///< in y and z, and at the right end of a row at least
  static constexpr int cells_per_run = 4;  ///< cells one work-item of the diffusion kernel updates

  GridLayout() = default;
  explicit GridLayout(const glm::ivec3& dims);

  const glm::ivec3& dims() const { return dims_; }
  std::size_t interior_cells() const;
  std::size_t pitch() const { return pitch_; }  ///< stored cells per row
  std::size_t plane() const { return plane_; }  ///< stored cells per plane
  std::size_t padded_cells() const { return plane_ * (static_cast<std::size_t>(dims_.z) + 2 * halo); }
  /// The padded index of interior cell (i, j, k), and of the interior cell with x-fastest index `interior`.
  std::size_t padded_index(int i, int j, int k) const {
    return static_cast<std::size_t>(i + halo_x) + pitch_ * static_cast<std::size_t>(j + halo) +
           plane_ * static_cast<std::size_t>(k + halo);
  }
  std::size_t padded_index(std::size_t interior) const;
  /// Bytes of a buffer of `bytes_per_cell` per stored cell, in double so that the size of an absurd grid is
  /// still a number to refuse, not an overflow.
  static double buffer_bytes(const glm::ivec3& dims, double bytes_per_cell);
  std::size_t buffer_bytes(std::size_t bytes_per_cell) const { return padded_cells() * bytes_per_cell; }

  /// The flags of every stored cell: the interior's (cell_flags) inside a halo flagged solid and halo.
  std::vector<std::uint8_t> padded_flags(const std::vector<std::uint8_t>& solid, int neighbours) const;
  /// Copies one value per interior cell into a padded array (the halo keeps `halo_value`), and back.
  template <class T>
  std::vector<T> pad(const std::vector<T>& interior, const T& halo_value) const {
    std::vector<T> out(padded_cells(), halo_value);
    for (std::size_t c = 0; c < interior.size(); ++c) out[padded_index(c)] = interior[c];
    return out;
  }
  template <class T>
  std::vector<T> unpad(const std::vector<T>& padded) const {
    std::vector<T> out(interior_cells());
    for (std::size_t c = 0; c < out.size(); ++c) out[c] = padded[padded_index(c)];
    return out;
  }

  /// The layout's constants for the kernels: halo widths, run length, flag bits and the neighbour table.
  static std::string device_defines();

 private:
  glm::ivec3 dims_{0};
  std::size_t pitch_ = 0;
  std::size_t plane_ = 0;
};

}  // namespace irvol
