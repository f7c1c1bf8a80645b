/* Shading of one slice fragment: the volume's colour and opacity at (u, v, w), corrected for the plane spacing,
 * optionally lit per pixel (thesis Fig. 10.11 a and c); premultiplied output for back-to-front blending.
 * Mip levels (precompute/slicing/mips.py): volume_0 ... volume_7 are the volume's levels (unused slots hold the
 * coarsest one); the level lambda comes from the pixel's footprint in level-0 voxels, the derivatives of (u, v)
 * across the screen; levels floor(lambda) and the next are read (trilinear inside each) and their premultiplied
 * colour and opacity mixed. A level's opacity is of one of its own steps (shell height / Z_k).
 * Scene occlusion: fragments behind the scene depth (texture `scene_depth`, window-space depth) are dropped. */

#define level_count int(stack.w)
#define opacity_scale shade.x
#define step_ratio shade.y
#define ambient shade.z
#define shading int(shade.w)
#define light_direction light.xyz
#define use_scene_depth int(light.w)
#define MAX_LEVELS 8

ivec3 level_size(int k)
{
  if (k <= 0) return textureSize(volume_0, 0);
  if (k == 1) return textureSize(volume_1, 0);
  if (k == 2) return textureSize(volume_2, 0);
  if (k == 3) return textureSize(volume_3, 0);
  if (k == 4) return textureSize(volume_4, 0);
  if (k == 5) return textureSize(volume_5, 0);
  if (k == 6) return textureSize(volume_6, 0);
  return textureSize(volume_7, 0);
}

vec4 level_texel(int k, vec3 c)
{
  /* Explicit level 0 of each texture: no implicit derivatives inside the branches. */
  if (k <= 0) return textureLod(volume_0, c, 0.0);
  if (k == 1) return textureLod(volume_1, c, 0.0);
  if (k == 2) return textureLod(volume_2, c, 0.0);
  if (k == 3) return textureLod(volume_3, c, 0.0);
  if (k == 4) return textureLod(volume_4, c, 0.0);
  if (k == 5) return textureLod(volume_5, c, 0.0);
  if (k == 6) return textureLod(volume_6, c, 0.0);
  return textureLod(volume_7, c, 0.0);
}

vec4 sample_level(int k, vec3 c)
{
  /* u, v repeat (texture extend mode); w is kept half a voxel inside so that z taps never wrap. */
  float half_voxel = 0.5 / float(level_size(k).z);
  return level_texel(k, vec3(c.xy, clamp(c.z, half_voxel, 1.0 - half_voxel)));
}

/* Premultiplied colour and opacity of this plane's path through level k. */
vec4 plane_sample(int k, vec3 c)
{
  vec4 s = sample_level(k, c);
  float ratio = step_ratio * float(level_size(k).z) / float(level_size(0).z);
  float alpha = 1.0 - pow(max(1.0 - clamp(s.a * opacity_scale, 0.0, 1.0), 0.0), ratio);
  return vec4(s.rgb * alpha, alpha);
}

void main()
{
  /* The footprint first: derivatives are only defined while the whole pixel quad runs. */
  vec2 size0 = vec2(level_size(0).xy);
  float footprint = max(length(dFdx(uvw.xy) * size0), length(dFdy(uvw.xy) * size0));
  float lam = clamp(log2(max(footprint, 1e-30)), 0.0, float(max(min(level_count, MAX_LEVELS) - 1, 0)));
  int k0 = int(floor(lam));
  int k1 = min(k0 + 1, max(min(level_count, MAX_LEVELS) - 1, 0));
  float frac = lam - float(k0);
  if (use_scene_depth != 0) {
    float depth = texelFetch(scene_depth, ivec2(gl_FragCoord.xy), 0).r;
    if (gl_FragCoord.z > depth) {
      discard;
    }
  }
  if (uvw.z < 0.0 || uvw.z > 1.0) {
    discard;
  }
  vec4 c = mix(plane_sample(k0, uvw), plane_sample(k1, uvw), frac);
  if (shading == 1) {
    /* Normal from the opacity gradient (of level k0) in volume space, to world space through the prism's frame. */
    vec3 h = vec3(1.0 / vec3(level_size(k0)));
    vec3 g = vec3(sample_level(k0, uvw + vec3(h.x, 0, 0)).a - sample_level(k0, uvw - vec3(h.x, 0, 0)).a,
                  sample_level(k0, uvw + vec3(0, h.y, 0)).a - sample_level(k0, uvw - vec3(0, h.y, 0)).a,
                  sample_level(k0, uvw + vec3(0, 0, h.z)).a - sample_level(k0, uvw - vec3(0, 0, h.z)).a);
    vec3 n = -(g.x * frame_t + g.y * frame_b + g.z * frame_n);
    n = (dot(n, n) > 1e-12) ? normalize(n) : normalize(frame_n);
    c.rgb *= ambient + (1.0 - ambient) * max(dot(n, light_direction), 0.0);
  }
  color = c;
}
