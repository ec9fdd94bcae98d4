"""Object phrases from a manipulation instruction: "put the carrot on the plate" -> ["carrot", "plate"].

A small deterministic parser, not a language model: the instruction is cut at relation words ("on", "into",
"and", ...) and punctuation, and each piece loses its leading verbs, particles and articles. What is left are
the noun phrases Grounding-DINO is prompted with. Instructions it gets wrong are what
``--policy.sdn.masking.phrases`` is for.
"""

from __future__ import annotations

import re

SEPARATORS = frozenset(
    {
        "and",
        "then",
        "on",
        "onto",
        "in",
        "into",
        "inside",
        "to",
        "from",
        "with",
        "under",
        "over",
        "above",
        "below",
        "beside",
        "behind",
        "near",
        "next",
        "at",
        "towards",
        "toward",
        "through",
        "between",
        "off",
        "out",
    }
)
"""Words between two object phrases; the instruction is cut there."""

LEADING = frozenset(
    {
        # verbs of manipulation
        "put",
        "place",
        "pick",
        "move",
        "push",
        "pull",
        "insert",
        "transfer",
        "grab",
        "grasp",
        "take",
        "open",
        "close",
        "stack",
        "lift",
        "drop",
        "set",
        "turn",
        "rotate",
        "slide",
        "hand",
        "give",
        "bring",
        "fold",
        "pour",
        "wipe",
        "press",
        "hang",
        "flip",
        "throw",
        "carry",
        "get",
        "fetch",
        "store",
        "remove",
        "touch",
        "reach",
        "hold",
        "poke",
        "knock",
        "sweep",
        "unfold",
        "cover",
        "uncover",
        "fill",
        "empty",
        "wash",
        "clean",
        "go",
        # particles, articles, pronouns, fillers
        "up",
        "down",
        "back",
        "away",
        "the",
        "a",
        "an",
        "this",
        "that",
        "these",
        "those",
        "it",
        "them",
        "please",
        "now",
        "its",
        "their",
        "of",
    }
)
"""Words dropped from the start of a piece until a content word appears."""

LOCATIONS = frozenset(
    {
        "front",
        "top",
        "bottom",
        "side",
        "middle",
        "center",
        "centre",
        "edge",
        "corner",
        "left",
        "right",
        "back",
        "rear",
        "end",
    }
)
"""Nouns of place dropped together with a following "of": "in front of the bowl" -> "bowl"."""

ANYWHERE = frozenset({"the", "a", "an", "it", "them", "please"})
"""Words that never belong to an object phrase."""


def parse_phrases(instruction: str) -> list[str]:
    """The object phrases of ``instruction``, in order of appearance, without duplicates.

    Raises ValueError when none is left, since masking then has nothing to look for.
    """
    words = re.findall(r"[a-z0-9][a-z0-9\-']*|[,;:.!?]", instruction.lower().replace("_", " "))
    pieces: list[list[str]] = [[]]
    for word in words:
        if word in SEPARATORS or not word[0].isalnum():
            pieces.append([])
        else:
            pieces[-1].append(word)
    phrases: list[str] = []
    for piece in pieces:
        start = 0
        while start < len(piece):
            if piece[start] in LEADING:
                start += 1
            elif piece[start] in LOCATIONS and piece[start + 1 : start + 2] == ["of"]:
                start += 2
            else:
                break
        phrase = " ".join(word for word in piece[start:] if word not in ANYWHERE)
        if phrase and phrase not in phrases:
            phrases.append(phrase)
    if not phrases:
        raise ValueError(
            f"no object phrase found in the instruction {instruction!r}; name the objects with "
            "--policy.sdn.masking.phrases"
        )
    return phrases
