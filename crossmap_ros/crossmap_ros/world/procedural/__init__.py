"""The procedural house world, the embedded default: layout, objects, graph, features, R2R data."""

from crossmap_ros.world.procedural.drawing import draw_house
from crossmap_ros.world.procedural.generate import DEFAULT_HOUSES, DEFAULT_SEED, WorldSummary, generate_world

__all__ = ["DEFAULT_HOUSES", "DEFAULT_SEED", "WorldSummary", "draw_house", "generate_world"]
