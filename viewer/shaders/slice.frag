// False colour of one cell per texel: log10 luminance over four decades below the volume's brightest cell
// (black, blue, cyan, green, yellow, red, white), the solid flag (white solid, dark grey empty), or V of the
// visibility extension on the same ramp from 0 to 1.
#version 330 core
in vec3 v_grid;
uniform sampler3D u_light;
uniform sampler3D u_solid;
uniform ivec3 u_dims;
uniform sampler3D u_visibility;
uniform int u_content;  // 0 light, 1 solid, 2 visibility
uniform float u_max_luminance;
out vec4 o_color;

vec3 ramp(float t) {
  const vec3 stops[7] = vec3[7](vec3(0.0), vec3(0.0, 0.0, 1.0), vec3(0.0, 1.0, 1.0), vec3(0.0, 1.0, 0.0),
                                vec3(1.0, 1.0, 0.0), vec3(1.0, 0.0, 0.0), vec3(1.0));
  float x = clamp(t, 0.0, 1.0) * 6.0;
  int i = min(int(x), 5);
  return mix(stops[i], stops[i + 1], x - float(i));
}

void main() {
  ivec3 cell = clamp(ivec3(floor(v_grid)), ivec3(0), u_dims - ivec3(1));
  if (u_content == 1) {
    o_color = vec4(texelFetch(u_solid, cell, 0).r > 0.5 ? vec3(1.0) : vec3(0.15), 1.0);
    return;
  }
  if (u_content == 2) {
    o_color = vec4(ramp(texelFetch(u_visibility, cell, 0).r), 1.0);
    return;
  }
  vec3 v = texelFetch(u_light, cell, 0).rgb;
  float luminance = dot(v, vec3(0.2126, 0.7152, 0.0722));
  float top = log(max(u_max_luminance, 1e-30)) / log(10.0);
  float t = luminance > 0.0 ? (log(luminance) / log(10.0) - (top - 4.0)) / 4.0 : 0.0;
  o_color = vec4(ramp(t), 1.0);
}
