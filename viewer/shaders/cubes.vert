// Instanced cubes for the debug views: solid cells and light markers.
#version 330 core
layout(location = 0) in vec3 a_corner;       // unit cube, -1..1
layout(location = 1) in vec3 a_normal;
layout(location = 2) in vec4 a_centre_half;  // per instance: centre and half edge, world units
layout(location = 3) in vec3 a_color;        // per instance, display colour (sRGB)
uniform mat4 u_view_projection;
out vec3 v_normal;
out vec3 v_color;
void main() {
  v_normal = a_normal;
  v_color = a_color;
  gl_Position = u_view_projection * vec4(a_centre_half.xyz + a_corner * a_centre_half.w, 1.0);
}
