// A point, spot or emitter light's cube face: the distance to the light over the far distance, so that every face
// compares the same quantity. A directional light's orthographic map: the window depth as rasterized.
#version 330 core
in vec3 v_world;
uniform vec3 u_light_position;
uniform float u_shadow_far;
uniform bool u_orthographic;
void main() {
  gl_FragDepth =
      u_orthographic ? gl_FragCoord.z : clamp(length(v_world - u_light_position) / u_shadow_far, 0.0, 1.0);
}
