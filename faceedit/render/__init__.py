"""Drawing and rendering on arrays: overlays on photos, texture projection, rasterization."""
