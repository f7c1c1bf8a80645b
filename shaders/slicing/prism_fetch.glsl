/* Prism data in a float texture (addon/gpu/prism_texture.py): prism p takes PRISM_TEXELS consecutive texels
 * of row-major storage, TEXELS_PER_ROW to a row:
 *   0..5   corner positions (base 0-2, top 3-5), world space, w unused
 *   6..11  corner volume coordinates (u, v, w)
 *   12     bounding sphere: centre xyz, radius w
 *   13..15 the prism's tangent frame (T, B, N) for lighting
 *
 * Push constants are packed into vec4s (Vulkan guarantees 128 bytes of them): see addon/gpu/shaders.py.
 */
#define plane_normal plane.xyz
#define plane_offset plane.w
#define plane_first stack.x
#define plane_step stack.y
#define use_reject int(stack.z)

#define PRISM_TEXELS 16
#define PRISMS_PER_ROW 256

vec4 prism_texel(int prism, int j)
{
  int row = prism / PRISMS_PER_ROW;
  int col = (prism - row * PRISMS_PER_ROW) * PRISM_TEXELS + j;
  return texelFetch(prisms, ivec2(col, row), 0);
}

/* Distance of a point from the current plane <plane_normal, x> = offset. */
float plane_distance(vec3 x, float offset)
{
  return dot(plane_normal, x) - offset;
}

/* Pass the prism's frame to the fragment stage. */
void emit_frame(int prism)
{
  frame_t = prism_texel(prism, 13).xyz;
  frame_b = prism_texel(prism, 14).xyz;
  frame_n = prism_texel(prism, 15).xyz;
}
