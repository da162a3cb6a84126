// Scene meshes: world-space triangles with flat normals and the material's base colour per vertex.
#version 330 core
layout(location = 0) in vec3 a_position;
layout(location = 1) in vec3 a_normal;
layout(location = 2) in vec3 a_base_color;

uniform mat4 u_view_projection;

out vec3 v_world;
out vec3 v_normal;
out vec3 v_base_color;

void main() {
  v_world = a_position;
  v_normal = a_normal;
  v_base_color = a_base_color;
  gl_Position = u_view_projection * vec4(a_position, 1.0);
}
