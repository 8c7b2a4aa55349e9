"""The vocabulary of the procedural world: room types, object categories and their room priors.

One table drives layout, object placement, features and instructions, so the words an
instruction uses are exactly the categories the panorama features encode.
"""

from __future__ import annotations

from dataclasses import dataclass

ROOM_TYPES: tuple[str, ...] = (
    "kitchen", "living room", "bedroom", "bathroom", "hallway", "dining room", "office",
    "laundry room", "garage", "closet", "balcony", "porch", "family room", "stairs", "entryway",
)
ROOM_INDEX = {name: i for i, name in enumerate(ROOM_TYPES)}
OUTDOOR_ROOMS = frozenset({"balcony", "porch"})


@dataclass(frozen=True)
class Category:
    """An object category: typical height of its centre (m) and footprint (w, d) in metres."""

    name: str
    height: float
    size: tuple[float, float]


CATEGORIES: tuple[Category, ...] = (
    Category("sink", 0.9, (0.6, 0.5)),
    Category("stove", 0.9, (0.7, 0.6)),
    Category("refrigerator", 1.0, (0.8, 0.7)),
    Category("counter", 0.9, (1.8, 0.6)),
    Category("microwave", 1.4, (0.5, 0.4)),
    Category("dishwasher", 0.5, (0.6, 0.6)),
    Category("clock", 2.0, (0.3, 0.1)),
    Category("plant", 0.6, (0.5, 0.5)),
    Category("sofa", 0.5, (2.0, 0.9)),
    Category("tv", 1.2, (1.2, 0.2)),
    Category("fireplace", 0.8, (1.4, 0.5)),
    Category("coffee table", 0.4, (1.1, 0.6)),
    Category("armchair", 0.5, (0.9, 0.9)),
    Category("rug", 0.0, (2.0, 1.4)),
    Category("lamp", 1.5, (0.4, 0.4)),
    Category("bookshelf", 1.1, (1.0, 0.4)),
    Category("painting", 1.7, (0.9, 0.1)),
    Category("piano", 0.8, (1.5, 0.6)),
    Category("bed", 0.5, (1.6, 2.0)),
    Category("nightstand", 0.5, (0.5, 0.4)),
    Category("wardrobe", 1.1, (1.2, 0.6)),
    Category("dresser", 0.8, (1.2, 0.5)),
    Category("mirror", 1.6, (0.6, 0.1)),
    Category("desk", 0.8, (1.4, 0.7)),
    Category("toilet", 0.4, (0.4, 0.7)),
    Category("shower", 1.2, (0.9, 0.9)),
    Category("bathtub", 0.5, (1.7, 0.8)),
    Category("towel rack", 1.2, (0.6, 0.1)),
    Category("coat rack", 1.4, (0.5, 0.5)),
    Category("bench", 0.5, (1.4, 0.5)),
    Category("dining table", 0.8, (1.8, 1.0)),
    Category("chair", 0.5, (0.5, 0.5)),
    Category("computer", 1.0, (0.5, 0.3)),
    Category("shelves", 1.0, (1.2, 0.4)),
    Category("washing machine", 0.5, (0.6, 0.6)),
    Category("dryer", 0.5, (0.6, 0.6)),
    Category("car", 0.8, (1.9, 4.4)),
    Category("workbench", 0.9, (1.8, 0.7)),
    Category("bicycle", 0.6, (0.5, 1.7)),
    Category("clothes", 1.3, (1.0, 0.5)),
    Category("shoe rack", 0.4, (0.9, 0.3)),
    Category("railing", 1.0, (0.1, 2.0)),
)
CATEGORY_INDEX = {c.name: i for i, c in enumerate(CATEGORIES)}
CATEGORY_BY_NAME = {c.name: c for c in CATEGORIES}


@dataclass(frozen=True)
class Prior:
    """How often (probability) and how many of a category a room type holds, and where.

    `place` is "wall" (against a wall), "centre" (free-standing) or "corner".
    """

    category: str
    prob: float
    count: tuple[int, int] = (1, 1)
    place: str = "wall"


ROOM_PRIORS: dict[str, tuple[Prior, ...]] = {
    "kitchen": (
        Prior("sink", 1.0), Prior("stove", 1.0), Prior("refrigerator", 1.0, place="corner"),
        Prior("counter", 0.9), Prior("microwave", 0.6), Prior("dishwasher", 0.5),
        Prior("clock", 0.3), Prior("plant", 0.2, place="corner"),
    ),
    "living room": (
        Prior("sofa", 1.0), Prior("tv", 0.9), Prior("fireplace", 0.6),
        Prior("coffee table", 0.8, place="centre"), Prior("armchair", 0.6, (1, 2), "corner"),
        Prior("rug", 0.5, place="centre"), Prior("lamp", 0.5, place="corner"),
        Prior("bookshelf", 0.3), Prior("plant", 0.5, place="corner"), Prior("painting", 0.6),
        Prior("piano", 0.15),
    ),
    "bedroom": (
        Prior("bed", 1.0), Prior("nightstand", 0.9, (1, 2)), Prior("lamp", 0.8, place="corner"),
        Prior("wardrobe", 0.7), Prior("dresser", 0.5), Prior("mirror", 0.3),
        Prior("painting", 0.4), Prior("rug", 0.3, place="centre"), Prior("desk", 0.2),
        Prior("plant", 0.2, place="corner"),
    ),
    "bathroom": (
        Prior("toilet", 1.0), Prior("sink", 1.0), Prior("mirror", 0.95), Prior("shower", 0.7, place="corner"),
        Prior("bathtub", 0.5), Prior("towel rack", 0.7),
    ),
    "hallway": (
        Prior("painting", 0.7, (1, 2)), Prior("plant", 0.4, place="corner"), Prior("clock", 0.3),
        Prior("bench", 0.2), Prior("bookshelf", 0.15), Prior("rug", 0.2, place="centre"),
    ),
    "dining room": (
        Prior("dining table", 1.0, place="centre"), Prior("chair", 1.0, (2, 4), "centre"),
        Prior("painting", 0.5), Prior("plant", 0.4, place="corner"), Prior("clock", 0.2),
        Prior("lamp", 0.2, place="corner"),
    ),
    "office": (
        Prior("desk", 1.0), Prior("computer", 0.9), Prior("chair", 0.9, place="centre"),
        Prior("bookshelf", 0.8), Prior("lamp", 0.4, place="corner"), Prior("plant", 0.3, place="corner"),
        Prior("shelves", 0.3),
    ),
    "laundry room": (
        Prior("washing machine", 1.0), Prior("dryer", 0.9), Prior("sink", 0.5), Prior("shelves", 0.6),
    ),
    "garage": (
        Prior("car", 0.9, place="centre"), Prior("workbench", 0.6), Prior("bicycle", 0.5),
        Prior("shelves", 0.8),
    ),
    "closet": (Prior("clothes", 0.9), Prior("shelves", 0.7), Prior("mirror", 0.2)),
    "balcony": (
        Prior("chair", 0.8, (1, 2), "centre"), Prior("plant", 0.8, (1, 2), "corner"),
        Prior("bench", 0.3),
    ),
    "porch": (Prior("bench", 0.7), Prior("plant", 0.8, (1, 2), "corner"), Prior("chair", 0.4, place="centre")),
    "family room": (
        Prior("sofa", 0.9), Prior("tv", 0.8), Prior("armchair", 0.5, place="corner"),
        Prior("bookshelf", 0.4), Prior("rug", 0.5, place="centre"), Prior("piano", 0.2),
        Prior("plant", 0.4, place="corner"), Prior("coffee table", 0.5, place="centre"),
    ),
    "stairs": (Prior("railing", 1.0), Prior("painting", 0.4), Prior("plant", 0.2, place="corner")),
    "entryway": (
        Prior("coat rack", 0.8, place="corner"), Prior("shoe rack", 0.6), Prior("bench", 0.4),
        Prior("mirror", 0.4), Prior("plant", 0.4, place="corner"), Prior("rug", 0.3, place="centre"),
    ),
}
