"""GPU drawing through Blender's ``gpu`` module: volumetric textures sliced by planes (thesis chapter 10).

``shaders`` creates the GLSL programs of ``shaders/slicing/`` lazily;
``textures`` uploads prisms and volumes; ``slicer`` draws a sliced volume
with the software, hybrid or hardware algorithm; ``render`` renders a
camera view offscreen over an EEVEE render; ``viewport`` keeps the draw
handler of the 3D viewport.
"""
