"""``vlm``: the paper's route, a vision-language model prompted per task, post-processed to labels.

The model is loaded from a local folder (a Hugging Face snapshot: ``config.json``, weights and the
processor's files) through ``transformers`` classes named in the config (default
``Qwen2_5_VLForConditionalGeneration`` + ``AutoProcessor``; the paper used Qwen2.5-VL-72B). Nothing
is downloaded: a folder without ``config.json`` is an error naming the path and the model id.

Per frame and task: the prompt is the task's question (``conf/benchmark/orc2p.yaml``) plus the
allowed words of each of its slots and the answer template; greedy decoding; the answer is read with
the Q&A parser (``qa.parse_answer``, lenient), and any slot it leaves open with the keyword tables of
``scene_text`` (``keywords.pick``). Unmapped slots are counted; ``on_unmapped`` decides as in
``scene_text`` (skip the frame, or take ``scene_text.DEFAULTS``). The raw answers of the last frame
are kept in ``last_answers`` (task -> text).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from wild_drive.batch import TASKS
from wild_drive.data.annotators.base import SCENE_SLOTS, AnnotationFailure, Annotator, check_labels
from wild_drive.data.annotators.keywords import pick
from wild_drive.data.annotators.scene_text import DEFAULTS
from wild_drive.registry import register

_FALLBACK_TEMPLATE = (
    "<|im_start|>user\n<|vision_start|><|image_pad|><|vision_end|>{prompt}<|im_end|>\n<|im_start|>assistant\n"
)


def task_prompt(task: str) -> str:
    from wild_drive.build import qa

    spec = qa.default_spec()
    options = "; ".join(
        f"{slot}: one of {', '.join(v.replace('_', ' ') for v in spec.vocab[slot])}" for slot in spec.task_slots(task)
    )
    return f"{qa.question(task, spec)} Answer with exactly one word per field ({options}), in the form: {spec.answers[task]}"


def postprocess(answers: dict[str, str]) -> dict[str, str | None]:
    """Task -> raw answer text  ->  slot -> value (None where nothing could be read)."""
    from wild_drive.build import qa

    labels: dict[str, str | None] = {}
    for task, text in answers.items():
        parsed = qa.parse_answer(task, text, strict=False)
        for slot, value in parsed.items():
            labels[slot] = value if value is not None else pick(slot, text)
    if labels.get("obstacle") == "none":
        labels["obstacle_direction"] = labels["obstacle_distance"] = "none"
    return labels


@register("annotator", "vlm")
class VLMAnnotator(Annotator):
    def __init__(
        self,
        *,
        model_path: str,
        model_id: str = "Qwen/Qwen2.5-VL-72B-Instruct",
        model_class: str = "Qwen2_5_VLForConditionalGeneration",
        processor_class: str = "AutoProcessor",
        max_new_tokens: int = 32,
        image_size: tuple[int, int] | None = (640, 360),
        device: str = "cpu",
        dtype: str = "auto",
        on_unmapped: str = "skip",
    ) -> None:
        super().__init__()
        import transformers

        folder = Path(model_path).expanduser()
        if not (folder / "config.json").is_file():
            raise FileNotFoundError(
                f"vlm annotator: no model at {folder} (expected a local snapshot of {model_id!r} with config.json; "
                "weights are never downloaded: fetch them elsewhere and point model_path at the folder)"
            )
        if on_unmapped not in ("skip", "default"):
            raise ValueError(f"vlm annotator: on_unmapped must be 'skip' or 'default', got {on_unmapped!r}")
        self.model = getattr(transformers, model_class).from_pretrained(folder, dtype=dtype).to(device).eval()
        self.processor = getattr(transformers, processor_class).from_pretrained(folder)
        self.max_new_tokens = max_new_tokens
        self.image_size = tuple(image_size) if image_size else None
        self.on_unmapped = on_unmapped
        self.last_answers: dict[str, str] = {}

    def _prompt_text(self, prompt: str) -> str:
        if getattr(self.processor, "chat_template", None):
            messages = [{"role": "user", "content": [{"type": "image"}, {"type": "text", "text": prompt}]}]
            return self.processor.apply_chat_template(messages, add_generation_prompt=True)
        return _FALLBACK_TEMPLATE.format(prompt=prompt)

    def ask(self, image: Any, prompt: str) -> str:
        import torch

        inputs = self.processor(text=[self._prompt_text(prompt)], images=[image], return_tensors="pt").to(
            self.model.device
        )
        with torch.no_grad():
            out = self.model.generate(**inputs, max_new_tokens=self.max_new_tokens, do_sample=False)
        return self.processor.batch_decode(out[:, inputs["input_ids"].shape[1] :], skip_special_tokens=True)[0].strip()

    def annotate(self, frame: Any) -> dict[str, str]:
        from PIL import Image

        image = Image.fromarray(frame.image())
        if self.image_size:
            image = image.resize(self.image_size)
        self.last_answers = {task: self.ask(image, task_prompt(task)) for task in TASKS}
        parsed = postprocess(self.last_answers)
        missing = [slot for slot in SCENE_SLOTS if parsed.get(slot) is None]
        self.unmapped.update(missing)
        if missing and self.on_unmapped == "skip":
            raise AnnotationFailure(
                f"{frame}: the VLM's answers do not give {missing}: {self.last_answers}", reason=f"vlm: no {missing[0]}"
            )
        out = check_labels({slot: parsed.get(slot) or DEFAULTS[slot] for slot in SCENE_SLOTS}, f"vlm {frame}")
        if parsed.get("action"):
            out["action"] = parsed["action"]
        return out
