/* Shading of one slice fragment: the volume's colour and opacity at (u, v, w), corrected for the plane spacing,
 * optionally lit per pixel (thesis Fig. 10.11 a and c); premultiplied output for back-to-front blending.
 * Scene occlusion: fragments behind the scene depth (texture `scene_depth`, window-space depth) are dropped. */

#define volume_depth int(stack.w)
#define opacity_scale shade.x
#define step_ratio shade.y
#define ambient shade.z
#define shading int(shade.w)
#define light_direction light.xyz
#define use_scene_depth int(light.w)

vec4 sample_volume(vec3 c)
{
  /* u, v repeat (texture extend mode); w is kept half a voxel inside so that z taps never wrap. */
  float half_voxel = 0.5 / float(volume_depth);
  return texture(volume, vec3(c.xy, clamp(c.z, half_voxel, 1.0 - half_voxel)));
}

void main()
{
  if (use_scene_depth != 0) {
    float depth = texelFetch(scene_depth, ivec2(gl_FragCoord.xy), 0).r;
    if (gl_FragCoord.z > depth) {
      discard;
    }
  }
  if (uvw.z < 0.0 || uvw.z > 1.0) {
    discard;
  }
  vec4 s = sample_volume(uvw);
  float alpha = 1.0 - pow(max(1.0 - clamp(s.a * opacity_scale, 0.0, 1.0), 0.0), step_ratio);
  vec3 rgb = s.rgb;
  if (shading == 1) {
    /* Normal from the opacity gradient in volume space, taken to world space through the prism's frame. */
    vec3 h = vec3(1.0 / vec3(textureSize(volume, 0)));
    vec3 g = vec3(sample_volume(uvw + vec3(h.x, 0, 0)).a - sample_volume(uvw - vec3(h.x, 0, 0)).a,
                  sample_volume(uvw + vec3(0, h.y, 0)).a - sample_volume(uvw - vec3(0, h.y, 0)).a,
                  sample_volume(uvw + vec3(0, 0, h.z)).a - sample_volume(uvw - vec3(0, 0, h.z)).a);
    vec3 n = -(g.x * frame_t + g.y * frame_b + g.z * frame_n);
    n = (dot(n, n) > 1e-12) ? normalize(n) : normalize(frame_n);
    rgb *= ambient + (1.0 - ambient) * max(dot(n, light_direction), 0.0);
  }
  color = vec4(rgb * alpha, alpha);
}
