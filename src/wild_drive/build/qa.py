"""The five OR-C2P Q&A tasks: render canonical labels as text and parse text back (exact inverse).

Templates and vocabularies come from ``conf/benchmark/orc2p.yaml`` (``questions``, ``answers``,
``vocab``). ``render_caption(labels)`` writes the five answers in ``TASKS`` order;
``parse_caption(text)`` returns the same labels. A value outside its vocabulary, on either side,
raises :class:`QAError` naming the field; ``strict=False`` parsing instead yields ``None`` for a
field it cannot read (what an evaluator of free LLM output wants).
"""

from __future__ import annotations

import re
import string
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path
from typing import Mapping

from wild_drive.batch import SLOTS, TASKS


class QAError(ValueError):
    """Text or labels that do not fit the Q&A templates; ``field`` names the slot or task at fault."""

    def __init__(self, message: str, *, field: str) -> None:
        super().__init__(message)
        self.field = field


@dataclass(frozen=True)
class QASpec:
    vocab: dict[str, tuple[str, ...]]
    questions: dict[str, str]
    answers: dict[str, str]
    separator: str = " "
    underscore_as: str = " "

    def __post_init__(self) -> None:
        for table in ("questions", "answers"):
            missing = [t for t in TASKS if t not in getattr(self, table)]
            if missing:
                raise QAError(f"Q&A spec: {table} has no template for tasks {missing}", field=missing[0])
        seen: list[str] = []
        for task in TASKS:
            for slot in template_slots(self.answers[task]):
                if slot not in self.vocab:
                    raise QAError(f"answer template of task {task!r} names unknown slot {slot!r}", field=slot)
                seen.append(slot)
        if sorted(seen) != sorted(SLOTS):
            raise QAError(
                f"answer templates must name every slot of {SLOTS} exactly once, they name {seen}", field="answers"
            )

    def task_slots(self, task: str) -> tuple[str, ...]:
        return template_slots(self.answers[task])

    def to_dict(self) -> dict:
        return {
            "questions": dict(self.questions),
            "answers": dict(self.answers),
            "caption_separator": self.separator,
            "underscore_as": self.underscore_as,
        }


def template_slots(template: str) -> tuple[str, ...]:
    return tuple(name for _, name, _, _ in string.Formatter().parse(template) if name)


def load_spec(path: str | Path | None = None) -> QASpec:
    """The spec in ``path`` (default: the package's ``conf/benchmark/orc2p.yaml``)."""
    from omegaconf import OmegaConf

    if path is None:
        from wild_drive.config import config_dir

        path = Path(config_dir()) / "benchmark" / "orc2p.yaml"
    raw = OmegaConf.to_container(OmegaConf.load(path), resolve=True)
    for key in ("vocab", "questions", "answers"):
        if key not in raw:
            raise QAError(f"{path}: no {key!r} section", field=key)
    return QASpec(
        vocab={k: tuple(v) for k, v in raw["vocab"].items()},
        questions=dict(raw["questions"]),
        answers=dict(raw["answers"]),
        separator=str(raw.get("caption_separator", " ")),
        underscore_as=str(raw.get("underscore_as", " ")),
    )


@lru_cache(maxsize=1)
def default_spec() -> QASpec:
    return load_spec()


def question(task: str, spec: QASpec | None = None) -> str:
    spec = spec or default_spec()
    if task not in spec.questions:
        raise QAError(f"unknown task {task!r}; tasks are {TASKS}", field=task)
    return spec.questions[task]


def _answer_values(task: str, labels: Mapping[str, str], spec: QASpec) -> dict[str, str]:
    """The spelled-out values of ``task``'s slots (checked against the vocabulary)."""
    values = {}
    for slot in spec.task_slots(task):
        if slot not in labels:
            raise QAError(f"labels have no {slot!r} (needed by task {task!r})", field=slot)
        value = labels[slot]
        if value not in spec.vocab[slot]:
            raise QAError(f"{slot}: {value!r} is not in its vocabulary {spec.vocab[slot]}", field=slot)
        values[slot] = value.replace("_", spec.underscore_as)
    return values


def render_answer(task: str, labels: Mapping[str, str], spec: QASpec | None = None) -> str:
    spec = spec or default_spec()
    return spec.answers[task].format(**_answer_values(task, labels, spec))


def render_caption(labels: Mapping[str, str], spec: QASpec | None = None) -> str:
    spec = spec or default_spec()
    return spec.separator.join(render_answer(task, labels, spec) for task in TASKS)


def caption_prefix(labels: Mapping[str, str], slot: str, spec: QASpec | None = None) -> str:
    """The start of ``render_caption(labels)`` up to and including ``slot``'s value and the punctuation that closes
    it (so "front" and "front left" are told apart): what a causal LM has read when it has written that slot
    (teacher-forced slot reading, ``benchmarks/diagnostics/caption_reading.py``)."""
    spec = spec or default_spec()
    task = next((t for t in TASKS if slot in spec.task_slots(t)), None)
    if task is None:
        raise QAError(f"unknown slot {slot!r}; slots are {SLOTS}", field=slot)
    earlier = [render_answer(t, labels, spec) for t in TASKS[: TASKS.index(task)]]
    partial, closing = "", None
    for literal, name, _, _ in string.Formatter().parse(spec.answers[task]):
        if closing is not None:  # the literal after the slot: keep its leading punctuation
            partial += re.match(r"\S*", literal).group(0).replace("{", "{{").replace("}", "}}")
            break
        partial += literal.replace("{", "{{").replace("}", "}}") + (f"{{{name}}}" if name else "")
        closing = "" if name == slot else None
    return spec.separator.join([*earlier, partial.format(**_answer_values(task, labels, spec))])


def canonical(slot: str, text: str, spec: QASpec | None = None) -> str:
    """The vocabulary value ``text`` spells (case, spaces, hyphens, underscores ignored)."""
    spec = spec or default_spec()
    value = re.sub(r"[\s\-_]+", "_", text.strip().lower())
    if value not in spec.vocab[slot]:
        raise QAError(f"{slot}: {text.strip()!r} is not in its vocabulary {spec.vocab[slot]}", field=slot)
    return value


def _pattern(template: str) -> str:
    parts = []
    for literal, name, _, _ in string.Formatter().parse(template):
        parts.append(re.escape(literal).replace(r"\ ", r"\s+"))
        if name:
            parts.append(f"(?P<{name}>.+?)")
    return "".join(parts)


@lru_cache(maxsize=64)
def _compiled(template: str, anchored: bool) -> re.Pattern[str]:
    body = _pattern(template)
    return re.compile(rf"^\s*{body}\s*$" if anchored else body, re.IGNORECASE | re.DOTALL)


def _read(match: re.Match[str], spec: QASpec, strict: bool) -> dict[str, str | None]:
    out: dict[str, str | None] = {}
    for slot, raw in match.groupdict().items():
        try:
            out[slot] = canonical(slot, raw, spec)
        except QAError:
            if strict:
                raise
            out[slot] = None
    return out


def parse_answer(task: str, text: str, spec: QASpec | None = None, *, strict: bool = True) -> dict[str, str | None]:
    spec = spec or default_spec()
    match = _compiled(spec.answers[task], True).match(text) or (
        None if strict else _compiled(spec.answers[task], False).search(text)
    )
    if match is None:
        if strict:
            raise QAError(
                f"answer to task {task!r} does not fit its template {spec.answers[task]!r}: {text!r}", field=task
            )
        return {slot: None for slot in spec.task_slots(task)}
    return _read(match, spec, strict)


def parse_caption(text: str, spec: QASpec | None = None, *, strict: bool = True) -> dict[str, str | None]:
    """Labels (every SLOTS key) read from a caption; strict: the whole text must fit the templates."""
    spec = spec or default_spec()
    whole = _compiled(spec.separator.join(spec.answers[t] for t in TASKS), True).match(text)
    if whole is not None:
        return {slot: v for slot, v in _read(whole, spec, strict).items()}
    if strict:
        for task in TASKS:  # name the first task whose answer cannot be found
            if _compiled(spec.answers[task], False).search(text) is None:
                raise QAError(
                    f"caption has no answer for task {task!r} (template {spec.answers[task]!r}): {text!r}", field=task
                )
        raise QAError(f"caption does not fit the five templates in TASKS order: {text!r}", field="caption")
    labels: dict[str, str | None] = {}
    for task in TASKS:
        labels.update(parse_answer(task, text, spec, strict=False))
    return {slot: labels.get(slot) for slot in SLOTS}
