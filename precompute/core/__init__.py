"""Shared basics: errors, progress, texels, vectors, ray casting (embreex), images (OpenImageIO),
atomic outputs (temporary siblings, stale-sibling cleanup), signals (holding a cancel back), schema records and the micro BRDF every transport uses."""
