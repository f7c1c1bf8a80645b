"""Shared basics: errors, progress, texels, vectors, ray casting (embreex), images (OpenImageIO),
schema records and the micro BRDF every transport uses."""
