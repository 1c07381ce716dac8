"""JSON that other tools can read: a run's summary and report never hold NaN or Infinity.

``json.dumps`` writes ``NaN`` for a float that was never measured (a trial that failed before tracking has no
tracking error), which is not JSON: jq, browsers and most parsers refuse the whole file. Here such a value is
written as ``null``, and the file says why beside it: ``"<key>_null_because": "..."`` next to the key, with the
caller's reason for that key or a general one.
"""
from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any, Mapping

NOT_MEASURED = "not a number (NaN or infinite): not measured in this run"


def _clean(obj: Any, reasons: Mapping[str, str]) -> Any:
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    if isinstance(obj, Mapping):
        out: dict = {}
        for k, v in obj.items():
            out[k] = _clean(v, reasons)
            if isinstance(v, float) and not math.isfinite(v):
                out[f"{k}_null_because"] = reasons.get(str(k), NOT_MEASURED)
        return out
    if isinstance(obj, (list, tuple)):
        return [_clean(v, reasons) for v in obj]
    if hasattr(obj, "item") and callable(obj.item) and getattr(obj, "size", 2) == 1:  # numpy scalars
        return _clean(obj.item(), reasons)
    return obj


def finite_json(obj: Any, reasons: Mapping[str, str] | None = None, **kw) -> str:
    """``json.dumps`` with every non-finite float as null plus its reason (``reasons``: key -> why)."""
    kw.setdefault("indent", 2)
    kw.setdefault("default", str)
    return json.dumps(_clean(obj, reasons or {}), allow_nan=False, **kw)


def write_json(path: str | Path, obj: Any, reasons: Mapping[str, str] | None = None) -> None:
    Path(path).write_text(finite_json(obj, reasons))
