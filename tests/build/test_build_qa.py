"""Q&A templates: render labels -> text -> parse gives the same labels; unknown words name the field."""

from __future__ import annotations

import itertools

import pytest

from wild_drive.batch import SLOTS, TASKS
from wild_drive.build import qa
from wild_drive.vocab import vocabularies

VOCAB = vocabularies()
BASE = {slot: values[0] for slot, values in VOCAB.items()}


def with_value(slot: str, value: str) -> dict:
    return {**BASE, slot: value}


@pytest.mark.parametrize("slot", SLOTS)
def test_every_value_round_trips(slot):
    for value in VOCAB[slot]:
        labels = with_value(slot, value)
        caption = qa.render_caption(labels)
        assert qa.parse_caption(caption) == labels
        for task in TASKS:
            if slot in qa.default_spec().task_slots(task):
                assert qa.parse_answer(task, qa.render_answer(task, labels))[slot] == value


def test_all_combinations_of_the_obstacle_task_round_trip():
    spec = qa.default_spec()
    slots = spec.task_slots("obstacle")
    for combo in itertools.product(*(VOCAB[s] for s in slots)):
        labels = {**BASE, **dict(zip(slots, combo))}
        assert qa.parse_answer("obstacle", qa.render_answer("obstacle", labels)) == dict(zip(slots, combo))


def test_underscores_are_rendered_as_spaces_and_parse_back():
    labels = {**BASE, "free_space": "front_left", "availability": "partially_blocked", "illumination": "bright_light"}
    caption = qa.render_caption(labels)
    assert "front left" in caption and "_" not in caption
    assert qa.parse_caption(caption) == labels
    assert qa.parse_caption(caption.replace("front left", "front_left")) == labels  # either spelling parses


def test_caption_is_the_five_answers_in_task_order():
    caption = qa.render_caption(BASE)
    answers = [qa.render_answer(task, BASE) for task in TASKS]
    assert caption == qa.default_spec().separator.join(answers)
    positions = [caption.index(a) for a in answers]
    assert positions == sorted(positions)


@pytest.mark.parametrize("slot", ["weather", "terrain", "obstacle_distance", "action"])
def test_unknown_word_is_an_error_naming_the_field(slot):
    labels = {s: values[1] for s, values in VOCAB.items()}  # no value repeated inside one answer
    caption = qa.render_caption(labels)
    rendered = labels[slot].replace("_", " ")
    spec = qa.default_spec()
    task = next(t for t in TASKS if slot in spec.task_slots(t))
    answer = qa.render_answer(task, labels)
    broken = caption.replace(answer, answer.replace(rendered, "lava", 1))
    with pytest.raises(qa.QAError, match=slot) as info:
        qa.parse_caption(broken)
    assert info.value.field == slot
    assert qa.parse_caption(broken, strict=False)[slot] is None


def test_render_rejects_value_outside_vocabulary():
    with pytest.raises(qa.QAError) as info:
        qa.render_caption(with_value("terrain", "asphalt"))
    assert info.value.field == "terrain"


def test_text_that_misses_a_task_names_it():
    caption = qa.render_caption(BASE)
    with pytest.raises(qa.QAError) as info:
        qa.parse_caption(caption.replace(qa.render_answer("terrain", BASE), ""))
    assert info.value.field == "terrain"


def test_every_task_has_a_question():
    assert all(qa.question(t).endswith("?") for t in TASKS)


@pytest.mark.parametrize("slot", SLOTS)
def test_caption_prefix_ends_at_the_slot_and_its_punctuation(slot):
    spec = qa.default_spec()
    prefixes = set()
    for value in VOCAB[slot]:
        labels = with_value(slot, value)
        prefix = qa.caption_prefix(labels, slot)
        caption = qa.render_caption(labels)
        assert caption.startswith(prefix)
        rest = caption[len(prefix) :]
        assert rest == "" or rest[0].isspace()  # the value's closing punctuation is in the prefix
        assert prefix.rstrip(",.").endswith(value.replace("_", spec.underscore_as))
        parsed = qa.parse_caption(prefix, strict=False)  # every later slot is missing from it
        assert all(parsed[later] is None for later in SLOTS[SLOTS.index(slot) + 1 :])
        prefixes.add(prefix)
    # "front" and "front left" (and every other pair) are told apart: no prefix is the start of another
    assert not any(a != b and b.startswith(a) for a in prefixes for b in prefixes)


def test_caption_prefix_of_an_unknown_slot_is_named():
    with pytest.raises(qa.QAError, match="unknown slot 'colour'"):
        qa.caption_prefix(BASE, "colour")
