"""Griffe extension for the docs build: the reST bits of mobman_pin's docstrings as Markdown.

The docstrings are Google style with a few reStructuredText constructs that read well in
``help()`` but that Markdown (mkdocstrings) would print literally. At build time only (the
source is untouched) this converts:

- roles ``:class:`X```, ``:func:``, ``:meth:``, ``:mod:``, ``:data:``, ``:attr:``, ``:exc:``,
  ``:obj:`` (``~`` shortens the title to the last name) into cross-references to the API
  pages; a name that does not resolve stays as inline code, no warning;
- ``.. code-block:: LANG`` directives and ``::`` literal blocks into fenced code blocks;
- reST simple tables (``====  ====`` borders) into Markdown tables.

Used from mkdocs.yml: ``plugins: mkdocstrings: handlers: python: options: extensions:
[docs/griffe_rst.py]``.
"""

from __future__ import annotations

import re
import textwrap
from typing import Any

import griffe

_ROLE = re.compile(r":(?:py:)?(?:class|func|meth|mod|data|attr|exc|obj|const):`(~?)([^`]+)`")
_DIRECTIVE = re.compile(r"^(?P<indent>[ \t]*)\.\. code-block::[ \t]*(?P<lang>\S*)[ \t]*$")
_BORDER = re.compile(r"^[ \t]*=+(?:[ \t]+=+)+[ \t]*$")


def _resolve(obj: griffe.Object, name: str, collection: Any) -> str | None:
    """The canonical path of ``name`` as seen from ``obj``, or None."""
    name = name.rstrip("()")
    head, _, rest = name.partition(".")
    candidates = []
    try:
        base = obj.resolve(head)
        candidates.append(f"{base}.{rest}" if rest else base)
    except Exception:  # griffe.NameResolutionError and friends
        pass
    candidates.append(name)  # already a full path
    for path in candidates:
        try:
            target = collection[path]
        except Exception:
            continue
        try:
            return target.final_target.canonical_path if target.is_alias else target.canonical_path
        except Exception:
            return path
    return None


def _roles(text: str, obj: griffe.Object, collection: Any) -> str:
    def sub(m: re.Match) -> str:
        tilde, content = m.group(1), m.group(2).strip()
        explicit = re.fullmatch(r"(.+?)\s*<(.+)>", content)
        title, target = (explicit.group(1), explicit.group(2)) if explicit else (content, content)
        if tilde and not explicit:
            title = target.rstrip("()").rsplit(".", 1)[-1] + ("()" if target.endswith("()") else "")
        path = _resolve(obj, target, collection)
        if path is None:
            return f"`{title}`"
        # The title as a Markdown code span, so that "__call__" stays literal.
        return f'<autoref identifier="{path}" optional>`{title}`</autoref>'

    return _ROLE.sub(sub, text)


def _indented_block(lines: list[str], start: int, base: int) -> tuple[list[str], int]:
    """Lines from ``start`` indented deeper than ``base`` (blank lines included), and the end."""
    end = start
    while end < len(lines) and (not lines[end].strip() or len(lines[end]) - len(lines[end].lstrip()) > base):
        end += 1
    while end > start and not lines[end - 1].strip():
        end -= 1
    return lines[start:end], end


def _fence(block: list[str], lang: str, indent: str) -> list[str]:
    body = textwrap.dedent("\n".join(block)).split("\n")
    return [f"{indent}```{lang}", *[f"{indent}{b}" if b else "" for b in body], f"{indent}```"]


def _blocks(text: str) -> str:
    lines = text.split("\n")
    out: list[str] = []
    i = 0
    while i < len(lines):
        line = lines[i]
        m = _DIRECTIVE.match(line)
        literal = not m and line.rstrip().endswith("::") and not line.strip().startswith("..")
        if m or literal:
            indent = m.group("indent") if m else line[: len(line) - len(line.lstrip())]
            j = i + 1
            while j < len(lines) and not lines[j].strip():
                j += 1
            block, end = _indented_block(lines, j, len(indent))
            if block:
                if literal:
                    head = line.rstrip()[:-2].rstrip()
                    if head.strip():
                        out += [head + ":", ""]
                out += _fence(block, (m.group("lang") or "text") if m else "text", indent)
                i = end
                continue
        if _BORDER.match(line):
            table, end = _table(lines, i)
            if table:
                out += table
                i = end
                continue
        out.append(line)
        i += 1
    return "\n".join(out)


def _table(lines: list[str], start: int) -> tuple[list[str] | None, int]:
    """A reST simple table starting at its top border ``lines[start]``, as Markdown."""
    border = lines[start]
    cols = [(m.start(), m.end()) for m in re.finditer(r"=+", border)]
    borders = [start]
    k = start + 1
    while k < len(lines) and len(borders) < 3:
        if _BORDER.match(lines[k]):
            borders.append(k)
        elif not lines[k].strip():
            return None, start
        k += 1
    if len(borders) != 3:
        return None, start

    def cells(row: str) -> list[str]:
        out = []
        for n, (a, _) in enumerate(cols):
            b = cols[n + 1][0] if n + 1 < len(cols) else len(row)
            out.append(row[a:b].strip().replace("|", "\\|"))
        return out

    indent = border[: len(border) - len(border.lstrip())]
    header = [cells(r) for r in lines[borders[0] + 1 : borders[1]]]
    body = [cells(r) for r in lines[borders[1] + 1 : borders[2]]]
    head = [" ".join(c[n] for c in header).strip() for n in range(len(cols))]
    md = [indent + "| " + " | ".join(head) + " |", indent + "|" + "---|" * len(cols)]
    md += [indent + "| " + " | ".join(r) + " |" for r in body]
    return ["", *md, ""], borders[2] + 1


def _convert(obj: griffe.Object, collection: Any) -> None:
    doc = obj.docstring
    if doc is None or obj.is_alias:
        return
    doc.value = _roles(_blocks(doc.value), obj, collection)


class RstToMarkdown(griffe.Extension):
    """Rewrites the reST constructs of each docstring of a loaded package as Markdown."""

    def on_package(self, *, pkg: griffe.Module, loader: griffe.GriffeLoader, **kwargs: Any) -> None:
        collection = loader.modules_collection
        stack: list[griffe.Object] = [pkg]
        seen: set[int] = set()
        while stack:
            obj = stack.pop()
            if id(obj) in seen or obj.is_alias:
                continue
            seen.add(id(obj))
            _convert(obj, collection)
            stack.extend(m for m in obj.members.values() if not m.is_alias)
