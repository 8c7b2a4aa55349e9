"""crossmap_ros: instruction following over topological maps with the CrossMap Transformer."""

__version__ = "0.1.0"
