// Linear HDR radiance of a diffuse surface: its emission plus base colour over pi times its irradiance (indirect light
// from the volume + shadowed direct light of the lights + an ambient term): a Lambertian surface's radiance, in the
// same units as its emission.
#version 330 core
in vec3 v_world;
in vec3 v_normal;
in vec3 v_base_color;
in vec3 v_emission;
in float v_double_sided;

uniform sampler3D u_light;  // the volume's light, texel (i, j, k) = cell (i, j, k)
uniform sampler3D u_solid;  // 1 where the cell is solid
uniform ivec3 u_dims;
uniform mat4 u_world_to_grid;
uniform vec3 u_eye;
uniform bool u_use_volume;
uniform bool u_use_direct;
uniform bool u_normal_aware;
uniform float u_normal_offset;  // cells
uniform float u_reach;          // cells; > 0: the surfaces model's reach lookup (reach_points), normal-aware
uniform float u_ambient;
// The gather field (irvol/gather.hpp), per channel (c0, c1x, c1y, c1z): E(n) = max(0, c0 + c1 . n).
uniform bool u_directional;
uniform sampler3D u_directional_r;
uniform int u_record_facing_power;
uniform float u_record_field_weight;
uniform sampler3D u_directional_g;
uniform sampler3D u_directional_b;

// The lights, as irvol::Light: colour is intensity (point, spot, emitter) or irradiance (directional).
const int kMaxLights = 8;
const int kPoint = 0;
const int kSpot = 1;
const int kDirectional = 2;
const int kEmitter = 3;
uniform int u_light_count;
uniform int u_light_type[kMaxLights];
uniform vec3 u_light_position[kMaxLights];
uniform vec3 u_light_color[kMaxLights];
uniform vec3 u_light_direction[kMaxLights];  // unit: where a spot or directional light shines; an emitter's normal
uniform float u_light_range[kMaxLights];     // 0: unlimited
uniform float u_light_radius[kMaxLights];    // emitter: radius of the area it stands for (0: a point, hard shadows)
uniform vec2 u_light_cone[kMaxLights];       // spot: cos(outer cone), cos(inner cone)
uniform mat4 u_light_shadow_matrix[kMaxLights];  // directional: world to its orthographic map's clip space
uniform int u_light_shadow_layer[kMaxLights];    // directional: its layer of u_shadow_ortho
uniform bool u_shadows;
uniform float u_shadow_far;
uniform float u_shadow_texel;        // 2 / cube face size: a texel's width per unit distance
uniform float u_ortho_texel;         // world size of a texel of the directional lights' maps
uniform sampler2DArray u_shadow_ortho;  // directional lights: depth along the light, one layer each
// GLSL 3.30 indexes sampler arrays by constant expressions only, hence one uniform per light: the cube maps of
// point, spot and emitter lights (distance to the light over u_shadow_far).
uniform samplerCube u_shadow0;
uniform samplerCube u_shadow1;
uniform samplerCube u_shadow2;
uniform samplerCube u_shadow3;
uniform samplerCube u_shadow4;
uniform samplerCube u_shadow5;
uniform samplerCube u_shadow6;
uniform samplerCube u_shadow7;

layout(location = 0) out vec4 o_radiance;

const float INV_PI = 0.31830988618379067;

// The lookup of kernels/lookup.cl (and reference_lookup), term for term: trilinear interpolation of cell
// centres, corner indices clamped to the grid; normal-aware: offset along the normal, solid or unlit corners
// left out with the weights renormalised, the plain value when every corner is left out.
// With u_reach > 0 (the surfaces model, irvol::reach_points): the sample moves min(reach, free / 2) along the
// normal, free being the distance to the first solid cell or the grid's edge, tried from 1.5 cells out in half-cell
// steps; then the normal-aware lookup there with offset 0.
vec3 volume_light(vec3 g, vec3 grid_normal) {
  bool normal_aware = u_normal_aware || u_reach > 0.0;
  if (u_reach > 0.0) {
    float free = 1e30;
    int steps = int(ceil(4.0 * u_reach));
    for (int s = 0; s <= steps; ++s) {
      float d = 1.5 + 0.5 * float(s);
      vec3 q = floor(g + grid_normal * d);
      bool inside = all(greaterThanEqual(q, vec3(0.0))) && all(lessThan(q, vec3(u_dims)));
      if (!inside || texelFetch(u_solid, ivec3(q), 0).r > 0.5) {
        free = d;
        break;
      }
    }
    g = g + grid_normal * min(u_reach, 0.5 * free);
  } else if (u_normal_aware) {
    g = g + grid_normal * u_normal_offset;
  }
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
        if (normal_aware && lit && texelFetch(u_solid, c, 0).r < 0.5) {
          kept += v * w;
          kept_weight += w;
        }
      }
    }
  }
  return (normal_aware && kept_weight > 0.0) ? kept / kept_weight : plain;
}

// max(0, d) to the power kSurfaceRecordFacingPower (irvol/gather.hpp), by repeated products.
float facing_weight(float d) {
  float w = max(d, 0.0);
  float r = 1.0;
  for (int k = 0; k < u_record_facing_power; ++k) r *= w;
  return r;
}

// reference_gather_lookup of host/src/reference/gather_reference.cpp (and kernels/gather.cl's
// directional_lookup), term for term. On surfaces: the surface records of the solid cells among the 8 cell centres
// around p (texels R = (I0.rgb, I1.r), G = (I1.gb, n0.xy), B = (n0.z, n1.xyz)), each side weighted trilinearly and by
// facing_weight(n . its normal). Beside them, with weight u_record_field_weight, the SH field: the sample p + n *
// offset; of the 8 cell centres around it, the open ones whose centre lies in front of the surface's plane,
// interpolated trilinearly with the weights renormalised (where none is, the open ones); then max(0, c0 + c1 . n) per
// channel. p in grid space, n unit.
vec3 directional_light(vec3 p, vec3 n) {
  ivec3 last = u_dims - ivec3(1);
  vec3 us = p - vec3(0.5);
  vec3 us_base = floor(us);
  vec3 ts = us - us_base;
  ivec3 us_lower = ivec3(us_base);
  vec3 record_sum = vec3(0.0);
  float record_weight = 0.0;
  for (int dz = 0; dz < 2; ++dz) {
    for (int dy = 0; dy < 2; ++dy) {
      for (int dx = 0; dx < 2; ++dx) {
        ivec3 c = clamp(us_lower + ivec3(dx, dy, dz), ivec3(0), last);
        if (texelFetch(u_solid, c, 0).r <= 0.5) continue;
        float w = (dx == 1 ? ts.x : 1.0 - ts.x) * (dy == 1 ? ts.y : 1.0 - ts.y) * (dz == 1 ? ts.z : 1.0 - ts.z);
        vec4 a = texelFetch(u_directional_r, c, 0);
        vec4 b = texelFetch(u_directional_g, c, 0);
        vec4 e = texelFetch(u_directional_b, c, 0);
        float w0 = w * facing_weight(b.z * n.x + b.w * n.y + e.x * n.z);
        float w1 = w * facing_weight(e.y * n.x + e.z * n.y + e.w * n.z);
        record_sum += vec3(w0 * a.x + w1 * a.w, w0 * a.y + w1 * b.x, w0 * a.z + w1 * b.y);
        record_weight += w0 + w1;
      }
    }
  }
  vec3 g = p + n * u_normal_offset;
  vec3 u = g - vec3(0.5);
  vec3 base = floor(u);
  vec3 t = u - base;
  ivec3 lower = ivec3(base);
  vec4 front_sum[3] = vec4[3](vec4(0.0), vec4(0.0), vec4(0.0));
  vec4 open_sum[3] = vec4[3](vec4(0.0), vec4(0.0), vec4(0.0));
  float front = 0.0;
  float open = 0.0;
  for (int dz = 0; dz < 2; ++dz) {
    for (int dy = 0; dy < 2; ++dy) {
      for (int dx = 0; dx < 2; ++dx) {
        ivec3 c = clamp(lower + ivec3(dx, dy, dz), ivec3(0), last);
        if (texelFetch(u_solid, c, 0).r > 0.5) continue;
        float w = (dx == 1 ? t.x : 1.0 - t.x) * (dy == 1 ? t.y : 1.0 - t.y) * (dz == 1 ? t.z : 1.0 - t.z);
        vec4 v[3] = vec4[3](texelFetch(u_directional_r, c, 0) * w, texelFetch(u_directional_g, c, 0) * w,
                            texelFetch(u_directional_b, c, 0) * w);
        bool ahead = dot(vec3(c) + vec3(0.5) - p, n) > 0.0;
        for (int ch = 0; ch < 3; ++ch) {
          open_sum[ch] += v[ch];
          if (ahead) front_sum[ch] += v[ch];
        }
        open += w;
        if (ahead) front += w;
      }
    }
  }
  vec3 e = vec3(0.0);
  for (int ch = 0; ch < 3; ++ch) {
    vec4 v = front > 0.0 ? front_sum[ch] / front : (open > 0.0 ? open_sum[ch] / open : vec4(0.0));
    e[ch] = max(v.x + dot(v.yzw, n), 0.0);
  }
  return (record_sum + u_record_field_weight * e) / (record_weight + u_record_field_weight);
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

// incident_light() of host/src/scene/scene.cpp, the definition of what light i delivers at p: the irradiance on a
// surface facing the light, and the unit direction and distance to it (directional: infinitely far).
vec3 incident_light(int i, vec3 p, out vec3 to_light, out float distance) {
  if (u_light_type[i] == kDirectional) {
    to_light = -u_light_direction[i];
    distance = 1e30;
    return u_light_color[i];
  }
  vec3 d = u_light_position[i] - p;
  float distance2 = dot(d, d);
  to_light = vec3(0.0);
  distance = 0.0;
  if (!(distance2 > 0.0)) return vec3(0.0);
  distance = sqrt(distance2);
  to_light = d / distance;
  float factor = 1.0 / distance2;
  float axis_cos = -dot(u_light_direction[i], to_light);
  if (u_light_type[i] == kSpot) {
    float cos_outer = u_light_cone[i].x;
    float cos_inner = u_light_cone[i].y;
    float t = clamp((axis_cos - cos_outer) / max(1e-3, cos_inner - cos_outer), 0.0, 1.0);
    factor *= t * t;
  } else if (u_light_type[i] == kEmitter) {
    factor *= max(0.0, axis_cos);
  }
  if (u_light_range[i] > 0.0) {
    float q = distance / u_light_range[i];
    factor *= clamp(1.0 - q * q * q * q, 0.0, 1.0);
  }
  return u_light_color[i] * factor;
}

// Whether the point at offset `from_light` from light i is lit by its cube map (a small bias against acne).
float lit_from(int i, vec3 from_light) {
  return length(from_light) - 0.002 * u_shadow_far > stored_distance(i, from_light) * u_shadow_far ? 0.0 : 1.0;
}

// Sample k of kShadowSamples on the unit disk (a Vogel spiral: evenly spread, the same for every pixel).
const int kShadowSamples = 16;
vec2 disk_sample(int k) {
  float r = sqrt((float(k) + 0.5) / float(kShadowSamples));
  float a = 2.39996323 * float(k);
  return r * vec2(cos(a), sin(a));
}

// The share of light i, an emitting disk of radius u_light_radius[i] about its position, that reaches the receiver
// at offset `from_light` (normal n): percentage-closer soft shadows on its cube map. The blockers between the light
// and the receiver's disk of the light's radius (on its tangent plane) give their mean distance d_b; the penumbra a
// disk of radius R casts from there spans R (d - d_b) / d_b on either side of the hard shadow's edge at the
// receiver's distance d, and the share of the tangent disk of that radius lit by the light's centre stands for the
// share of the light seen. Hard shadows where no blocker is near. Samples behind the emitter's plane are left out of
// both: the emitter lights nothing there, and what lies there (the ceiling around a lamp) would read as a blocker
// next to the light, spreading a wide penumbra over the top of every wall.
float soft_visibility(int i, vec3 from_light, vec3 n) {
  float radius = u_light_radius[i];
  vec3 emitter_normal = u_light_direction[i];
  vec3 t1 = normalize(cross(n, abs(n.x) < 0.9 ? vec3(1.0, 0.0, 0.0) : vec3(0.0, 1.0, 0.0)));
  vec3 t2 = cross(n, t1);
  float bias = 0.002 * u_shadow_far;
  float blocker_sum = 0.0;
  float blockers = 0.0;
  float searched = 0.0;
  for (int k = 0; k < kShadowSamples; ++k) {
    vec2 o = disk_sample(k) * radius;
    vec3 q = from_light + o.x * t1 + o.y * t2;
    if (dot(q, emitter_normal) <= 0.0) continue;
    searched += 1.0;
    float stored = stored_distance(i, q) * u_shadow_far;
    if (length(q) - bias > stored) {
      blocker_sum += stored;
      blockers += 1.0;
    }
  }
  if (blockers == 0.0) return 1.0;
  float d = length(from_light);
  float d_b = max(blocker_sum / blockers, 1e-6 * u_shadow_far);
  float spread = min(radius * max(d - d_b, 0.0) / d_b, 4.0 * radius);
  if (blockers == searched && spread <= radius) return 0.0;  // wholly behind a near blocker
  float lit = 0.0;
  float counted = 0.0;
  for (int k = 0; k < kShadowSamples; ++k) {
    vec2 o = disk_sample(k) * spread;
    vec3 q = from_light + o.x * t1 + o.y * t2;
    if (dot(q, emitter_normal) <= 0.0) continue;
    lit += lit_from(i, q);
    counted += 1.0;
  }
  return counted > 0.0 ? lit / counted : lit_from(i, from_light);
}

// 1 where light i reaches p (normal n) by its shadow map, 0 where something is in between, between for an emitter's
// penumbra. Normal-offset shadows: the receiver moves along its normal by about two shadow-map texels (a cube texel
// spans 2 d / size at distance d), which removes acne at grazing angles, plus a small bias.
float visibility(int i, vec3 p, vec3 n, float distance) {
  if (u_light_type[i] == kDirectional) {
    vec4 clip = u_light_shadow_matrix[i] * vec4(p + n * (2.0 * u_ortho_texel), 1.0);
    vec3 map = clip.xyz / clip.w * 0.5 + 0.5;
    // Outside the map is outside the scene's bounds: nothing there casts a shadow.
    if (any(lessThan(map.xy, vec2(0.0))) || any(greaterThan(map.xy, vec2(1.0)))) return 1.0;
    float occluder = texture(u_shadow_ortho, vec3(map.xy, float(u_light_shadow_layer[i]))).r;
    return map.z - 0.002 > occluder ? 0.0 : 1.0;
  }
  vec3 from_light = p + n * (2.0 * u_shadow_texel * distance) - u_light_position[i];
  if (u_light_type[i] == kEmitter && u_light_radius[i] > 0.0) return soft_visibility(i, from_light, n);
  return lit_from(i, from_light);
}

void main() {
  vec3 n = normalize(v_normal);
  // The front is the side of the counter-clockwise winding. Both sides of a double-sided surface reflect and
  // emit; a one-sided one emits from its front only. Either is shaded on the side the camera sees (a one-sided
  // wall seen from behind as before: scene files do not always wind walls towards the viewer).
  bool front = dot(n, u_eye - v_world) >= 0.0;
  if (!front) n = -n;
  vec3 emission = (front || v_double_sided > 0.5) ? v_emission : vec3(0.0);

  vec3 irradiance = vec3(u_ambient);
  if (u_use_volume) {
    vec3 g = (u_world_to_grid * vec4(v_world, 1.0)).xyz;
    vec3 grid_normal = mat3(u_world_to_grid) * n;
    float length_g = length(grid_normal);
    grid_normal = length_g > 0.0 ? grid_normal / length_g : vec3(0.0);
    irradiance += u_directional ? directional_light(g, grid_normal) : volume_light(g, grid_normal);
  }
  if (u_use_direct) {
    // The visible side's irradiance: incident_light's irradiance times max(0, cos) on that side (an opaque
    // double-sided surface shows only the light that reaches the side seen).
    for (int i = 0; i < u_light_count; ++i) {
      vec3 to_light;
      float distance;
      vec3 e = incident_light(i, v_world, to_light, distance);
      float cosine = max(dot(n, to_light), 0.0);
      if (cosine <= 0.0 || !(max(e.r, max(e.g, e.b)) > 0.0)) continue;
      float visible = u_shadows ? visibility(i, v_world, n, distance) : 1.0;
      irradiance += e * (cosine * visible);
    }
  }
  o_radiance = vec4(emission + v_base_color * irradiance * INV_PI, 1.0);
}
