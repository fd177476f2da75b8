"""Simulated parts and data with known truth: seeded LJ-X8080-like profiles, the parametric fork,
burr bodies on meshes, a cast-like part."""
