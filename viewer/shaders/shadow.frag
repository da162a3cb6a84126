// Stores the distance to the light over the far distance, so every face compares the same quantity.
#version 330 core
in vec3 v_world;
uniform vec3 u_light_position;
uniform float u_shadow_far;
void main() { gl_FragDepth = clamp(length(v_world - u_light_position) / u_shadow_far, 0.0, 1.0); }
