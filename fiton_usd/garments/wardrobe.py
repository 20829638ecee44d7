"""A wardrobe: which garments of a look can be worn together, what each is fitted over, in which order.

A look holds any number of garments per slot; each slot is a variant set, so at
most one garment of a slot is worn at a time. Two garments can be worn together
(:func:`compatible`) unless they fill the same slot, or one is ``full`` (a dress)
and the other a ``top`` or a ``bottom``.

Layering by the envelope of the inner options: every garment is fitted over
*all* the garments it can be worn with that lie beneath it (:func:`beneath`):
those of a lower ``layer``, and within a layer those of a slot that goes on
first (bottoms before tops, so a shirt hangs over the trousers). A jacket is
thus fitted outside the t-shirt, the long sleeve, the trousers, the skirt and
the dress at once, and stays outside whichever of them the variants select:
every combination composes cleanly in the stage itself, with one fitted mesh per
garment. The price is ease: where one inner option is bulkier (a skirt's flare
under a jacket's hem) the outer garment keeps that room over the slimmer ones
too. Nested variants (one fit of the jacket per inner choice) would avoid it at
the cost of a fit per combination; ``tools/eval_wardrobe.py`` measures both the
clean composition and the ease the envelope adds.

``feet`` (shoes) neither goes under nor over anything: trousers are not fitted
over shoes, so a barefoot avatar's trousers do not flare at the ankles.
"""

from __future__ import annotations

import itertools
from collections.abc import Mapping, Sequence

from ..errors import InputError
from ._types import SLOTS, GarmentInfo

__all__ = ["compatible", "beneath", "fitting_order", "default_outfit", "combinations", "SLOT_ORDER",
           "NO_GARMENT", "EXCLUDED_BY_FULL"]

#: The variant of each slot that wears nothing.
NO_GARMENT = "none"
#: Slots a ``full`` garment is worn instead of.
EXCLUDED_BY_FULL = ("top", "bottom")
#: Order of the slots within one layer: each is fitted over compatible garments of the slots before it.
SLOT_ORDER = ("bottom", "full", "top", "outer")
#: Slots that neither go under nor over another.
_APART = ("feet",)


def compatible(a: GarmentInfo, b: GarmentInfo) -> bool:
    """Whether ``a`` and ``b`` can be worn together (different slots, and not a dress with a top or bottom)."""
    if a.slot == b.slot:
        return False
    pair = {a.slot, b.slot}
    return not ("full" in pair and pair & set(EXCLUDED_BY_FULL))


def _rank(info: GarmentInfo) -> tuple[int, int]:
    return info.layer, SLOT_ORDER.index(info.slot)


def beneath(info: GarmentInfo, others: Sequence[GarmentInfo]) -> list[GarmentInfo]:
    """The garments of ``others`` that ``info`` is fitted over: compatible with it and beneath it.

    Beneath: a lower ``layer``, or the same layer and a slot earlier in :data:`SLOT_ORDER`.
    Shoes (``feet``) are never beneath nor above anything.
    """
    if info.slot in _APART:
        return []
    return [o for o in others if o.id != info.id and o.slot not in _APART and compatible(info, o)
            and _rank(o) < _rank(info)]


def fitting_order(infos: Sequence[GarmentInfo]) -> list[GarmentInfo]:
    """``infos`` in the order they are fitted: every garment after all those it goes over (stable)."""
    def key(i: int) -> tuple:
        info = infos[i]
        return (1, 0, 0, i) if info.slot in _APART else (0, *_rank(info), i)

    return [infos[i] for i in sorted(range(len(infos)), key=key)]


def _check(infos: Sequence[GarmentInfo]) -> None:
    for info in infos:
        if info.slot not in SLOTS:
            raise InputError(f"garment {info.id!r}: slot {info.slot!r} is not one of {', '.join(SLOTS)}")


def default_outfit(infos: Sequence[GarmentInfo], chosen: Mapping[str, str] | None = None) -> dict[str, str]:
    """The look's default selection: slot → garment id (``none`` for a slot left bare).

    ``chosen`` (slot → id or ``none``) wins where given. Elsewhere each slot wears its
    first garment, except that ``full`` stays ``none`` while a top or a bottom is worn
    (a dress would hide them), and a top or bottom stays ``none`` under a chosen dress.

    Raises:
        InputError: ``chosen`` names a slot the look has no garment for, or a garment not of that slot.
    """
    _check(infos)
    by_slot: dict[str, list[str]] = {}
    for info in infos:
        by_slot.setdefault(info.slot, []).append(info.id)
    chosen = dict(chosen or {})
    for slot, gid in chosen.items():
        if slot not in by_slot:
            raise InputError(f"default {slot}={gid}: the look has no {slot!r} garment; its slots are "
                             f"{', '.join(by_slot) or 'none'}")
        if gid != NO_GARMENT and gid not in by_slot[slot]:
            raise InputError(f"default {slot}={gid}: {gid!r} is not a {slot} garment of the look; choose one of "
                             f"{', '.join([*by_slot[slot], NO_GARMENT])}")
    outfit = {slot: chosen.get(slot, ids[0]) for slot, ids in by_slot.items()}
    dress_chosen = chosen.get("full", NO_GARMENT) != NO_GARMENT
    if "full" in outfit and "full" not in chosen and any(
            outfit.get(s, NO_GARMENT) != NO_GARMENT for s in EXCLUDED_BY_FULL):
        outfit["full"] = NO_GARMENT
    if dress_chosen:
        for slot in EXCLUDED_BY_FULL:
            if slot in outfit and slot not in chosen:
                outfit[slot] = NO_GARMENT
    return {slot: outfit[slot] for slot in SLOTS if slot in outfit}


def combinations(variants: Mapping[str, Sequence[str]]) -> list[dict[str, str]]:
    """Every distinct outfit a look's slot variants can show: slot → id (``none`` included).

    A ``full`` garment hides ``top`` and ``bottom``, so those are ``none`` beside it; outfits
    that would show the same garments are listed once.
    """
    slots = list(variants)
    seen, out = set(), []
    for values in itertools.product(*(list(variants[s]) for s in slots)):
        selection = dict(zip(slots, values, strict=True))
        if selection.get("full", NO_GARMENT) != NO_GARMENT:
            selection = {s: (NO_GARMENT if s in EXCLUDED_BY_FULL else v) for s, v in selection.items()}
        key = tuple(sorted(selection.items()))
        if key not in seen:
            seen.add(key)
            out.append(selection)
    return out
