// Fixed headlight-free shading so the faces of a cube stay distinguishable.
#version 330 core
in vec3 v_normal;
in vec3 v_color;
out vec4 o_color;
void main() {
  float shade = 0.55 + 0.45 * abs(dot(normalize(v_normal), normalize(vec3(0.35, 0.8, 0.5))));
  o_color = vec4(v_color * shade, 1.0);
}
