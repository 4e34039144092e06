"""Keyword / synonym tables that map free scene text to the closed vocabularies.

Each table is ``slot -> [(value, [regex, ...]), ...]``; ``pick`` either takes the first value in
table order with a match (``priority``: e.g. snow outranks cloud in "cloudy with light snow") or
the value whose match comes first in the text (``earliest``: directions). Patterns are matched
case-insensitively on word boundaries; write them for meaning, not for one generator's templates.
"""

from __future__ import annotations

import re
from functools import lru_cache

_W = r"(?:^|(?<=[^a-z]))"  # word start
_E = r"(?=$|[^a-z])"  # word end

DIRECTIONS = [
    (
        "front_left",
        [
            r"front[\s\-_]*left",
            r"left[\s\-_]*front",
            r"ahead (?:and|to the|on the) left",
            r"forward[\s\-]*left",
            r"upper left",
        ],
    ),
    (
        "front_right",
        [
            r"front[\s\-_]*right",
            r"right[\s\-_]*front",
            r"ahead (?:and|to the|on the) right",
            r"forward[\s\-]*right",
            r"upper right",
        ],
    ),
    ("left", [r"left(?:[\s\-]?(?:side|hand))?"]),
    ("right", [r"right(?:[\s\-]?(?:side|hand))?"]),
    ("front", [r"front", r"ahead", r"forward", r"straight", r"center", r"centre", r"middle"]),
]

TABLES: dict[str, list[tuple[str, list[str]]]] = {
    "weather": [
        ("snowy", [r"snow\w*", r"sleet", r"blizzard"]),
        ("rainy", [r"rain\w*", r"drizzl\w*", r"shower\w*", r"downpour", r"wet weather"]),
        ("foggy", [r"fog\w*", r"mist\w*", r"haz[ey]\w*", r"smog\w*"]),
        ("cloudy", [r"cloud\w*", r"overcast", r"grey sky", r"gray sky"]),
        ("sunny", [r"sunn\w*", r"sunshine", r"clear(?: sky| skies| weather)?", r"fine weather", r"fair"]),
    ],
    "illumination": [
        ("darkness", [r"night\w*", r"dark\w*", r"pitch[\s\-]black", r"low[\s\-]light", r"unlit"]),
        ("twilight", [r"twilight", r"dusk", r"dawn", r"sunset", r"sunrise", r"evening", r"golden hour", r"dim\w*"]),
        (
            "bright_light",
            [
                r"bright(?:[\s\-_]light)?",
                r"strong (?:sun)?light",
                r"intense (?:sun)?light",
                r"glar\w*",
                r"harsh (?:sun)?light",
                r"direct sunlight",
            ],
        ),
        (
            "daylight",
            [r"day\w*", r"daylight", r"daytime", r"well[\s\-]lit", r"good (?:light|visibility)", r"normal light\w*"],
        ),
    ],
    "availability": [  # a value may appear twice: negations of "blocked" outrank "blocked", which outranks "open"
        (
            "partially_blocked",
            [
                r"partial\w*",
                r"partly",
                r"narrow\w*",
                r"some obstruct\w*",
                r"limited",
                r"restricted",
                r"semi[\s\-]blocked",
            ],
        ),
        (
            "clear",
            [r"not (?:blocked|obstructed)", r"unobstructed", r"unblocked", r"fully (?:passable|open)", r"clear\w*"],
        ),
        (
            "blocked",
            [
                r"blocked",
                r"obstructed",
                r"no (?:passable|drivable) (?:area|path|way)",
                r"impassable",
                r"closed",
                r"dead[\s\-]end",
            ],
        ),
        ("clear", [r"open", r"free of", r"wide", r"passable"]),
    ],
    "free_space": DIRECTIONS,
    "terrain": [
        ("snow", [r"snow\w*", r"ice", r"icy"]),
        ("mud", [r"mud\w*", r"swamp\w*", r"marsh\w*", r"boggy"]),
        ("sand", [r"sand\w*", r"dune\w*", r"beach"]),
        ("gravel", [r"gravel\w*", r"pebbl\w*", r"crushed stone", r"loose stones?"]),
        ("rock", [r"rock\w*", r"stony", r"boulder\w*", r"bedrock", r"stone"]),
        ("grass", [r"grass\w*", r"meadow\w*", r"lawn", r"vegetat\w*", r"field"]),
        ("dirt", [r"dirt", r"soil", r"earth\w*", r"unpaved", r"dust\w*", r"track", r"trail", r"ground"]),
    ],
    "difficulty": [
        (
            "impassable",
            [
                r"impassable",
                r"untraversable",
                r"not (?:passable|traversable|drivable)",
                r"cannot be (?:passed|traversed|crossed)",
            ],
        ),
        ("hard", [r"hard", r"difficult", r"challenging", r"rough", r"treacherous", r"very (?:uneven|bumpy)", r"steep"]),
        ("moderate", [r"moderate\w*", r"uneven", r"bumpy", r"some care", r"caution\w*", r"medium"]),
        ("easy", [r"easy", r"easily", r"smooth\w*", r"flat", r"firm", r"good traction", r"simple", r"effortless"]),
    ],
    "obstacle": [
        (
            "none",
            [
                r"no (?:\w+ )?obstacles?",
                r"none",
                r"nothing",
                r"clear of obstacles",
                r"no (?:\w+ )?objects?",
                r"without obstacles?",
            ],
        ),
        (
            "pedestrian",
            [r"pedestrians?", r"persons?", r"people", r"humans?", r"walkers?", r"hikers?", r"man", r"woman"],
        ),
        (
            "vehicle",
            [r"vehicles?", r"cars?", r"trucks?", r"tractors?", r"buses", r"bus", r"motorcycles?", r"jeeps?", r"suvs?"],
        ),
        (
            "animal",
            [
                r"animals?",
                r"cows?",
                r"cattle",
                r"sheep",
                r"goats?",
                r"dogs?",
                r"horses?",
                r"deer",
                r"yaks?",
                r"livestock",
            ],
        ),
        ("tree", [r"trees?", r"trunks?", r"branch\w*", r"logs?", r"bush\w*", r"shrubs?"]),
        ("pole", [r"poles?", r"posts?", r"pylons?", r"bollards?", r"signs?", r"towers?"]),
        (
            "building",
            [r"buildings?", r"houses?", r"walls?", r"huts?", r"sheds?", r"barns?", r"fences?", r"structures?"],
        ),
        ("rock", [r"rocks?", r"boulders?", r"stones?"]),
        ("unknown", [r"unknown", r"unidentified", r"objects?", r"debris", r"obstacles?", r"something"]),
    ],
    "obstacle_direction": DIRECTIONS,
    "obstacle_distance": [
        (
            "near",
            [
                r"near\w*",
                r"close(?:[\s\-]by| to| range)?",
                r"immediate\w*",
                r"very close",
                r"adjacent",
                r"right in front",
            ],
        ),
        ("far", [r"far\w*", r"distant", r"in the distance", r"long[\s\-]range", r"remote"]),
        (
            "mid",
            [
                r"mid\w*",
                r"medium",
                r"moderate distance",
                r"some distance",
                r"intermediate",
                r"a few (?:tens of )?meters",
            ],
        ),
    ],
    "action": [
        ("stop", [r"stop\w*", r"halt\w*", r"brake", r"wait\w*", r"do not (?:proceed|move|drive)"]),
        (
            "turn_left",
            [
                r"turn(?:ing)? (?:to the )?left",
                r"steer(?:ing)? (?:to the )?left",
                r"bear left",
                r"veer left",
                r"go left",
                r"left turn",
            ],
        ),
        (
            "turn_right",
            [
                r"turn(?:ing)? (?:to the )?right",
                r"steer(?:ing)? (?:to the )?right",
                r"bear right",
                r"veer right",
                r"go right",
                r"right turn",
            ],
        ),
        (
            "go_straight",
            [
                r"straight",
                r"continue\w*",
                r"proceed\w*",
                r"keep going",
                r"go forward",
                r"move forward",
                r"drive forward",
                r"maintain",
            ],
        ),
    ],
}

# Slots whose value is the earliest mention in the text rather than the first in table order
# in three steps: a compound direction anywhere ("front left", "ahead to the left"); else a direction
# introduced by "to / towards / on / at the" ("the surface ahead ..., open to the left" is left);
# else the earliest mention.
EARLIEST = {"free_space", "obstacle_direction"}
_ANCHOR = re.compile(r"(?:to|towards|toward|on|at) the ([a-z]+(?:[\s\-][a-z]+)?)", re.IGNORECASE)


@lru_cache(maxsize=None)
def _compiled(slot: str) -> list[tuple[str, re.Pattern[str]]]:
    return [
        (value, re.compile(_W + "(?:" + "|".join(patterns) + ")" + _E, re.IGNORECASE))
        for value, patterns in TABLES[slot]
    ]


def pick(slot: str, text: str) -> str | None:
    """The vocabulary value of ``slot`` that ``text`` expresses, or None when none of its words occur."""
    text = text.lower()
    matches = [(value, pattern.search(text)) for value, pattern in _compiled(slot)]
    found = [(value, m) for value, m in matches if m is not None]
    if not found:
        return None
    if slot in EARLIEST:
        compound = [(value, m) for value, m in found if "_" in value]
        if compound:
            return min(compound, key=lambda vm: vm[1].start())[0]
        anchored = " ; ".join(m.group(1) for m in _ANCHOR.finditer(text))
        if anchored:
            hits = [(value, pattern.search(anchored)) for value, pattern in _compiled(slot)]
            hits = [(value, m) for value, m in hits if m is not None]
            if hits:
                return min(hits, key=lambda vm: vm[1].start())[0]
        return min(found, key=lambda vm: vm[1].start())[0]
    return found[0][0]
