"""Plain-language text of action keys for participants (``PICK ham storage`` → "Pick ...")."""

from __future__ import annotations

_PLACES = {
    "storage": "from the storage shelf",
    "workspace": "from the shared workspace",
}
_TARGETS = {
    "workspace": "into the shared workspace",
    "sandwich": "onto the sandwich",
    "pizza": "onto the pizza",
}


def item_text(item: str) -> str:
    """``bread_slice`` → "bread slice", ``cheese3`` → "cheese 3"."""
    name = item.replace("_", " ")
    stem = name.rstrip("0123456789")
    return f"{stem} {name[len(stem):]}" if stem != name else name


def action_text(key: str) -> str:
    """A sentence for one action key; unknown shapes fall back to the key itself."""
    parts = key.split()
    if parts == ["WAIT"]:
        return "Wait (do nothing this step)"
    if len(parts) != 3:
        return key
    verb, item, place = parts
    thing = item_text(item)
    if verb == "PICK":
        return f"Pick up the {thing} {_PLACES.get(place, 'from ' + item_text(place))}"
    if verb == "PUT":
        return f"Put the {thing} {_TARGETS.get(place, 'on ' + item_text(place))}"
    if verb == "PLACE":
        target = _TARGETS.get(place, f"into the {item_text(place)} bin")
        return f"Place the {thing} {target}"
    return key


def action_entry(key: str) -> dict[str, str]:
    """The ``{"key", "text"}`` pair page contexts carry."""
    return {"key": key, "text": action_text(key)}
