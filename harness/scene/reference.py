"""The scene reference table (docs/scene.md), generated from the model's own metadata."""
from __future__ import annotations

from dataclasses import MISSING, fields

from .model import BOUNDS, SECTIONS


def _range(path: str) -> str:
    lo, hi, _ = BOUNDS.get(path, (None, None, ""))
    if lo is None and hi is None:
        return ""
    return f"{'' if lo is None else format(lo, 'g')}..{'' if hi is None else format(hi, 'g')}"


def markdown() -> str:
    lines = ["| key | unit | default | range | meaning | default's origin |",
             "| --- | --- | --- | --- | --- | --- |"]
    for sec, cls in SECTIONS.items():
        for f in fields(cls):
            default = f.default if f.default is not MISSING else ""
            shown = "derived" if default is None else repr(default)
            md = f.metadata
            doc = md["doc"].replace("|", "/")
            lines.append(f"| `{sec}.{f.name}` | {md['unit']} | {shown} | "
                         f"{_range(f'{sec}.{f.name}')} | {doc} | {md['source']} |")
    return "\n".join(lines)


if __name__ == "__main__":
    print(markdown())
