/* Hybrid slicing (thesis 10.4): the CPU has classified the normal edges and names, for every polygon corner,
 * the prism, the edge (0-2 normal, 3-5 lower, 6-8 upper) and the plane; the intersection is computed here. */

const int EDGE_A[9] = int[9](0, 1, 2, 0, 1, 2, 3, 4, 5);
const int EDGE_B[9] = int[9](3, 4, 5, 1, 2, 0, 4, 5, 3);

void main()
{
  int prism = int(prism_id + 0.5), e = int(edge_id + 0.5);
  float offset = plane_first + plane_index * plane_step;
  vec3 a = prism_texel(prism, EDGE_A[e]).xyz, b = prism_texel(prism, EDGE_B[e]).xyz;
  float da = plane_distance(a, offset), db = plane_distance(b, offset);
  float lam = (abs(da - db) > 1e-30) ? clamp(da / (da - db), 0.0, 1.0) : 0.0;
  uvw = mix(prism_texel(prism, 6 + EDGE_A[e]).xyz, prism_texel(prism, 6 + EDGE_B[e]).xyz, lam);
  gl_Position = view_projection * vec4(mix(a, b, lam), 1.0);
  emit_frame(prism);
}
