"""MkDocs hook: LaTeX math typeset as MathML when the site is built (no JavaScript, no CDN).

Display math is a paragraph of its own between ``$$`` lines (``aligned`` is read as ``align*``);
inline math is ``\\( … \\)``.
Each is converted by latex2mathml (pure Python) into a ``<math>`` element, which every current
browser renders natively, offline. Code blocks and code spans are left alone. The math is set
aside before Markdown runs (a token in its place) and put back into the page's HTML, so Markdown
never sees it.
"""

from __future__ import annotations

import re

from latex2mathml.converter import convert

_FENCE = re.compile(r"^(```|~~~).*?^\1[ \t]*$", re.M | re.S)
_CODE_SPAN = re.compile(r"(`+)(?!`).+?(?<!`)\1", re.S)
_DISPLAY = re.compile(r"^\$\$[ \t]*\n(.+?)\n\$\$[ \t]*$", re.M | re.S)
_INLINE = re.compile(r"\\\((.+?)\\\)", re.S)
_TOKEN = "MOBMANMATH{:06d}X"
_TOKEN_RE = re.compile(r"(<p>)?MOBMANMATH(\d{6})X(</p>)?")

#: A display equation scrolls sideways on a narrow screen, never vertically.
_BLOCK_STYLE = "overflow-x:auto;overflow-y:hidden;padding:0.3em 0"

_store: dict[str, list[str]] = {}


def _protect(text: str, pattern: re.Pattern, kept: list[str]) -> str:
    def keep(m: re.Match) -> str:
        kept.append(m.group(0))
        return f"\0{len(kept) - 1}\0"

    return pattern.sub(keep, text)


def _restore(text: str, kept: list[str]) -> str:
    return re.sub(r"\0(\d+)\0", lambda m: kept[int(m.group(1))], text)


def on_page_markdown(markdown: str, page, config, files) -> str:
    maths: list[str] = []
    code: list[str] = []
    text = _protect(markdown, _FENCE, code)
    text = _protect(text, _CODE_SPAN, code)

    def put(latex: str, display: bool) -> str:
        # latex2mathml typesets align* as a table but not aligned (KaTeX's spelling): the same here.
        source = latex.strip().replace(r"\begin{aligned}", r"\begin{align*}")
        source = source.replace(r"\end{aligned}", r"\end{align*}")
        mathml = convert(source, display="block" if display else "inline")
        # a matrix's brackets stretch to its height (Chromium does not stretch them by default)
        mathml = re.sub(
            r"<mo>(&#x0005B;|&#x00028;)</mo><mtable", r'<mo stretchy="true">\1</mo><mtable', mathml
        )
        mathml = re.sub(
            r"</mtable><mo>(&#x0005D;|&#x00029;)</mo>", r'</mtable><mo stretchy="true">\1</mo>', mathml
        )
        # MathML Core (Chromium) ignores columnalign: the same as CSS, with some space between columns
        mathml = re.sub(
            r'<mtd columnalign="(left|right|center)"',
            r'<mtd style="text-align:\1;padding:0.12em 0.3em"',
            mathml,
        )
        if "<merror" in mathml or "<mi>&</mi>" in mathml:
            raise ValueError(f"{page.file.src_uri}: latex2mathml cannot typeset {latex.strip()[:80]!r}")
        block = f'<div class="math-display" style="{_BLOCK_STYLE}">{mathml}</div>'
        maths.append(block if display else mathml)
        return _TOKEN.format(len(maths) - 1)

    text = _DISPLAY.sub(lambda m: "\n" + put(m.group(1), True) + "\n", text)
    text = _INLINE.sub(lambda m: put(m.group(1), False), text)
    _store[page.file.src_uri] = maths
    return _restore(text, code)


def on_page_content(html: str, page, config, files) -> str:
    maths = _store.pop(page.file.src_uri, [])

    def back(m: re.Match) -> str:
        out = maths[int(m.group(2))]
        if out.startswith("<div"):  # a display block: not inside a paragraph
            return out
        return (m.group(1) or "") + out + (m.group(3) or "")

    return _TOKEN_RE.sub(back, html)
