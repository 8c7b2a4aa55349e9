"""Instruction generator: R2R-style English grounded in what the panorama features encode.

A path is turned into events (initial turn, leaving the start room, turns from edge headings,
stair runs up or down, rooms entered, landmarks passed on a side, where to stop) and each event
is worded from varied templates; three independent wordings per path. The goal is always named
by its room (disambiguated by an object when the house has several rooms of that type) and,
where one is in view, by the object the goal viewpoint is closest to.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from crossmap_ros.world.procedural.house import House
from crossmap_ros.world.procedural.layout import Room
from crossmap_ros.world.procedural.paths import PathSample

ROOM_WORDS: dict[str, tuple[str, ...]] = {
    "kitchen": ("kitchen",), "living room": ("living room", "lounge"), "bedroom": ("bedroom",),
    "bathroom": ("bathroom", "restroom"), "hallway": ("hallway", "hall", "corridor"),
    "dining room": ("dining room",), "office": ("office", "study"), "laundry room": ("laundry room", "laundry"),
    "garage": ("garage",), "closet": ("closet",), "balcony": ("balcony",), "porch": ("porch",),
    "family room": ("family room", "den"), "stairs": ("stairs", "staircase"),
    "entryway": ("entryway", "foyer", "entrance hall"),
}
OBJECT_WORDS: dict[str, tuple[str, ...]] = {
    "refrigerator": ("refrigerator", "fridge"), "tv": ("tv", "television"), "sofa": ("sofa", "couch"),
    "bookshelf": ("bookshelf", "bookcase"), "painting": ("painting", "picture"), "plant": ("plant", "potted plant"),
    "washing machine": ("washing machine", "washer"), "counter": ("counter", "kitchen counter"),
}
PASSING_ROOMS = frozenset({"hallway", "entryway", "stairs"})
GOAL_RADIUS = 2.5
PASS_RADIUS = 1.8
DOOR_RADIUS = 1.3


@dataclass
class Event:
    """One thing an instruction says: kind plus what it refers to."""

    kind: str  # turn, forward, exit, enter, stairs, pass, stop
    detail: str = ""
    room: Room | None = None
    obj: str = ""


def turn_word(angle: float) -> str:
    """Name a relative turn (degrees, clockwise positive) as the R2R annotators would."""
    a = abs(angle)
    side = "right" if angle > 0 else "left"
    if a < 35:
        return "straight"
    if a < 70:
        return f"slight {side}"
    if a < 140:
        return side
    return "around"


def _pick(rng: np.random.Generator, options: tuple[str, ...] | list[str]) -> str:
    return options[int(rng.integers(len(options)))]


class InstructionWriter:
    """Writes instructions for paths of one house."""

    def __init__(self, house: House) -> None:
        self.house = house
        self._by_type: dict[tuple[int, str], list[Room]] = {}
        for r in house.layout.rooms:
            self._by_type.setdefault((r.floor, r.type), []).append(r)
        self._categories = {r.id: {o.category for o in house.objects if o.room == r.id} for r in house.layout.rooms}

    def write(self, sample: PathSample, rng: np.random.Generator, count: int = 3) -> list[str]:
        """`count` different instructions for one path."""
        out: list[str] = []
        for _ in range(count * 4):
            text = self._realise(self._events(sample, rng), rng)
            if text not in out:
                out.append(text)
            if len(out) == count:
                break
        return out

    # -- content -----------------------------------------------------------------------------
    def _events(self, sample: PathSample, rng: np.random.Generator) -> list[Event]:
        house, path = self.house, sample.path
        pos = house.positions
        events: list[Event] = []
        heading = sample.heading
        stop = self._stop(sample)
        mentioned: set[str] = {stop.obj}
        landmark_rate = float(rng.uniform(0.1, 0.6))
        i = 0
        while i < len(path) - 1:
            a, b = path[i], path[i + 1]
            d = pos[b] - pos[a]
            edge_heading = math.atan2(d[0], d[1])
            turn = math.degrees(math.remainder(edge_heading - heading, 2 * math.pi))
            room_a, room_b = house.room(a), house.room(b)
            if abs(d[2]) > 0.4:  # a stair run: one event for the whole flight
                j = i
                while j < len(path) - 1 and abs(pos[path[j + 1]][2] - pos[path[j]][2]) > 0.4:
                    j += 1
                if i == 0 or abs(turn) >= 70:
                    word = turn_word(turn)
                    events.append(Event("forward" if word == "straight" else "turn", word))
                events.append(Event("stairs", "up" if d[2] > 0 else "down"))
                e = pos[path[j]] - pos[path[j - 1]]
                heading = math.atan2(e[0], e[1])
                i = j
                continue
            word = turn_word(turn)
            if i == 0 or word != "straight":
                events.append(Event("turn" if word != "straight" else "forward", word))
            if room_a.id != room_b.id:
                if not any(ev.kind in ("exit", "enter", "stairs") for ev in events) and room_a.type not in PASSING_ROOMS:
                    events.append(Event("exit", room=room_a))
                events.append(Event("enter", room=room_b))
            elif i + 1 < len(path) - 1 and rng.random() < landmark_rate:
                seen = [(o, dd) for o, dd in house.visible_objects(b, PASS_RADIUS)
                        if o.room == room_b.id and o.category not in mentioned]
                if seen:
                    obj = seen[0][0]
                    side = math.remainder(math.atan2(obj.position[0] - pos[b][0], obj.position[1] - pos[b][1])
                                          - edge_heading, 2 * math.pi)
                    mentioned.add(obj.category)
                    events.append(Event("pass", "right" if side > 0 else "left", obj=obj.category))
            heading = edge_heading
            i += 1
        if stop.detail == "arrived":
            climbed = [ev.detail for ev in events if ev.kind == "stairs"]
            stop.detail = climbed[-1] if climbed else "foot"
        events.append(stop)
        return events

    def _stop(self, sample: PathSample) -> Event:
        """Where to stop: the goal room and the object the goal viewpoint is nearest to."""
        house, goal = self.house, sample.path[-1]
        room = house.room(goal)
        if room.type == "stairs":
            return Event("stop", "on" if house.viewpoints[goal].on_stairs else "arrived", room=room)
        same_room = [v.index for v in house.viewpoints if v.room == room.id]
        for obj, _ in house.visible_objects(goal, GOAL_RADIUS):
            if obj.room != room.id:
                continue
            nearest = min(same_room, key=lambda v: float(np.hypot(*(house.positions[v][:2] - obj.position[:2]))))
            if nearest == goal:
                return Event("stop", "object", room=room, obj=obj.category)
        entered_last = sum(1 for v in sample.path if v in same_room) == 1
        if not entered_last:
            beside = self._door_beside(goal, room, same_room)
            if beside is not None:
                return Event("stop", "door", room=room, obj=beside.type)
        return Event("stop", "inside" if entered_last else "room", room=room)

    def _door_beside(self, goal: int, room: Room, same_room: list[int]) -> Room | None:
        """The room behind a door right next to the goal, if the goal is that door's closest point."""
        pos = self.house.positions
        for door in self.house.layout.doors:
            if room.id not in door.rooms or door.kind == "opening":
                continue
            c = np.array(door.centre)
            nearest = min(same_room, key=lambda v: float(np.hypot(*(pos[v][:2] - c))))
            if nearest == goal and float(np.hypot(*(pos[goal][:2] - c))) < DOOR_RADIUS:
                other = self.house.layout.rooms[door.rooms[0] if door.rooms[1] == room.id else door.rooms[1]]
                if other.type != room.type:
                    return other
        return None

    def _distinctive(self, room: Room) -> str:
        """A category this room has and its same-type siblings on the floor lack ('' if none)."""
        siblings = [r for r in self._by_type[(room.floor, room.type)] if r.id != room.id]
        if not siblings:
            return ""
        others = set().union(*(self._categories[r.id] for r in siblings))
        unique = sorted(self._categories[room.id] - others)
        return unique[0] if unique else ""

    # -- wording -----------------------------------------------------------------------------
    def _room(self, room: Room, rng: np.random.Generator, goal: bool = False) -> str:
        name = "the " + _pick(rng, ROOM_WORDS[room.type])
        tag = self._distinctive(room) if goal else ""
        if tag:
            name += _pick(rng, (" with the ", " that has the ")) + _pick(rng, OBJECT_WORDS.get(tag, (tag,)))
        return name

    def _clause(self, ev: Event, goal_room: Room, named: set[int], rng: np.random.Generator) -> str:
        if ev.kind == "forward":
            return _pick(rng, ("walk forward", "go straight ahead", "walk straight", "head forward", "move forward",
                               "proceed straight", "continue straight ahead"))
        if ev.kind == "turn":
            if ev.detail == "around":
                return _pick(rng, ("turn around", "turn back", "make a u-turn"))
            side = ev.detail.split()[-1]
            if ev.detail.startswith("slight"):
                return _pick(rng, (f"bear {side}", f"veer slightly {side}", f"make a slight {side}",
                                   f"turn slightly to the {side}"))
            return _pick(rng, (f"turn {side}", f"take a {side}", f"make a {side} turn", f"go {side}",
                               f"turn to your {side}"))
        if ev.kind == "exit":
            assert ev.room is not None
            return _pick(rng, ("walk out of ", "exit ", "leave ", "go out of ", "step out of ", "head out of ")) + self._room(ev.room, rng)
        if ev.kind == "enter":
            assert ev.room is not None
            named.add(ev.room.id)
            if ev.room.type in ("hallway", "entryway"):
                return _pick(rng, ("go into ", "walk into ", "step into ", "continue into ", "proceed into ")) + self._room(ev.room, rng)
            if ev.room.type == "stairs":
                return _pick(rng, ("walk to the stairs", "head to the staircase", "go over to the stairs",
                                   "walk toward the stairs"))
            verb = _pick(rng, ("enter ", "go into ", "walk into ", "head into ", "make your way into ", "step into "))
            return verb + self._room(ev.room, rng, goal=ev.room.id == goal_room.id)
        if ev.kind == "stairs":
            if ev.detail == "up":
                return _pick(rng, ("go up the stairs", "walk up the staircase", "climb the stairs",
                                   "head upstairs", "walk up the steps", "take the stairs up", "go upstairs"))
            return _pick(rng, ("go down the stairs", "walk down the staircase", "head downstairs",
                               "walk down the steps", "descend the stairs", "take the stairs down",
                               "go downstairs"))
        if ev.kind == "pass":
            thing = "the " + _pick(rng, OBJECT_WORDS.get(ev.obj, (ev.obj,)))
            return _pick(rng, (f"walk past {thing}", f"pass {thing} on your {ev.detail}",
                               f"go past {thing} on your {ev.detail}", f"keep {thing} on your {ev.detail}",
                               f"walk by {thing}", f"continue past {thing}"))
        return self._stop_clause(ev, named, rng)

    def _stop_clause(self, ev: Event, named: set[int], rng: np.random.Generator) -> str:
        assert ev.room is not None
        stop = _pick(rng, ("stop", "wait", "stand", "halt", "come to a stop"))
        if ev.room.type == "stairs":
            where = {"up": "at the top of the stairs", "down": "at the bottom of the stairs",
                     "on": "halfway along the staircase", "foot": "next to the stairs"}[ev.detail]
            return f"{stop} {where}"
        room = self._room(ev.room, rng, goal=ev.room.id not in named)
        if ev.detail == "object":
            thing = "the " + _pick(rng, OBJECT_WORDS.get(ev.obj, (ev.obj,)))
            near = _pick(rng, ("next to", "by", "in front of", "near", "beside", "close to", "right by"))
            if ev.room.id in named and rng.random() < 0.6:
                return f"{stop} {near} {thing}"
            return f"{stop} {near} {thing} in {room}"
        if ev.detail == "door":
            other = "the " + _pick(rng, ROOM_WORDS[ev.obj])
            return _pick(rng, (f"{stop} in {room} outside {other}", f"{stop} in {room} by the door to {other}",
                               f"{stop} in {room} at the entrance of {other}"))
        if ev.detail == "inside":
            stop = _pick(rng, ("stop", "wait"))
            return _pick(rng, (f"{stop} just inside {room}", f"{stop} once you enter {room}",
                               f"{stop} as soon as you are in {room}"))
        return _pick(rng, (f"{stop} in {room}", f"{stop} in the middle of {room}", f"{stop} inside {room}"))

    def _realise(self, events: list[Event], rng: np.random.Generator) -> str:
        """Join clauses into one to three sentences with varied connectives."""
        goal_room = events[-1].room
        assert goal_room is not None
        named: set[int] = set()
        clauses = [self._clause(ev, goal_room, named, rng) for ev in events]
        sentences: list[list[str]] = [[]]
        for k, clause in enumerate(clauses):
            last = k == len(clauses) - 1
            if sentences[-1] and (len(sentences[-1]) >= 3 or (last and rng.random() < 0.7) or rng.random() < 0.25):
                sentences.append([])
            sentences[-1].append(clause)
        texts = []
        for parts in sentences:
            text = parts[0]
            for k, part in enumerate(parts[1:], start=1):
                joint = " and " if k == len(parts) - 1 else _pick(rng, (", ", ", then ", " and "))
                text += joint + part
            if texts and rng.random() < 0.25:
                text = _pick(rng, ("then ", "next, ", "after that, ", "from there, ")) + text
            texts.append(text[0].upper() + text[1:] + ".")
        return " ".join(texts)
