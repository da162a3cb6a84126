// Scene meshes: world-space triangles with flat normals and the material's base colour, emission and
// double-sidedness per vertex.
#version 330 core
layout(location = 0) in vec3 a_position;
layout(location = 1) in vec3 a_normal;
layout(location = 2) in vec3 a_base_color;
layout(location = 3) in vec3 a_emission;
layout(location = 4) in float a_double_sided;  // 1 or 0

uniform mat4 u_view_projection;

out vec3 v_world;
out vec3 v_normal;
out vec3 v_base_color;
out vec3 v_emission;
out float v_double_sided;

void main() {
  v_world = a_position;
  v_normal = a_normal;
  v_base_color = a_base_color;
  v_emission = a_emission;
  v_double_sided = a_double_sided;
  gl_Position = u_view_projection * vec4(a_position, 1.0);
}
