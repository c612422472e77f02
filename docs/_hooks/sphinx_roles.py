"""MkDocs hook: the Sphinx roles of the docstrings shown as code in the API reference.

The docstrings are numpydoc with Sphinx cross-reference roles (``:func:`~.simulate.run_system```), which
mkdocstrings does not read: the page showed ``:func:`` before every name. This hook renders each role
as its target in code (with ``~``, the last part only, as Sphinx does), after the Markdown of a page
is HTML (where the role's backquotes became ``<code>``).
"""
from __future__ import annotations

import re

ROLE = re.compile(r":(?:py:)?(?:func|class|meth|mod|data|attr|exc|obj|const):<code>(~?)\.?([^<]*)</code>")


def _target(match: re.Match[str]) -> str:
    short, target = match.group(1), match.group(2)
    return f"<code>{target.rsplit('.', 1)[-1] if short else target}</code>"


def on_page_content(html: str, **kwargs) -> str:
    return ROLE.sub(_target, html)
