"""Scene text in the style of ORAD-3D's VLM output, generated from the labels with varied wording.

Layout (one line, four numbered fields, each introduced exactly like this)::

    1.Weather: <weather sentence> 2.Passable Area: <area sentence> 3.Obstacles Affecting Vehicle
    Movement: <obstacle sentence> 4.Recommended Driving Decision: <decision sentence>

Wording rules, so a parser can recover every canonical value (see ``parse``):
- Split the text on the four headers (regex ``([1-4])\\.\\s*(Weather|Passable Area|Obstacles
  Affecting Vehicle Movement|Recommended Driving Decision):``); each value is searched only
  inside its own field.
- A canonical value appears in its field as its own words, with ``_`` written as a space or a
  hyphen (``partially_blocked`` -> "partially blocked" / "partially-blocked", ``front_left`` ->
  "front left" / "front-left", ``bright_light`` -> "bright light"). The surrounding words vary
  (templates below) and never contain another value of the same slot.
- Weather field: one of ``WEATHERS`` and one of ``ILLUMINATIONS``.
- Passable Area field: terrain (a material word), then "<difficulty> to traverse" /
  "traversability is <difficulty>" / "<difficulty> going", then availability, then the free
  space direction after the word "towards" or "to the" ("straight ahead" is never used: the value
  is written as "front"). Match "partially blocked" before "blocked", "front left" / "front right"
  before "front" / "left" / "right".
- Obstacles field: "None" (any case) when there is no obstacle; else the class word, the direction
  (after "on the" / "to the" / "at the"), and the distance as "near" / "mid" / "far" followed by
  "range" or "distance", with the measured range in metres in brackets.
- Decision field: "Go straight" / "Turn left" / "Turn right" / "Stop", possibly followed by advice
  ("slowly", "with caution"). This is the simulator's suggested action (``suggested_action`` in
  the labels), not the K-means action of the benchmark.
"""

from __future__ import annotations

import re

import numpy as np

WEATHER_TEMPLATES = (
    "{weather} weather, {illum}.",
    "The sky is {weather}, with {illum}.",
    "It is {weather}, in {illum}.",
    "Conditions are {weather} under {illum}.",
)
ILLUM_WORDS = {"bright_light": "bright light", "daylight": "daylight", "twilight": "twilight", "darkness": "darkness"}
WEATHER_WORDS = {
    "sunny": ("sunny", "clear and sunny"),
    "cloudy": ("cloudy", "overcast and cloudy"),
    "rainy": ("rainy", "wet and rainy"),
    "snowy": ("snowy", "cold and snowy"),
    "foggy": ("foggy", "hazy and foggy"),
}
AREA_TEMPLATES = (
    "A {terrain} track, {difficulty_phrase}; the way is {availability}, free space towards the {free}.",
    "The {terrain} surface ahead is {difficulty_phrase}. Passage is {availability}, open to the {free}.",
    "Driving on {terrain}, {difficulty_phrase}; the road is {availability} with room to the {free}.",
)
DIFFICULTY_PHRASES = ("{d} to traverse", "traversability is {d}", "{d} going")
AVAILABILITY_WORDS = {
    "clear": ("clear", "clear of obstacles"),
    "partially_blocked": ("partially blocked", "partially-blocked"),
    "blocked": ("blocked", "completely blocked"),
}
OBSTACLE_TEMPLATES = (
    "A {obstacle} on the {direction}, {distance} range ({range:.0f} m).",
    "There is a {obstacle} to the {direction}, at {distance} distance ({range:.0f} m).",
    "{Obstacle} at the {direction}, {distance} range ({range:.0f} m), may affect movement.",
)
NONE_PHRASES = ("None.", "None affecting the vehicle.", "None visible on the route.")
OBSTACLE_WORDS = {"unknown": "unknown object"}
DECISIONS = {"go_straight": "Go straight", "turn_left": "Turn left", "turn_right": "Turn right", "stop": "Stop"}
ADVICE = ("", " slowly", " with caution", ", keeping to the track")
HEADERS = ("Weather", "Passable Area", "Obstacles Affecting Vehicle Movement", "Recommended Driving Decision")


def _words(value: str, rng: np.random.Generator) -> str:
    return value.replace("_", rng.choice([" ", "-"]))


def compose(labels: dict, rng: np.random.Generator) -> str:
    pick = lambda seq: seq[rng.integers(len(seq))]  # noqa: E731
    weather = pick(WEATHER_TEMPLATES).format(
        weather=pick(WEATHER_WORDS[labels["weather"]]), illum=ILLUM_WORDS[labels["illumination"]]
    )
    weather = weather[0].upper() + weather[1:]
    area = pick(AREA_TEMPLATES).format(
        terrain=labels["terrain"],
        difficulty_phrase=pick(DIFFICULTY_PHRASES).format(d=labels["difficulty"]),
        availability=pick(AVAILABILITY_WORDS[labels["availability"]]),
        free=_words(labels["free_space"], rng),
    )
    if labels["obstacle"] == "none":
        obstacle = pick(NONE_PHRASES)
    else:
        word = OBSTACLE_WORDS.get(labels["obstacle"], labels["obstacle"])
        obstacle = pick(OBSTACLE_TEMPLATES).format(
            obstacle=word,
            Obstacle=word.capitalize(),
            direction=_words(labels["obstacle_direction"], rng),
            distance=labels["obstacle_distance"],
            range=labels.get("obstacle_range_m") or 0.0,
        )
    action = labels.get("suggested_action", "go_straight")
    decision = DECISIONS[action] + (pick(ADVICE) if action != "stop" else "") + "."
    return " ".join(
        f"{i}.{h}: {body}" for i, (h, body) in enumerate(zip(HEADERS, (weather, area, obstacle, decision)), 1)
    )


def _find(field: str, values, aliases: dict | None = None) -> str | None:
    """The value whose words occur in ``field``; longer values first (partially_blocked before blocked)."""
    field = field.lower().replace("-", " ")
    for value in sorted(values, key=lambda v: -len((aliases or {}).get(v, v))):
        word = (aliases or {}).get(value, value).replace("_", " ")
        if re.search(rf"\b{re.escape(word)}\b", field):
            return value
    return None


def parse(text: str) -> dict[str, str | None]:
    """Reference parser of ``compose``'s text: canonical slot values (None where not found)."""
    from wild_drive.vocab import vocabularies

    vocab = vocabularies()
    parts = re.split(
        r"([1-4])\.\s*(?:Weather|Passable Area|Obstacles Affecting Vehicle Movement|Recommended Driving Decision):",
        text,
    )
    fields = {int(parts[i]): parts[i + 1] for i in range(1, len(parts) - 1, 2)}
    weather_f, area_f, obstacle_f, decision_f = (fields.get(i, "") for i in (1, 2, 3, 4))
    out: dict[str, str | None] = {
        "weather": _find(weather_f, vocab["weather"]),
        "illumination": _find(weather_f, vocab["illumination"]),
        "terrain": _find(area_f.split(",")[0].split(";")[0].split(".")[0] + " " + area_f, vocab["terrain"]),
        "difficulty": _find(area_f, vocab["difficulty"]),
        "availability": _find(area_f, vocab["availability"]),
    }
    free = re.search(r"(?:towards the|to the)\s+([a-z \-]+?)[.;,]", area_f.lower())
    out["free_space"] = _find(free.group(1), vocab["free_space"]) if free else None
    if re.match(r"\s*none\b", obstacle_f.lower()):
        out.update(obstacle="none", obstacle_direction="none", obstacle_distance="none")
    else:
        out["obstacle"] = _find(obstacle_f, [v for v in vocab["obstacle"] if v != "none"], OBSTACLE_WORDS)
        direction = re.search(r"(?:on the|to the|at the)\s+([a-z \-]+?)[.;,]", obstacle_f.lower())
        out["obstacle_direction"] = _find(direction.group(1), vocab["obstacle_direction"]) if direction else None
        distance = re.search(r"\b(near|mid|far)\s+(?:range|distance)", obstacle_f.lower())
        out["obstacle_distance"] = distance.group(1) if distance else None
    out["suggested_action"] = _find(decision_f, DECISIONS, {k: v.lower() for k, v in DECISIONS.items()})
    return out
