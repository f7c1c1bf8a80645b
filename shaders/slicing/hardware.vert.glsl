/* Hardware slicing (thesis 10.5, Figs. 10.7-10.9): six fake vertices per prism, all decisions here.
 * Vertex j of a prism (attribute `vid` = 6 * prism + j) is v{k}_{l|r} with k = j / 2; it owns normal edge k,
 * the primary upper/lower edges from corner k toward its neighbour on its side (l: k-1, r: k+1) and the
 * secondary ones toward the other neighbour, and moves to the first of them the plane crosses.
 * All planes are drawn in one instanced call. Branch-free selection as in 10.5.2: validity weights and a `sel` register. */

const float NIRVANA = 2.0;

float crossing(vec3 a, vec3 b, float offset)
{
  float da = plane_distance(a, offset), db = plane_distance(b, offset);
  float denom = da - db;
  float lam = (abs(denom) > 1e-30) ? da / denom : NIRVANA;
  return min(lam, NIRVANA); /* bounded, so that weights times lambda stay finite */
}

void main()
{
  int v = int(vid + 0.5);
  int prism = v / 6, j = v - prism * 6, k = j / 2;
  int near = (j - k * 2 == 0) ? (k + 2) % 3 : (k + 1) % 3;
  int far = 3 - k - near;
  int a[5] = int[5](k, k + 3, k, k + 3, k);
  int b[5] = int[5](k + 3, near + 3, near, far + 3, far);
  /* One instance per plane, drawn back to front (instances rasterize in order). */
  float offset = plane_first + float(gpu_InstanceIndex) * plane_step;

  vec4 sphere = prism_texel(prism, 12);
  bool rejected = use_reject != 0 && abs(plane_distance(sphere.xyz, offset)) > sphere.w;

  float lam[5];
  for (int e = 0; e < 5; e++) {
    lam[e] = crossing(prism_texel(prism, a[e]).xyz, prism_texel(prism, b[e]).xyz, offset);
  }
  /* Validity: the normal edge owns [0, 1], the others (0, 1]; of a primary (secondary) pair only the nearer. */
  float valid[5];
  valid[0] = step(0.0, lam[0]) * step(lam[0], 1.0);
  for (int e = 1; e < 5; e++) {
    valid[e] = step(1e-30, lam[e]) * step(lam[e], 1.0);
  }
  for (int e = 1; e < 5; e += 2) {
    float upper_first = step(lam[e], lam[e + 1]);
    float u = valid[e] * (valid[e + 1] > 0.0 ? upper_first : 1.0);
    float l = valid[e + 1] * (valid[e] > 0.0 ? 1.0 - upper_first : 1.0);
    valid[e] = u;
    valid[e + 1] = l;
  }
  float sel = 1.0, lam_res = 0.0;
  vec3 p0 = vec3(0.0), p1 = vec3(0.0), t0 = vec3(0.0), t1 = vec3(0.0);
  for (int e = 0; e < 5; e++) {
    float w = sel * valid[e];
    lam_res += w * lam[e];
    p0 += w * prism_texel(prism, a[e]).xyz;
    p1 += w * prism_texel(prism, b[e]).xyz;
    t0 += w * prism_texel(prism, 6 + a[e]).xyz;
    t1 += w * prism_texel(prism, 6 + b[e]).xyz;
    sel *= 1.0 - valid[e];
  }
  if (sel > 0.5 || rejected) {
    gl_Position = vec4(0.0, 0.0, -2.0, 1.0); /* nirvana: behind the near plane, clipped */
    uvw = vec3(0.0);
  }
  else {
    vec3 pos = mix(p0, p1, lam_res);
    uvw = mix(t0, t1, lam_res);
    gl_Position = view_projection * vec4(pos, 1.0);
  }
  emit_frame(prism);
}
