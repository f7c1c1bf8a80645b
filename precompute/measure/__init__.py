"""Measurements of tiles: BRDF/BSDF tables (masking gonioreflectometer, thesis 6.5; ray-grid
gonioreflectometer, 7.4.1), BTFs (7.4.2) and the reference path tracer."""
