/* Software slicing (thesis 10.3): the polygons come from the CPU slicer, already cut. */

void main()
{
  int prism = int(prism_id + 0.5);
  uvw = volume_coord;
  gl_Position = view_projection * vec4(position, 1.0);
  emit_frame(prism);
}
