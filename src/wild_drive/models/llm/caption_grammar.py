"""The OR-C2P caption as a token automaton: forced template text, one trie per slot over its tokenised values.

The caption template (``conf/benchmark/orc2p.yaml``) is a run of literals and slots,
``"Weather:" {weather} ", illumination:" {illumination} ". Drivable area:" ...  "." <|im_end|>``. Each slot's
values are tokenised with the space before them (``" front left"``), as a byte-level BPE splits them inside the whole
caption; :class:`CaptionGrammar` checks that splitting, so its token sequences are exactly the training targets.

A decoder asks :meth:`CaptionGrammar.options` at a *decision*: the tokens that may come next (a trie node's children,
and the next literal's first token where a value may end there). :meth:`CaptionGrammar.advance` consumes the chosen
token and returns the tokens that are then forced (the rest of a literal, a value's only continuation) up to the next
decision. Every path ends in a caption that :func:`wild_drive.build.qa.parse_caption` reads.
"""

from __future__ import annotations

import string
from dataclasses import dataclass, field
from typing import Any

from wild_drive.batch import TASKS

DONE = -1  # ``State.slot`` once the closing literal (and the end-of-turn token) is consumed


@dataclass(frozen=True)
class State:
    slot: int  # index into ``CaptionGrammar.slots``; DONE at the end
    prefix: tuple[int, ...] = ()  # the value tokens of that slot decoded so far (a trie node)


@dataclass
class SlotTrie:
    """The tokenised values of one slot as a prefix table: node (token prefix) -> children, value ending there."""

    slot: str
    children: dict[tuple[int, ...], tuple[int, ...]] = field(default_factory=dict)
    ends: dict[tuple[int, ...], str] = field(default_factory=dict)

    @classmethod
    def build(cls, slot: str, values: dict[str, list[int]]) -> "SlotTrie":
        trie = cls(slot)
        seen: dict[tuple[int, ...], set[int]] = {}
        for value, tokens in values.items():
            path = tuple(tokens)
            if path in trie.ends:
                raise ValueError(f"caption grammar: {slot} values {trie.ends[path]!r} and {value!r} tokenise alike")
            trie.ends[path] = value
            for i in range(len(path)):
                seen.setdefault(path[:i], set()).add(path[i])
        trie.children = {node: tuple(sorted(tokens)) for node, tokens in seen.items()}
        return trie


class CaptionGrammar:
    """Token automaton of the caption template for one tokenizer (``spec``: the Q&A spec, default OR-C2P's)."""

    def __init__(self, tokenizer: Any, end_token_id: int, spec: Any = None) -> None:
        from wild_drive.build.qa import default_spec

        self.spec = spec or default_spec()
        self.tokenizer = tokenizer
        template = self.spec.separator.join(self.spec.answers[t] for t in TASKS)
        literals, slots = [], []
        for literal, name, _, _ in string.Formatter().parse(template):
            literals.append(literal)
            if name:
                slots.append(name)
        if len(literals) == len(slots):
            literals.append("")
        # the space before a value belongs to the value's first word (byte-level BPE pre-tokenisation)
        self.value_lead = [literals[i][len(literals[i].rstrip()) :] for i in range(len(slots))]
        self.literal_text = [literals[0].rstrip()] + [
            literals[i].rstrip() if i < len(slots) else literals[i] for i in range(1, len(literals))
        ]
        self.slots: tuple[str, ...] = tuple(slots)
        encode = lambda text: tokenizer.encode(text, add_special_tokens=False) if text else []  # noqa: E731
        self.literals: list[list[int]] = [encode(text) for text in self.literal_text]
        self.literals[-1] = self.literals[-1] + [int(end_token_id)]
        if any(not lit for lit in self.literals):
            raise ValueError(
                "caption grammar: every slot must be preceded and followed by literal text (a value's end is read "
                f"from the literal's first token); template {template!r}"
            )
        self.tries = [
            SlotTrie.build(slot, {v: encode(self.spell(i, v)) for v in self.spec.vocab[slot]})
            for i, slot in enumerate(self.slots)
        ]
        for i, trie in enumerate(self.tries):
            closing = self.literals[i + 1][0]
            if any(closing in kids for kids in trie.children.values()):
                raise ValueError(
                    f"caption grammar: the token after slot {trie.slot!r} also continues one of its values"
                )
        self._check_tokenisation()

    def spell(self, slot_index: int, value: str) -> str:
        return self.value_lead[slot_index] + value.replace("_", self.spec.underscore_as)

    def _check_tokenisation(self) -> None:
        """Each value, in a whole rendered caption, must tokenise as the concatenation of the grammar's pieces."""
        from wild_drive.build.qa import render_caption

        base = {slot: self.spec.vocab[slot][0] for slot in self.slots}
        for i, slot in enumerate(self.slots):
            for value in self.spec.vocab[slot]:
                labels = {**base, slot: value}
                whole = self.tokenizer.encode(render_caption(labels, self.spec), add_special_tokens=False)
                pieces = self.tokens(labels)[:-1]  # without the end-of-turn token
                if whole != pieces:
                    raise ValueError(
                        f"caption grammar: {slot}={value!r} does not tokenise apart from the template "
                        "text around it; structured decoding would not follow the training targets"
                    )

    # ------------------------------------------------------------------ the automaton
    def start(self) -> tuple[list[int], State]:
        """The tokens forced before the first decision, and the state at it."""
        forced, state, _ = self._run_forced(list(self.literals[0]), State(0), {})
        return forced, state

    def options(self, state: State) -> tuple[int, ...]:
        """The tokens that may come next at ``state`` (a decision has two or more)."""
        trie = self.tries[state.slot]
        kids = trie.children.get(state.prefix, ())
        return kids + ((self.literals[state.slot + 1][0],) if state.prefix in trie.ends else ())

    def advance(self, state: State, token: int) -> tuple[list[int], State, dict[str, str]]:
        """Consume ``token`` at ``state``: the tokens forced after it, the next decision's state (or DONE) and the
        slot values completed on the way."""
        completed: dict[str, str] = {}
        return self._run_forced(*self._step(state, token, completed), completed)

    def _step(self, state: State, token: int, completed: dict[str, str]) -> tuple[list[int], State]:
        trie = self.tries[state.slot]
        if token in trie.children.get(state.prefix, ()):
            return [], State(state.slot, state.prefix + (token,))
        if state.prefix in trie.ends and token == self.literals[state.slot + 1][0]:
            completed[trie.slot] = trie.ends[state.prefix]
            following = State(state.slot + 1) if state.slot + 1 < len(self.slots) else State(DONE)
            return list(self.literals[state.slot + 1][1:]), following
        raise ValueError(f"caption grammar: token {token} is not allowed at {state} (options {self.options(state)})")

    def _run_forced(self, forced: list[int], state: State, completed: dict[str, str]):
        """Extend ``forced`` through every state with a single option."""
        while state.slot != DONE and len(options := self.options(state)) == 1:
            tail, state = self._step(state, options[0], completed)
            forced = forced + [options[0]] + tail
        return forced, state, completed

    def walk(self, labels: dict[str, str], state: State | None = None) -> tuple[list[int], list[tuple[int, State]]]:
        """The caption of ``labels`` as tokens (end-of-turn included) and its decisions: (index of the decided token
        in those tokens, the state it was decided at). From ``state`` (a decision): the tokens from there on."""
        tokens, state = self.start() if state is None else ([], state)
        decisions: list[tuple[int, State]] = []
        while state.slot != DONE:
            slot = self.slots[state.slot]
            target = self.tokenizer.encode(self.spell(state.slot, labels[slot]), add_special_tokens=False)
            if list(target[: len(state.prefix)]) != list(state.prefix):
                raise ValueError(f"caption grammar: {slot}={labels[slot]!r} left its trie")
            token = target[len(state.prefix)] if len(target) > len(state.prefix) else self.literals[state.slot + 1][0]
            decisions.append((len(tokens), state))
            more, state, _ = self.advance(state, token)
            tokens = tokens + [token] + more
        return tokens, decisions

    def tokens(self, labels: dict[str, str]) -> list[int]:
        return self.walk(labels)[0]
