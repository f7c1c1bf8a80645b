"""Blender data the add-on reads and writes: settings, bundles, images, tile objects, job presets.

Nothing here registers operators or draws UI; the modules convert between
bpy data-blocks and the backend's numpy arrays and records.
"""
