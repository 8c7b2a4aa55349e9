"""House layouts: stacked floors of axis-aligned rooms around a hallway, doors, walls, stairs.

Each floor is a footprint W x D split into a south strip, a hallway strip and a north strip;
strips are cut into rooms whose widths follow per-type preferences. Every room opens onto
the hallway or onto a neighbour (open-plan kitchen/dining, en-suite bathroom, walk-in closet),
so the house is connected. Stairs sit at the same place on every floor (a U-shaped flight per
storey); the entryway, porch and garage are on the ground floor, balconies upstairs.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

FLOOR_HEIGHT = 3.0
STAIR_WIDTH = (2.4, 2.8)

WIDTHS: dict[str, tuple[float, float]] = {
    "kitchen": (3.4, 4.6), "living room": (4.5, 6.0), "dining room": (3.2, 4.2),
    "bedroom": (3.2, 4.3), "bathroom": (2.2, 3.0), "laundry room": (2.0, 2.6),
    "office": (2.8, 3.6), "family room": (4.0, 5.2), "closet": (1.5, 2.0),
}
OPEN_PLAN = {frozenset({"kitchen", "dining room"}), frozenset({"living room", "dining room"}),
             frozenset({"living room", "family room"})}


@dataclass
class Room:
    """A rectangular room [x0, y0, x1, y1] on one floor."""

    id: int
    type: str
    floor: int
    rect: tuple[float, float, float, float]

    @property
    def centre(self) -> tuple[float, float]:
        return ((self.rect[0] + self.rect[2]) / 2.0, (self.rect[1] + self.rect[3]) / 2.0)


@dataclass
class Door:
    """A gap in the wall between two rooms; `kind` is door, opening, front door or stairwell."""

    floor: int
    a: tuple[float, float]
    b: tuple[float, float]
    rooms: tuple[int, int]
    kind: str = "door"

    @property
    def centre(self) -> tuple[float, float]:
        return ((self.a[0] + self.b[0]) / 2.0, (self.a[1] + self.b[1]) / 2.0)


@dataclass
class Wall:
    """A wall segment; exterior walls face the outside (windows in the features)."""

    floor: int
    a: tuple[float, float]
    b: tuple[float, float]
    exterior: bool


@dataclass
class Stairwell:
    """The stair rooms' rectangle (same on every floor) and the two flight lanes' x."""

    rect: tuple[float, float, float, float]
    lanes: tuple[float, float]
    near_y: float
    far_y: float


@dataclass
class Layout:
    """Rooms, doors and walls of every floor of a house."""

    floors: int
    rooms: list[Room] = field(default_factory=list)
    doors: list[Door] = field(default_factory=list)
    walls: list[Wall] = field(default_factory=list)
    stairwell: Stairwell | None = None
    floor_height: float = FLOOR_HEIGHT

    def rooms_on(self, floor: int) -> list[Room]:
        return [r for r in self.rooms if r.floor == floor]


def _program(floor: int, floors: int, rng: np.random.Generator) -> list[str]:
    """The room types a floor should hold (besides hallway, stairs and attached rooms)."""
    def maybe(name: str, p: float) -> list[str]:
        return [name] if rng.random() < p else []

    ground = ["kitchen", "living room"] + maybe("dining room", 0.75) + ["bathroom"] + maybe(
        "laundry room", 0.6) + maybe("office", 0.5) + maybe("family room", 0.35) + maybe("closet", 0.5)
    sleeping = ["bedroom"] * int(rng.integers(2, 5)) + ["bathroom"] * int(rng.integers(1, 3)) + maybe(
        "closet", 0.6) + maybe("office", 0.3) + maybe("family room", 0.25) + maybe("laundry room", 0.2)
    if floors == 1:
        return ground + ["bedroom"] * int(rng.integers(1, 3)) + maybe("bathroom", 0.4)
    return ground if floor == 0 else sleeping


def _assign(types: list[str], capacities: list[float], rng: np.random.Generator) -> list[list[tuple[str, float]]]:
    """Distribute rooms (with sampled widths) over spans, biggest first into the emptiest span."""
    sized = [(t, float(rng.uniform(*WIDTHS[t]))) for t in types]
    sized.sort(key=lambda tw: -tw[1])
    spans: list[list[tuple[str, float]]] = [[] for _ in capacities]
    loads = [0.0] * len(capacities)
    for t, w in sized:
        free = [c - l if c >= 1.2 else -np.inf for c, l in zip(capacities, loads)]
        j = int(np.argmax(free))
        spans[j].append((t, w))
        loads[j] += w
    for j, cap in enumerate(capacities):
        while cap - loads[j] > 2.2 or (not spans[j] and cap >= 0.5):  # slack: add a filler room
            filler = str(rng.choice(["closet", "office", "bathroom", "bedroom"]))
            w = max(0.5, min(float(rng.uniform(*WIDTHS[filler])), cap - loads[j]))
            spans[j].append((filler, w))
            loads[j] += w
    for span in spans:
        rng.shuffle(span)  # type: ignore[arg-type]
        _keep_open_plan_together(span)
    return spans


def _keep_open_plan_together(span: list[tuple[str, float]]) -> None:
    """Move the dining room next to the kitchen or living room when both share a span."""
    names = [t for t, _ in span]
    if "dining room" in names and "kitchen" in names:
        d = span.pop(names.index("dining room"))
        span.insert([t for t, _ in span].index("kitchen") + 1, d)


def _cut(x0: float, x1: float, span: list[tuple[str, float]]) -> list[tuple[str, float, float]]:
    """Cut [x0, x1] into rooms with widths proportional to their preferred widths."""
    if not span or x1 - x0 < 0.5:
        return []
    total = sum(w for _, w in span)
    out, x = [], x0
    for i, (t, w) in enumerate(span):
        nx = x1 if i == len(span) - 1 else x + (x1 - x0) * w / total
        out.append((t, round(x, 2), round(nx, 2)))
        x = nx
    return out


def make_layout(rng: np.random.Generator, floors: int | None = None) -> Layout:
    """Sample a whole house: footprint, rooms on every floor, doors, stairs, walls."""
    floors = int(rng.choice([1, 2, 2, 3])) if floors is None else floors
    programs = [_program(f, floors, rng) for f in range(floors)]
    ds = round(float(rng.uniform(3.4, 4.8)), 2)
    hw = round(float(rng.uniform(1.4, 1.9)), 2)
    dn = round(float(rng.uniform(3.2, 5.0)), 2)
    stair_w = round(float(rng.uniform(*STAIR_WIDTH)), 2) if floors > 1 else 0.0
    need = max(sum(np.mean(WIDTHS[t]) for t in p) for p in programs) + stair_w
    width = round(float(np.clip(need / 2.0 + rng.uniform(0.5, 2.0), 8.0, 20.0)), 2)
    y_hall, y_north = ds, round(ds + hw, 2)
    layout = Layout(floors=floors)
    if floors > 1:
        sx = round(float(rng.choice([0.0, width - stair_w, rng.uniform(2.6, max(2.6, width - stair_w - 2.6))])), 2)
        layout.stairwell = Stairwell(
            rect=(sx, 0.0, round(sx + stair_w, 2), ds),
            lanes=(round(sx + 0.28 * stair_w, 2), round(sx + 0.72 * stair_w, 2)),
            near_y=round(ds - 0.8, 2), far_y=0.8,
        )
    for f in range(floors):
        _make_floor(layout, f, programs[f], width, y_hall, y_north, y_north + dn, rng)
    layout.walls = _walls(layout)
    return layout


def _add_room(layout: Layout, type_: str, floor: int, rect: tuple[float, float, float, float]) -> Room:
    room = Room(len(layout.rooms), type_, floor, tuple(round(v, 2) for v in rect))  # type: ignore[arg-type]
    layout.rooms.append(room)
    return room


def _door_between(layout: Layout, r1: Room, r2: Room, rng: np.random.Generator, kind: str = "door",
                  width: float | None = None) -> None:
    """Open a door of `width` at a random place on the wall r1 and r2 share."""
    a, b = r1.rect, r2.rect
    if abs(a[2] - b[0]) < 1e-6 or abs(b[2] - a[0]) < 1e-6:  # shared vertical wall
        x = a[2] if abs(a[2] - b[0]) < 1e-6 else a[0]
        lo, hi, vertical = max(a[1], b[1]), min(a[3], b[3]), True
    else:
        x = a[3] if abs(a[3] - b[1]) < 1e-6 else a[1]
        lo, hi, vertical = max(a[0], b[0]), min(a[2], b[2]), False
    if width is None:
        width = float(rng.uniform(1.6, 2.4)) if kind == "opening" else float(rng.uniform(0.85, 1.0))
    width = min(width, hi - lo - 0.3)
    c_lo, c_hi = lo + 0.15 + width / 2, hi - 0.15 - width / 2
    c = float(rng.uniform(c_lo, c_hi)) if c_hi > c_lo else (lo + hi) / 2
    p, q = round(c - width / 2, 2), round(c + width / 2, 2)
    ends = ((x, p), (x, q)) if vertical else ((p, x), (q, x))
    layout.doors.append(Door(r1.floor, ends[0], ends[1], (r1.id, r2.id), kind))


def _overlap(a: Room, b: Room) -> float:
    """Length of the x-extent two vertically stacked rooms share."""
    return min(a.rect[2], b.rect[2]) - max(a.rect[0], b.rect[0])


def _make_floor(layout: Layout, f: int, program: list[str], width: float, y_hall: float,
                y_north: float, depth: float, rng: np.random.Generator) -> None:
    """Rooms and doors of floor `f`."""
    sw = layout.stairwell
    if sw is None:
        caps, bounds = [width, width], [(0.0, width), (0.0, width)]
    else:
        caps = [width, sw.rect[0], width - sw.rect[2]]
        bounds = [(0.0, width), (0.0, sw.rect[0]), (sw.rect[2], width)]
    spans = _assign(program, caps, rng)
    entry_w = round(float(rng.uniform(2.2, 3.0)), 2) if f == 0 else 0.0
    hall = _add_room(layout, "hallway", f, (entry_w, y_hall, width, y_north))
    corridor = [hall]
    if f == 0:
        entry = _add_room(layout, "entryway", f, (0.0, y_hall, entry_w, y_north))
        _door_between(layout, entry, hall, rng, "opening", y_north - y_hall - 0.3)
        corridor.append(entry)
    strip_rooms: list[list[Room]] = []
    for j, span in enumerate(spans):
        ylo, yhi = (y_north, depth) if j == 0 else (0.0, y_hall)
        strip_rooms.append([_add_room(layout, t, f, (x0, ylo, x1, yhi)) for t, x0, x1 in _cut(*bounds[j], span)])
    for strip in strip_rooms:
        for i, room in enumerate(strip):
            left = strip[i - 1] if i > 0 else None
            if left is not None and frozenset({left.type, room.type}) in OPEN_PLAN:
                _door_between(layout, left, room, rng, "opening")
                if rng.random() < 0.5:
                    continue
            if left is not None and room.type in ("closet", "bathroom") and left.type == "bedroom" and rng.random() < 0.5:
                _door_between(layout, left, room, rng)
                continue
            _door_between(layout, room, max(corridor, key=lambda c: _overlap(room, c)), rng)
    if sw is not None:
        stairs = _add_room(layout, "stairs", f, sw.rect)
        _door_between(layout, stairs, max(corridor, key=lambda c: _overlap(stairs, c)), rng, "stairwell",
                      sw.rect[2] - sw.rect[0] - 0.4)
    if f == 0:
        porch = _add_room(layout, "porch", f, (-round(float(rng.uniform(2.0, 2.8)), 2), max(0.0, y_hall - 1.2),
                                               0.0, min(depth, y_north + 1.2)))
        _door_between(layout, porch, entry, rng, "front door", 1.0)
        if rng.random() < 0.6:
            garage = _add_room(layout, "garage", f, (width, 0.0, width + round(float(rng.uniform(3.6, 6.0)), 2), y_north))
            _door_between(layout, garage, hall, rng, width=min(1.0, y_north - y_hall - 0.35))
    else:
        north = [r for r in strip_rooms[0] if r.type in ("bedroom", "family room") and r.rect[2] - r.rect[0] > 2.8]
        if north and rng.random() < 0.5:
            host = north[int(rng.integers(len(north)))]
            x0, _, x1, y1 = host.rect
            balcony = _add_room(layout, "balcony", f, (x0 + 0.3, y1, x1 - 0.3, y1 + round(float(rng.uniform(1.6, 2.2)), 2)))
            _door_between(layout, host, balcony, rng, width=1.0)


def _walls(layout: Layout) -> list[Wall]:
    """Union all room edges per line, cut out doors, split where rooms change, mark exterior."""
    walls: list[Wall] = []
    for f in range(layout.floors):
        rooms = layout.rooms_on(f)
        rects = np.array([r.rect for r in rooms])
        lines: dict[tuple[int, float], list[tuple[float, float]]] = {}
        for x0, y0, x1, y1 in rects:
            for key, lo, hi in (((0, y0), x0, x1), ((0, y1), x0, x1), ((1, x0), y0, y1), ((1, x1), y0, y1)):
                lines.setdefault((key[0], round(float(key[1]), 2)), []).append((float(lo), float(hi)))
        doors = [d for d in layout.doors if d.floor == f]
        for (axis, c), spans in sorted(lines.items()):
            cuts = sorted({v for s in spans for v in s})
            gaps = []
            for d in doors:
                if axis == 0 and abs(d.a[1] - c) < 1e-6 and abs(d.b[1] - c) < 1e-6:
                    gaps.append((min(d.a[0], d.b[0]), max(d.a[0], d.b[0])))
                elif axis == 1 and abs(d.a[0] - c) < 1e-6 and abs(d.b[0] - c) < 1e-6:
                    gaps.append((min(d.a[1], d.b[1]), max(d.a[1], d.b[1])))
            cuts = sorted(set(cuts) | {v for g in gaps for v in g})
            for lo, hi in zip(cuts[:-1], cuts[1:]):
                mid = (lo + hi) / 2.0
                if hi - lo < 1e-6 or not any(s[0] - 1e-6 <= mid <= s[1] + 1e-6 for s in spans):
                    continue
                if any(g[0] - 1e-6 <= mid <= g[1] + 1e-6 for g in gaps):
                    continue
                exterior = _is_exterior(rects, axis, c, mid)
                a, b = ((lo, c), (hi, c)) if axis == 0 else ((c, lo), (c, hi))
                if walls and walls[-1].floor == f and walls[-1].exterior == exterior and walls[-1].b == a:
                    walls[-1].b = b
                else:
                    walls.append(Wall(f, a, b, exterior))
    return walls


def _is_exterior(rects: np.ndarray, axis: int, c: float, mid: float) -> bool:
    """A wall piece is exterior when one of its sides lies outside every room."""
    off = 0.05
    pts = [(mid, c - off), (mid, c + off)] if axis == 0 else [(c - off, mid), (c + off, mid)]
    inside = [bool(((rects[:, 0] <= x) & (x <= rects[:, 2]) & (rects[:, 1] <= y) & (y <= rects[:, 3])).any())
              for x, y in pts]
    return not all(inside)
