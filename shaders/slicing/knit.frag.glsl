/* Knitwear shading of one slice fragment (thesis 9.2.3, 9.3.2 on the prisms of chapter 10, Fig. 10.14):
 * the twin of precompute.volume.shade with level_dither=False. Per voxel fields (trilinear, repeating in u, v):
 *   knit_a: fibre direction g (tile frame, unnormalised), opacity of one voxel step of its level
 *   knit_b: k_d (RGB), k_s
 *   knit_c: N, loop weight (1 loop, 0 leg)
 *   knit_shadow: the S shadow fractions, four per group, groups stacked along z (Z_0 slices apart)
 * Every field holds all mip levels in one texture (addon/gpu/knit_textures.py pack_levels): level k is the box
 * at x offset o_k, X_k + 2 by Y_k + 2 by Z_k texels, with a one-texel periodic gutter in x and y; the wrap in u, v
 * is done by hand inside the box and w is clamped half a voxel inside the level, so trilinear taps never leave it.
 * knit_params (texelFetch): 0: irradiance RGB, ambient; 1: diffuse power, stitches x, y, chart on;
 *   2: chart columns, rows, S, 4 A_D; 3 + s: shadow direction s (tile frame); 3 + S + k: level k (o_k, X, Y, Z).
 * knit_chart: T_a in rows [0, H), T_b in rows [H, 2H).
 * Levels: lambda = clamp(log2(footprint), 0, L - 1), the footprint the pixel's extent in level-0 voxels from the
 * derivatives of (u, v); L = stack.w (1: level 0 only, the Mip Levels switch). Levels floor(lambda) and the next
 * are read and every field, and each level's opacity of the plane step, mixed by lambda - floor(lambda).
 * The light is taken into the tile frame of the prism (T, B, N) per fragment, and its shadow weights
 * max(<l, d_s>, 0)^4, normalised (9.3.2), are computed here: on a curved garment they vary per pixel. */

#define level_count int(stack.w)
#define light_direction light.xyz
#define use_scene_depth int(light.w)
#define step_ratio shade.y
#define opacity_scale shade.x
#define PI 3.14159265358979

/* Field texel of packed level `box` (o_k, X_k, Y_k, Z_k), RGBA group `group` (groups `pitch` = Z_0 slices
 * apart), at volume coordinates c. */
vec4 packed_read(sampler3D tex, vec4 box, float pitch, int group, vec3 c)
{
  vec3 size = vec3(textureSize(tex, 0));
  vec3 p = vec3(box.x + 1.0 + fract(c.x) * box.y, 1.0 + fract(c.y) * box.z,
                float(group) * pitch + clamp(c.z * box.w, 0.5, box.w - 0.5));
  return textureLod(tex, p / size, 0.0);
}

/* What one level gives at a point: the texels of knit_a, b, c and the opacity of this plane's step. */
struct Fields {
  vec4 a, b, c;
  float alpha;
};

/* The fields of the level in `box` (level 0's is `box0`) at volume coordinates c. */
Fields level_fields(vec4 box, vec4 box0, vec3 c)
{
  float pitch = box0.w;
  Fields f;
  f.a = packed_read(knit_a, box, pitch, 0, c);
  f.b = packed_read(knit_b, box, pitch, 0, c);
  f.c = packed_read(knit_c, box, pitch, 0, c);
  /* A level's opacity is of one of its own steps (shell height / Z_k). */
  float ratio = step_ratio * box.w / box0.w;
  f.alpha = 1.0 - pow(max(1.0 - clamp(f.a.w * opacity_scale, 0.0, 1.0), 0.0), ratio);
  return f;
}

void main()
{
  vec4 p0 = texelFetch(knit_params, ivec2(0, 0), 0), p1 = texelFetch(knit_params, ivec2(1, 0), 0);
  vec4 p2 = texelFetch(knit_params, ivec2(2, 0), 0);
  int count = int(p2.z + 0.5), blocks = (count + 3) / 4;
  /* The footprint first: derivatives are only defined while the whole pixel quad runs. */
  vec4 level0 = texelFetch(knit_params, ivec2(3 + count, 0), 0);
  float footprint = max(length(dFdx(uvw.xy) * level0.yz), length(dFdy(uvw.xy) * level0.yz));
  int last = max(level_count - 1, 0);
  float lam = clamp(log2(max(footprint, 1e-30)), 0.0, float(last));
  int k0 = int(floor(lam));
  int k1 = min(k0 + 1, last);
  float frac = (k1 > k0) ? lam - float(k0) : 0.0;
  if (use_scene_depth != 0) {
    if (gl_FragCoord.z > texelFetch(scene_depth, ivec2(gl_FragCoord.xy), 0).r) {
      discard;
    }
  }
  if (uvw.z < 0.0 || uvw.z > 1.0) {
    discard;
  }
  vec4 box_k0 = texelFetch(knit_params, ivec2(3 + count + k0, 0), 0);
  vec4 box_k1 = texelFetch(knit_params, ivec2(3 + count + k1, 0), 0);
  Fields f = level_fields(box_k0, level0, uvw);
  if (frac > 0.0) {
    Fields g1 = level_fields(box_k1, level0, uvw);
    f.a = mix(f.a, g1.a, frac);
    f.b = mix(f.b, g1.b, frac);
    f.c = mix(f.c, g1.c, frac);
    f.alpha = mix(f.alpha, g1.alpha, frac);
  }
  vec4 a = f.a, b = f.b, c = f.c;
  vec3 g = a.x * frame_t + a.y * frame_b + a.z * frame_n;
  g = (dot(g, g) > 1e-20) ? normalize(g) : vec3(0.0);
  vec3 l = normalize(light_direction);
  vec3 v = normalize(plane.xyz); /* toward the viewer: the planes face it */
  vec3 kd = b.rgb;
  if (p1.w > 0.5) {
    ivec2 size = ivec2(p2.xy + 0.5);
    ivec2 stitch = ivec2(floor(uvw.xy * p1.yz));
    ivec2 cell = ivec2(((stitch.x % size.x) + size.x) % size.x, ((stitch.y % size.y) + size.y) % size.y);
    vec3 t_a = texelFetch(knit_chart, cell, 0).rgb;
    vec3 t_b = texelFetch(knit_chart, ivec2(cell.x, cell.y + size.y), 0).rgb;
    kd = c.y * t_a + (1.0 - c.y) * t_b;
  }
  /* Shadows (9.3.2): weights of the light in the tile frame over the S directions, fractions of both levels. */
  vec3 lt = normalize(vec3(dot(l, frame_t), dot(l, frame_b), dot(l, frame_n)));
  float total = 0.0, lit = 0.0, mean = 0.0, best = -2.0, nearest = 1.0;
  for (int k = 0; k < blocks; k++) {
    vec4 shadow = packed_read(knit_shadow, box_k0, level0.w, k, uvw);
    if (frac > 0.0) {
      shadow = mix(shadow, packed_read(knit_shadow, box_k1, level0.w, k, uvw), frac);
    }
    for (int q = 0; q < 4 && 4 * k + q < count; q++) {
      float d = dot(lt, texelFetch(knit_params, ivec2(3 + 4 * k + q, 0), 0).xyz);
      float w = pow(max(d, 0.0), 4.0);
      total += w;
      lit += w * shadow[q];
      mean += shadow[q];
      if (d > best) {
        best = d;
        nearest = shadow[q];
      }
    }
  }
  float light_in = (total > 0.0) ? lit / total : nearest;
  mean /= float(max(count, 1));
  float cl = dot(g, l);
  float diffuse = pow(max(1.0 - cl * cl, 0.0), p1.x);
  vec3 h = normalize(l + v);
  float ch = dot(g, h);
  float specular = pow(max(1.0 - ch * ch, 0.0), 0.5 * c.x);
  vec3 radiance = p0.rgb * (light_in / PI) * (kd * diffuse + b.a * specular) + p0.a * kd * p2.w * mean;
  color = vec4(radiance * f.alpha, f.alpha);
}
