// Linear HDR radiance of a diffuse surface: base colour times (indirect light from the volume + shadowed
// direct light of the point lights + an ambient term).
#version 330 core
in vec3 v_world;
in vec3 v_normal;
in vec3 v_base_color;

uniform sampler3D u_light;  // the volume's light, texel (i, j, k) = cell (i, j, k)
uniform sampler3D u_solid;  // 1 where the cell is solid
uniform ivec3 u_dims;
uniform mat4 u_world_to_grid;
uniform vec3 u_eye;
uniform bool u_use_volume;
uniform bool u_use_direct;
uniform bool u_normal_aware;
uniform float u_normal_offset;  // cells
uniform float u_ambient;
uniform float u_falloff_distance;  // world units within which direct light is the light's full colour

const int kMaxLights = 8;
uniform int u_light_count;
uniform vec3 u_light_position[kMaxLights];
uniform vec3 u_light_color[kMaxLights];
uniform bool u_shadows;
uniform float u_shadow_far;
uniform float u_shadow_texel;  // 2 / cube face size: a texel's width per unit distance
// GLSL 3.30 indexes sampler arrays by constant expressions only, hence one uniform per light.
uniform samplerCube u_shadow0;
uniform samplerCube u_shadow1;
uniform samplerCube u_shadow2;
uniform samplerCube u_shadow3;
uniform samplerCube u_shadow4;
uniform samplerCube u_shadow5;
uniform samplerCube u_shadow6;
uniform samplerCube u_shadow7;

layout(location = 0) out vec4 o_radiance;

// The lookup of kernels/lookup.cl (and reference_lookup), term for term: trilinear interpolation of cell
// centres, corner indices clamped to the grid; normal-aware: offset along the normal, solid or unlit corners
// left out with the weights renormalised, the plain value when every corner is left out.
vec3 volume_light(vec3 g, vec3 grid_normal) {
  if (u_normal_aware) g = g + grid_normal * u_normal_offset;
  vec3 u = g - vec3(0.5);
  vec3 base = floor(u);
  vec3 t = u - base;
  ivec3 lower = ivec3(base);
  ivec3 last = u_dims - ivec3(1);
  vec3 plain = vec3(0.0);
  vec3 kept = vec3(0.0);
  float kept_weight = 0.0;
  for (int dz = 0; dz < 2; ++dz) {
    for (int dy = 0; dy < 2; ++dy) {
      for (int dx = 0; dx < 2; ++dx) {
        ivec3 c = clamp(lower + ivec3(dx, dy, dz), ivec3(0), last);
        float wx = dx == 1 ? t.x : 1.0 - t.x;
        float wy = dy == 1 ? t.y : 1.0 - t.y;
        float wz = dz == 1 ? t.z : 1.0 - t.z;
        float w = wx * wy * wz;
        vec3 v = texelFetch(u_light, c, 0).rgb;
        plain += v * w;
        bool lit = v.r > 0.0 || v.g > 0.0 || v.b > 0.0;
        if (u_normal_aware && lit && texelFetch(u_solid, c, 0).r < 0.5) {
          kept += v * w;
          kept_weight += w;
        }
      }
    }
  }
  return (u_normal_aware && kept_weight > 0.0) ? kept / kept_weight : plain;
}

float stored_distance(int i, vec3 direction) {
  if (i == 0) return texture(u_shadow0, direction).r;
  if (i == 1) return texture(u_shadow1, direction).r;
  if (i == 2) return texture(u_shadow2, direction).r;
  if (i == 3) return texture(u_shadow3, direction).r;
  if (i == 4) return texture(u_shadow4, direction).r;
  if (i == 5) return texture(u_shadow5, direction).r;
  if (i == 6) return texture(u_shadow6, direction).r;
  return texture(u_shadow7, direction).r;
}

void main() {
  vec3 n = normalize(v_normal);
  // Walls are single-sided quads: shade the side the camera sees.
  if (dot(n, u_eye - v_world) < 0.0) n = -n;

  vec3 irradiance = vec3(u_ambient);
  if (u_use_volume) {
    vec3 g = (u_world_to_grid * vec4(v_world, 1.0)).xyz;
    vec3 grid_normal = mat3(u_world_to_grid) * n;
    float length_g = length(grid_normal);
    grid_normal = length_g > 0.0 ? grid_normal / length_g : vec3(0.0);
    irradiance += volume_light(g, grid_normal);
  }
  if (u_use_direct) {
    for (int i = 0; i < u_light_count; ++i) {
      vec3 to_light = u_light_position[i] - v_world;
      float d = length(to_light);
      if (d <= 0.0) continue;
      vec3 l = to_light / d;
      float cosine = max(dot(n, l), 0.0);
      if (cosine <= 0.0) continue;
      float visible = 1.0;
      if (u_shadows) {
        // Normal-offset shadows: move the receiver along its normal by about two shadow-map texels at its
        // distance (a texel spans 2 d / size there), which removes acne at grazing angles, plus a small bias.
        vec3 receiver = v_world + n * (2.0 * u_shadow_texel * d);
        vec3 from_light = receiver - u_light_position[i];
        float occluder = stored_distance(i, from_light) * u_shadow_far;
        visible = length(from_light) - 0.002 * u_shadow_far > occluder ? 0.0 : 1.0;
      }
      float falloff = min(1.0, (u_falloff_distance * u_falloff_distance) / (d * d));
      irradiance += u_light_color[i] * (cosine * falloff * visible);
    }
  }
  o_radiance = vec4(v_base_color * irradiance, 1.0);
}
