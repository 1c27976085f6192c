"""The scene reference table (README), generated from the model's own metadata."""
from __future__ import annotations

from dataclasses import MISSING, fields

from .model import SECTIONS


def markdown() -> str:
    lines = ["| key | unit | default | meaning | default's origin |",
             "| --- | --- | --- | --- | --- |"]
    for sec, cls in SECTIONS.items():
        for f in fields(cls):
            default = f.default if f.default is not MISSING else ""
            shown = "derived" if default is None else repr(default)
            md = f.metadata
            doc = md["doc"].replace("|", "/")
            lines.append(f"| `{sec}.{f.name}` | {md['unit']} | {shown} | {doc} | "
                         f"{md['source']} |")
    return "\n".join(lines)


if __name__ == "__main__":
    print(markdown())
