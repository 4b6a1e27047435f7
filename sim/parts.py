"""Names and ids of the parts that ground-truth segmentation and contacts tell apart."""

from __future__ import annotations

# Ground-truth segmentation ids (uint8 in seg images). Order is part of the data format.
PART_IDS: dict[str, int] = {
    "background": 0,
    "desk": 1,
    "robot": 2,
    "red_block": 3,
    "blue_block": 4,
    "pink_block": 5,
    "drawer_handle": 6,
    "slider_handle": 7,
    "button": 8,
    "switch": 9,
    "led": 10,
    "lightbulb": 11,
    "drawer": 12,
    "slider": 13,
}
PART_NAMES: tuple[str, ...] = tuple(sorted(PART_IDS, key=PART_IDS.get))

# Desk links (index in the desk multibody) and the part each shows as.
DESK_LINKS: dict[str, int] = {
    "shelf": 0, "drawer": 1, "drawer_handle": 2, "slider": 3, "slider_handle": 4,
    "button": 5, "switch": 6, "led": 7, "lightbulb": 8,
}
DESK_LINK_PART: dict[int, str] = {-1: "desk", 0: "desk", 1: "drawer", 2: "drawer_handle", 3: "slider",
                                  4: "slider_handle", 5: "button", 6: "switch", 7: "led", 8: "lightbulb"}

# Contact surface names used by the task oracle.
DESK_LINK_SURFACE: dict[int, str] = {-1: "table", 0: "slider_shelf", 1: "drawer", 2: "drawer", 3: "slider_door",
                                     4: "slider_door", 5: "button", 6: "switch", 7: "table", 8: "table"}
