#include "irvol/layout.hpp"

#include <algorithm>
#include <cmath>
#include <cstring>
#include <sstream>

#include "irvol/error.hpp"

namespace irvol {

namespace {

/// The largest finite half: what half storage keeps of larger values (StorageFormat::largest_value).
constexpr float kHalfMax = 65504.0f;

}  // namespace

std::string to_string(Storage storage) { return storage == Storage::Half ? "half" : "float"; }

float round_to_half(float x) {
  if (std::isnan(x)) return x;
  x = std::min(x, kHalfMax);
  x = std::max(x, -kHalfMax);
  // Below the smallest normal half (2^-14) halves are spaced 2^-24 apart; above, they keep 11 significant bits.
  // Scaling by powers of two is exact, and nearbyint rounds to nearest even in the default rounding mode.
  if (std::fabs(x) < std::ldexp(1.0f, -14)) return std::ldexp(std::nearbyint(std::ldexp(x, 24)), -24);
  int exponent = 0;
  std::frexp(x, &exponent);
  return std::ldexp(std::nearbyint(std::ldexp(x, 11 - exponent)), exponent - 11);
}

namespace {

/// The bits of the half nearest to x; exact for values that round_to_half() produced (every half is a float).
std::uint16_t float_to_half_bits(float x) {
  std::uint32_t bits = 0;
  std::memcpy(&bits, &x, sizeof(bits));
  const std::uint32_t sign = (bits >> 16) & 0x8000u;
  const float magnitude = std::fabs(x);
  if (std::isnan(x)) return static_cast<std::uint16_t>(sign | 0x7e00u);
  if (magnitude >= 65520.0f) return static_cast<std::uint16_t>(sign | 0x7c00u);
  if (magnitude < std::ldexp(1.0f, -14)) {
    return static_cast<std::uint16_t>(sign | static_cast<std::uint32_t>(std::nearbyint(std::ldexp(magnitude, 24))));
  }
  int exponent = 0;
  const float mantissa = std::frexp(magnitude, &exponent);  // magnitude = mantissa * 2^exponent, mantissa in [0.5, 1)
  const auto significand = static_cast<std::uint32_t>(std::nearbyint(std::ldexp(mantissa, 11)));  // 1024..2048
  const std::uint32_t biased = static_cast<std::uint32_t>(exponent - 1 + 15);
  return static_cast<std::uint16_t>(sign | ((biased << 10) + (significand - 1024)));
}


}  // namespace

float half_bits_to_float(std::uint16_t h) {
  const std::uint32_t sign = (h & 0x8000u) ? 1u : 0u;
  const std::uint32_t exponent = (h >> 10) & 0x1fu;
  const std::uint32_t fraction = h & 0x3ffu;
  float value = 0.0f;
  if (exponent == 0) {
    value = std::ldexp(static_cast<float>(fraction), -24);
  } else if (exponent == 31) {
    value = fraction ? std::nanf("") : INFINITY;
  } else {
    value = std::ldexp(static_cast<float>(fraction + 1024), static_cast<int>(exponent) - 25);
  }
  return sign ? -value : value;
}

StorageFormat StorageFormat::of(Storage storage) {
  StorageFormat f;
  f.storage = storage;
  if (storage == Storage::Half) {
    f.light_bytes_per_cell = 4 * sizeof(std::uint16_t);
    f.visibility_bytes_per_cell = sizeof(std::uint16_t);
    f.largest_value = kHalfMax;
  }
  return f;
}

std::string StorageFormat::device_defines() const { return storage == Storage::Half ? "-DSTORAGE_HALF" : ""; }

void StorageFormat::encode_light(const float* rgb, float sign, void* cell) const {
  if (storage == Storage::Half) {
    std::uint16_t values[4] = {0, 0, 0, 0};
    for (int c = 0; c < 3; ++c) values[c] = float_to_half_bits(round_to_half(rgb[c]) * sign);
    std::memcpy(cell, values, sizeof(values));
  } else {
    const float values[4] = {rgb[0] * sign, rgb[1] * sign, rgb[2] * sign, 0.0f};
    std::memcpy(cell, values, sizeof(values));
  }
}

glm::vec3 StorageFormat::decode_light(const void* cell) const {
  if (storage == Storage::Half) {
    std::uint16_t values[4];
    std::memcpy(values, cell, sizeof(values));
    return {std::fabs(half_bits_to_float(values[0])), std::fabs(half_bits_to_float(values[1])),
            std::fabs(half_bits_to_float(values[2]))};
  }
  float values[4];
  std::memcpy(values, cell, sizeof(values));
  return {std::fabs(values[0]), std::fabs(values[1]), std::fabs(values[2])};
}

void StorageFormat::encode_visibility(float v, void* value) const {
  if (storage == Storage::Half) {
    const std::uint16_t bits = float_to_half_bits(round_to_half(v));
    std::memcpy(value, &bits, sizeof(bits));
  } else {
    std::memcpy(value, &v, sizeof(v));
  }
}

float StorageFormat::decode_visibility(const void* value) const {
  if (storage == Storage::Half) {
    std::uint16_t bits = 0;
    std::memcpy(&bits, value, sizeof(bits));
    return half_bits_to_float(bits);
  }
  float v = 0.0f;
  std::memcpy(&v, value, sizeof(v));
  return v;
}

std::vector<std::uint8_t> cell_flags(const glm::ivec3& dims, const std::vector<std::uint8_t>& solid, int neighbours) {
  const std::array<glm::ivec3, 26>& offsets = neighbour_offsets();
  const auto index_of = [&](int i, int j, int k) {
    return static_cast<std::size_t>(i) +
           static_cast<std::size_t>(dims.x) *
               (static_cast<std::size_t>(j) + static_cast<std::size_t>(dims.y) * static_cast<std::size_t>(k));
  };
  std::vector<std::uint8_t> flags(solid.size());
  for (int k = 0; k < dims.z; ++k) {
    for (int j = 0; j < dims.y; ++j) {
      for (int i = 0; i < dims.x; ++i) {
        int count = 0;
        for (int n = 0; n < neighbours; ++n) {
          const glm::ivec3 q = glm::ivec3(i, j, k) + offsets[static_cast<std::size_t>(n)];
          const bool inside = q.x >= 0 && q.y >= 0 && q.z >= 0 && q.x < dims.x && q.y < dims.y && q.z < dims.z;
          if (inside && !solid[index_of(q.x, q.y, q.z)]) ++count;
        }
        const std::size_t c = index_of(i, j, k);
        flags[c] = static_cast<std::uint8_t>((solid[c] ? CellFlags::solid : 0) | count);
      }
    }
  }
  return flags;
}

namespace {
std::size_t pitch_for(int nx) {
  const auto run = static_cast<std::size_t>(GridLayout::cells_per_run);
  return (static_cast<std::size_t>(nx) + GridLayout::halo_x + GridLayout::halo + run - 1) / run * run;
}
}  // namespace

GridLayout::GridLayout(const glm::ivec3& dims)
    : dims_(dims), pitch_(pitch_for(dims.x)), plane_(pitch_ * (static_cast<std::size_t>(dims.y) + 2 * halo)) {}

std::size_t GridLayout::interior_cells() const {
  return static_cast<std::size_t>(dims_.x) * static_cast<std::size_t>(dims_.y) * static_cast<std::size_t>(dims_.z);
}

std::size_t GridLayout::padded_index(std::size_t interior) const {
  const auto nx = static_cast<std::size_t>(dims_.x);
  const auto ny = static_cast<std::size_t>(dims_.y);
  return padded_index(static_cast<int>(interior % nx), static_cast<int>((interior / nx) % ny),
                      static_cast<int>(interior / (nx * ny)));
}

double GridLayout::buffer_bytes(const glm::ivec3& dims, double bytes_per_cell) {
  const double run = cells_per_run;
  const double pitch = std::ceil((static_cast<double>(dims.x) + halo_x + halo) / run) * run;
  return pitch * (static_cast<double>(dims.y) + 2 * halo) * (static_cast<double>(dims.z) + 2 * halo) * bytes_per_cell;
}

std::vector<std::uint8_t> GridLayout::padded_flags(const std::vector<std::uint8_t>& solid, int neighbours) const {
  return pad(cell_flags(dims_, solid, neighbours), static_cast<std::uint8_t>(CellFlags::solid | CellFlags::halo));
}

std::string GridLayout::device_defines() {
  std::ostringstream out;
  out << "-DHALO_X=" << halo_x << " -DHALO=" << halo << " -DCELLS_PER_RUN=" << cells_per_run
      << " -DFLAG_SOLID=" << int{CellFlags::solid} << " -DFLAG_HALO=" << int{CellFlags::halo}
      << " -DFLAG_COUNT_MASK=" << int{CellFlags::count_mask} << " -DNEIGHBOUR_TABLE=";
  // One word (the options are split at spaces): (int3)(-1,0,0),(int3)(1,0,0),...
  for (std::size_t n = 0; n < neighbour_offsets().size(); ++n) {
    const glm::ivec3& o = neighbour_offsets()[n];
    out << (n ? "," : "") << "(int3)(" << o.x << "," << o.y << "," << o.z << ")";
  }
  // The same neighbourhood as a list of macro applications, F(n,x,y,z) for each neighbour n in order, so that a
  // kernel can write code per neighbour with its offsets as literals (update_cell in kernels/diffuse.cl).
  out << " -DNEIGHBOUR_EACH(F)=";
  for (std::size_t n = 0; n < neighbour_offsets().size(); ++n) {
    const glm::ivec3& o = neighbour_offsets()[n];
    out << "F(" << n << "," << o.x << "," << o.y << "," << o.z << ")";
  }
  return out.str();
}

}  // namespace irvol
