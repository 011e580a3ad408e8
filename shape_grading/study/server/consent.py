"""The consent text as the page shows it: Markdown rendered with HTML disabled, or plain text.

Markdown goes through markdown-it-py (CommonMark, ``html`` off: a ``<b>`` or ``<script>`` in the
text is shown as those characters; a single line break stays one; links open in a new tab, so
the study stays open). Plain text is escaped and
keeps its line breaks. Either way the result is safe to insert into the page as HTML.
"""
from __future__ import annotations

import html

from markdown_it import MarkdownIt

_MARKDOWN = MarkdownIt("commonmark", {"html": False, "breaks": True})


def _link_open(renderer, tokens, idx, options, env):
    tokens[idx].attrSet("target", "_blank")
    tokens[idx].attrSet("rel", "noopener noreferrer")
    return renderer.renderToken(tokens, idx, options, env)


_MARKDOWN.add_render_rule("link_open", _link_open)


def consent_html(text: str, form: str = "markdown") -> str:
    """The HTML of consent ``text`` written as ``form`` (``markdown`` or ``text``)."""
    if form == "text":
        return f'<div class="plain">{html.escape(text)}</div>'
    return _MARKDOWN.render(text)
