"""The OR-C2P chat prompt: system text, instruction, a span for the bridge tokens, the five questions.

``layout`` orders the user turn: ``paper`` puts the bridge-token span between the instruction and the questions (the
paper's order); ``text_first`` puts the questions first and the span last, so the whole text prompt is one fixed prefix
of every sample (its KV cache is computed once) and only the span's closing and the assistant turn's header follow the
bridge tokens.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

from wild_drive.batch import TASKS

DEFAULT_SYSTEM_PROMPT = (
    "You are the driving assistant of an off-road vehicle. You read camera and LiDAR scene tokens "
    "and answer in the fixed structured format."
)
DEFAULT_INSTRUCTION = "Scene tokens from the camera and the LiDAR:"
# One question per OR-C2P task, in TASKS order (weather, drivable, terrain, obstacle, suggestion).
DEFAULT_QUESTIONS: tuple[str, ...] = (
    "What are the weather and the illumination?",
    "Is the drivable area clear, and where is the free space?",
    "What is the terrain ahead, and how hard is it to traverse?",
    "Which obstacle affects the vehicle, in which direction and at what distance?",
    "What should the vehicle do next?",
)
# The span that the bridge tokens replace; Qwen2.5's vision markers frame it, as in Qwen2-VL.
SCENE_OPEN, SCENE_SLOT, SCENE_CLOSE = "<|vision_start|>", "<|image_pad|>", "<|vision_end|>"
PLAN_TOKEN = "<|plan|>"
END_OF_TURN = "<|im_end|>"
# llm.prompt_layout -> the user turn's order of instruction, scene span and numbered questions
USER_TURNS = {
    "paper": "{instruction}\n{scene}\n{questions}",
    "text_first": "{questions}\n{instruction}\n{scene}",
}
PROMPT_LAYOUTS = tuple(USER_TURNS)


def question_list(questions: Sequence[str] | Mapping[str, str] | None) -> tuple[str, ...]:
    """The questions in task order: a list as given, or ``conf/benchmark/orc2p.yaml``'s task -> question map."""
    if questions is None:
        return DEFAULT_QUESTIONS
    if isinstance(questions, Mapping):
        missing = [task for task in TASKS if task not in questions]
        if missing:
            raise ValueError(f"llm.questions: the mapping lacks the tasks {missing} (keys: {sorted(questions)})")
        return tuple(str(questions[task]) for task in TASKS)
    if isinstance(questions, str):
        raise ValueError("llm.questions must be a list of strings or a task -> question mapping, not one string")
    return tuple(str(q) for q in questions)


def user_message(instruction: str, questions: Sequence[str], layout: str = "paper") -> str:
    """The user turn: ``paper`` instruction, scene span, questions; ``text_first`` questions, instruction, span."""
    if layout not in USER_TURNS:
        raise ValueError(f"llm.prompt_layout must be one of {PROMPT_LAYOUTS}, got {layout!r}")
    numbered = "\n".join(f"{i + 1}. {q}" for i, q in enumerate(questions))
    scene = f"{SCENE_OPEN}{SCENE_SLOT}{SCENE_CLOSE}"
    return USER_TURNS[layout].format(instruction=instruction, scene=scene, questions=numbered)


def prompt_token_ids(
    tokenizer: Any, *, system_prompt: str, instruction: str, questions: Sequence[str], layout: str = "paper"
) -> tuple[list[int], list[int]]:
    """Token ids of the chat prompt before and after the bridge-token span (the span's slot excluded).

    ``after`` ends with the assistant turn's header, so the answer follows it directly; with ``layout="text_first"``
    it is only that header and the span's closing marker.
    """
    if not questions:
        raise ValueError("the LLM prompt needs at least one question")
    messages = [
        {"role": "system", "content": system_prompt},
        {"role": "user", "content": user_message(instruction, questions, layout)},
    ]
    text = tokenizer.apply_chat_template(messages, tokenize=False, add_generation_prompt=True)
    head, slot, tail = text.partition(SCENE_SLOT)
    if not slot or SCENE_SLOT in tail:
        raise ValueError(f"the prompt must hold {SCENE_SLOT} exactly once (found in the instruction or questions?)")
    # The slot sits between two special tokens, so encoding the halves apart equals encoding the whole.
    return (
        tokenizer.encode(head, add_special_tokens=False),
        tokenizer.encode(tail, add_special_tokens=False),
    )
