// Exposure, a filmic (ACES fit by Narkowicz 2015) or Reinhard tone map, then sRGB encoding; the target is a
// plain 8-bit framebuffer, so the encoding is done here rather than by GL_FRAMEBUFFER_SRGB.
#version 330 core
in vec2 v_uv;
uniform sampler2D u_radiance;
uniform float u_exposure;
uniform int u_tone_map;  // 0 filmic, 1 Reinhard, 2 clamp
out vec4 o_color;

vec3 filmic(vec3 x) {
  const float a = 2.51, b = 0.03, c = 2.43, d = 0.59, e = 0.14;
  return clamp((x * (a * x + b)) / (x * (c * x + d) + e), 0.0, 1.0);
}

vec3 srgb_encode(vec3 linear) {
  vec3 low = linear * 12.92;
  vec3 high = 1.055 * pow(linear, vec3(1.0 / 2.4)) - 0.055;
  return mix(high, low, vec3(lessThanEqual(linear, vec3(0.0031308))));
}

void main() {
  vec3 x = max(texture(u_radiance, v_uv).rgb * u_exposure, vec3(0.0));
  vec3 mapped = u_tone_map == 0 ? filmic(x) : (u_tone_map == 1 ? x / (1.0 + x) : clamp(x, 0.0, 1.0));
  o_color = vec4(srgb_encode(mapped), 1.0);
}
