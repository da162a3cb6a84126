// An axis-aligned slice through the grid, drawn as a quad in world space.
#version 330 core
layout(location = 0) in vec2 a_corner;  // 0..1
uniform mat4 u_view_projection;
uniform mat4 u_grid_to_world;
uniform ivec3 u_dims;
uniform int u_axis;     // 0 x, 1 y, 2 z: the slice's normal
uniform float u_plane;  // grid-space coordinate of the slice plane along u_axis
out vec3 v_grid;
void main() {
  vec3 g;
  vec3 d = vec3(u_dims);
  if (u_axis == 0) g = vec3(u_plane, a_corner.x * d.y, a_corner.y * d.z);
  else if (u_axis == 1) g = vec3(a_corner.x * d.x, u_plane, a_corner.y * d.z);
  else g = vec3(a_corner.x * d.x, a_corner.y * d.y, u_plane);
  v_grid = g;
  gl_Position = u_view_projection * (u_grid_to_world * vec4(g, 1.0));
}
