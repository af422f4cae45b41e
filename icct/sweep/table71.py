"""The dissertation's Table 7.1 (chapter 7, section 7.7 "Results"; the text of the
dissertation has no page numbers): mean ± standard error of the return over 5 seeds, the
leaves and the active parameters (chapter 7.7.1's formulas) of each method, for the rows a
sweep can run here: the ICCT variants (SAC) and MLP-Max (SB3's [256, 256] SAC actor, what
``actor = "mlp"`` trains), on Inverted Pendulum, Lunar Lander and Lane Keeping.

Lane Keeping's episodes there are 500 steps: ``icct/LaneKeeping500-v0`` (``icct/LaneKeeping-v0``
has 200-step episodes, so its returns are not comparable and it has no row here).
"""

from __future__ import annotations

from typing import Any, NamedTuple


class Row(NamedTuple):
    method: str
    mean: float
    stderr: float
    leaves: int | None
    params: int


_IP = {
    "static": Row("ICCT-static", 984.0, 10.4, 32, 125),
    1: Row("ICCT-1-feature", 1000.0, 0.0, 8, 45),
    2: Row("ICCT-2-feature", 1000.0, 0.0, 4, 29),
    3: Row("ICCT-3-feature", 1000.0, 0.0, 2, 17),
    "l1": Row("ICCT-L1-sparse", 1000.0, 0.0, 4, 29),
    "complete": Row("ICCT-complete", 1000.0, 0.0, 2, 13),
    "mlp": Row("MLP-Max", 1000.0, 0.0, None, 67329),
}
_LL = {
    "static": Row("ICCT-static", 192.4, 10.7, 32, 157),
    1: Row("ICCT-1-feature", 190.1, 13.7, 8, 69),
    2: Row("ICCT-2-feature", 258.4, 7.0, 8, 101),
    3: Row("ICCT-3-feature", 275.8, 1.5, 8, 133),
    "l1": Row("ICCT-L1-sparse", 265.2, 4.3, 8, 165),
    "complete": Row("ICCT-complete", 300.5, 1.2, 8, 165),
    "mlp": Row("MLP-Max", 298.5, 0.7, None, 68610),
}
_LK = {
    "static": Row("ICCT-static", 374.2, 55.8, 16, 61),
    1: Row("ICCT-1-feature", 437.6, 7.0, 16, 93),
    2: Row("ICCT-2-feature", 458.5, 6.3, 16, 125),
    3: Row("ICCT-3-feature", 448.8, 3.0, 16, 157),
    "l1": Row("ICCT-L1-sparse", 465.5, 4.3, 16, 253),
    "complete": Row("ICCT-complete", 476.6, 3.1, 16, 253),
    "mlp": Row("MLP-Max", 478.2, 6.7, None, 69377),
}
TABLE_7_1: dict[str, dict[Any, Row]] = {
    "icct/InvertedPendulum-v5": _IP,
    "InvertedPendulum-v5": _IP,
    "icct/LunarLanderContinuous-v3": _LL,
    "icct/LaneKeeping500-v0": _LK,
}


def table_row(kind: str, settings: dict[str, Any]) -> Row | None:
    """Table 7.1's row for a sweep trial's configuration (SAC trees and MLP actors; a
    distilled tree gets the row of the SAC-trained tree with its features: the table has
    no distilled ICCT), or None where the table has none (PPO, PNT, other environments or
    feature counts)."""
    rows = TABLE_7_1.get(settings.get("env_id", ""))
    if rows is None or kind not in ("train", "distill") or settings.get("algo", "sac") != "sac":
        return None
    if settings.get("actor") == "mlp":
        return rows["mlp"]
    features = settings.get("features", 2)
    if features is None:
        return rows["l1" if settings.get("l1") else "complete"]
    return rows["static"] if features == 0 else rows.get(features)
