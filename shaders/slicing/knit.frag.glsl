/* Knitwear shading of one slice fragment (thesis 9.2.3, 9.3.2 on the prisms of chapter 10, Fig. 10.14):
 * the twin of precompute.volume.shade at level 0. Per voxel fields (trilinear, repeating in u and v):
 *   knit_a: fibre direction g (tile frame, unnormalised), opacity of one voxel step
 *   knit_b: k_d (RGB), k_s
 *   knit_c: N, loop weight (1 loop, 0 leg)
 *   knit_shadow: the S shadow fractions, four per block of Z slices, blocks stacked along z (S/4 blocks)
 * knit_params (texelFetch): 0: irradiance RGB, ambient; 1: diffuse power, stitches x, y, chart on;
 *   2: chart columns, rows, S, 4 A_D; 3 + s: shadow direction s (tile frame).
 * knit_chart: T_a in rows [0, H), T_b in rows [H, 2H).
 * The light is taken into the tile frame of the prism (T, B, N) per fragment, and its shadow weights
 * max(<l, d_s>, 0)^4, normalised (9.3.2), are computed here: on a curved garment they vary per pixel. */

#define light_direction light.xyz
#define use_scene_depth int(light.w)
#define step_ratio shade.y
#define opacity_scale shade.x
#define PI 3.14159265358979

void main()
{
  if (use_scene_depth != 0) {
    if (gl_FragCoord.z > texelFetch(scene_depth, ivec2(gl_FragCoord.xy), 0).r) {
      discard;
    }
  }
  if (uvw.z < 0.0 || uvw.z > 1.0) {
    discard;
  }
  vec4 a = texture(knit_a, uvw), b = texture(knit_b, uvw), c = texture(knit_c, uvw);
  vec4 p0 = texelFetch(knit_params, ivec2(0, 0), 0), p1 = texelFetch(knit_params, ivec2(1, 0), 0);
  vec4 p2 = texelFetch(knit_params, ivec2(2, 0), 0);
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
  /* Shadows (9.3.2): weights of the light in the tile frame over the S directions. */
  vec3 lt = normalize(vec3(dot(l, frame_t), dot(l, frame_b), dot(l, frame_n)));
  int count = int(p2.z + 0.5), blocks = (count + 3) / 4;
  int depth = textureSize(knit_shadow, 0).z / blocks;
  float wz = clamp(uvw.z, 0.5 / float(depth), 1.0 - 0.5 / float(depth));
  float total = 0.0, lit = 0.0, mean = 0.0, best = -2.0, nearest = 1.0;
  for (int k = 0; k < blocks; k++) {
    vec4 shadow = texture(knit_shadow, vec3(uvw.xy, (float(k) + wz) / float(blocks)));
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
  float alpha = 1.0 - pow(max(1.0 - clamp(a.w * opacity_scale, 0.0, 1.0), 0.0), step_ratio);
  color = vec4(radiance * alpha, alpha);
}
