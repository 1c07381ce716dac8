"""The data set's label scheme: contents, styles (one unified vocabulary over both parts), clip names.

Styles are mapped onto one vocabulary (:data:`STYLE_SYNONYMS`: old -> elderly, tired -> exhausted,
childish -> youthful, masculinity -> masculine); the raw label is kept on every :class:`Clip`.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Mapping

DATASETS: tuple[str, ...] = ("dataset-1", "dataset-2")

class LabelError(ValueError):
    """An unknown content/style label or a file name outside the label scheme."""


RAW_STYLES: Mapping[str, tuple[str, ...]] = {
    "dataset-1": ("active", "angry", "childish", "chimpira", "feminine", "giant", "happy", "masculinity",
                  "musical", "normal", "not-confident", "old", "proud", "sad", "tired"),
    "dataset-2": ("active", "elderly", "exhausted", "feminine", "masculine", "normal", "youthful"),
}
RAW_CONTENTS: Mapping[str, tuple[str, ...]] = {
    "dataset-1": ("walk", "run", "dash", "walk-back", "walk-left", "walk-right", "bow", "bye", "byebye", "guide",
                  "call", "punch", "slash", "kick", "respond", "dance-short", "dance-long"),
    "dataset-2": ("walk", "walk-turn-left", "walk-turn-right", "run", "wave-both-hands", "raise-up-both-hands",
                  "wave-left-hand", "wave-right-hand", "raise-up-left-hand", "raise-up-right-hand"),
}
#: dataset-1 synonyms -> the unified (dataset-2) name; every other raw style keeps its name.
STYLE_SYNONYMS: Mapping[str, Mapping[str, str]] = {
    "dataset-1": {"old": "elderly", "tired": "exhausted", "childish": "youthful", "masculinity": "masculine"},
    "dataset-2": {},
}
#: Unified style vocabulary (index = class id of the style heads / labels).
STYLES: tuple[str, ...] = tuple(sorted({STYLE_SYNONYMS[d].get(s, s) for d in DATASETS for s in RAW_STYLES[d]}))
#: Unified content vocabulary (raw names; "walk" and "run" are shared by both parts).
CONTENTS: tuple[str, ...] = tuple(sorted({c for d in DATASETS for c in RAW_CONTENTS[d]}))
STYLE_INDEX: dict[str, int] = {s: i for i, s in enumerate(STYLES)}
CONTENT_INDEX: dict[str, int] = {c: i for i, c in enumerate(CONTENTS)}


def unify_style(raw: str, dataset: str) -> str:
    """Raw style label of ``dataset`` -> unified style name (raises :class:`LabelError`)."""
    if dataset not in RAW_STYLES:
        raise LabelError(f"unknown data set {dataset!r}; known: {list(RAW_STYLES)}")
    if raw not in RAW_STYLES[dataset]:
        raise LabelError(f"unknown style {raw!r} for {dataset}; known: {list(RAW_STYLES[dataset])}")
    return STYLE_SYNONYMS[dataset].get(raw, raw)


def style_id(name: str) -> int:
    """Unified style name (or a raw synonym such as 'old') -> class id."""
    for d in DATASETS:
        name = STYLE_SYNONYMS[d].get(name, name)
    if name not in STYLE_INDEX:
        raise LabelError(f"unknown style {name!r}; known: {list(STYLES)}")
    return STYLE_INDEX[name]


def content_id(name: str) -> int:
    if name not in CONTENT_INDEX:
        raise LabelError(f"unknown content {name!r}; known: {list(CONTENTS)}")
    return CONTENT_INDEX[name]


@dataclass(frozen=True)
class Clip:
    """One BVH take with its labels."""

    key: str  # file stem, unique, e.g. dataset-2_walk_normal_001
    path: Path
    dataset: str
    content: str
    style: str  # unified
    raw_style: str
    take: int
    frames: int  # at the source rate (manifest), -1 if unknown
    fps: float

    @property
    def style_id(self) -> int:
        return STYLE_INDEX[self.style]

    @property
    def content_id(self) -> int:
        return CONTENT_INDEX[self.content]

    @property
    def group(self) -> tuple[str, str, str]:
        """(data set, content, raw style): the takes of one group are repetitions of one action."""
        return (self.dataset, self.content, self.raw_style)


def parse_clip_name(name: str) -> tuple[str, str, str, int]:
    """``dataset-2_walk_normal_001[.bvh]`` -> (dataset, content, raw style, take). Validates labels."""
    stem = Path(name).name
    if stem.endswith(".bvh"):
        stem = stem[:-4]
    parts = stem.split("_")
    if len(parts) != 4 or not parts[3].isdigit():
        raise LabelError(f"{name}: not in the label scheme dataset-{{1|2}}_{{content}}_{{style}}_{{take:03d}}")
    dataset, content, style, take = parts
    if dataset not in RAW_CONTENTS:
        raise LabelError(f"{name}: unknown data set {dataset!r}")
    if content not in RAW_CONTENTS[dataset]:
        raise LabelError(f"{name}: unknown content {content!r} for {dataset}")
    unify_style(style, dataset)  # raises on unknown style
    return dataset, content, style, int(take)


