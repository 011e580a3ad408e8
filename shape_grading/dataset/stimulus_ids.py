"""Stimulus IDs that hold a dataset's design (docs/human-rated-datasets.md (Stimulus IDs)).

Most published score tables name each stimulus ``Aix_QuantGeom_1`` or ``airplane_ds_L01`` and
have no kind or level column. :class:`IdPattern` splits such an ID into named fields, from a
template or from a regular expression:

- a template such as ``'{object}_{kind}_L{level}'``: text outside braces must appear as
  written; each ``{name}`` matches one or more characters, ``{name:REGEX}`` matches ``REGEX``
  (no braces inside; use a regular expression for those), ``{{`` and ``}}`` are literal braces.
  An ID that the template splits in more than one way (``a_b_c_1`` under
  ``{object}_{kind}_{level}``) is refused, never guessed: the split with every field as short
  as possible must equal the one with every field as long as possible;
- a regular expression with named groups, such as ``'(?P<object>.+)-(?P<kind>[^_]+)_(?P<level>\\d+)'``,
  matched against the whole ID.

The fields ``object``, ``kind`` and ``level`` give the stimulus's object, distortion kind and
level; any other named field is kept as a parameter of the stimulus.
"""
from __future__ import annotations

import re
from dataclasses import dataclass

DESIGN_FIELDS = ("object", "kind", "level")
_NAME = re.compile(r"[A-Za-z_][A-Za-z0-9_]*")


class IdPatternError(ValueError):
    """The template or regular expression itself is malformed."""


@dataclass(frozen=True)
class _Field:
    name: str
    pattern: str | None     # None: any one or more characters


def _template_parts(template: str) -> list[str | _Field]:
    """Literal texts and fields of a template, in order."""
    parts: list[str | _Field] = []
    literal, i = [], 0
    while i < len(template):
        char = template[i]
        if template.startswith("{{", i) or template.startswith("}}", i):
            literal.append(char)
            i += 2
            continue
        if char == "}":
            raise IdPatternError(f"template {template!r}: '}}' at {i} closes nothing "
                                 "(write '}}}}' for a literal brace)")
        if char != "{":
            literal.append(char)
            i += 1
            continue
        end = template.find("}", i)
        if end < 0:
            raise IdPatternError(f"template {template!r}: '{{' at {i} is not closed")
        name, colon, pattern = template[i + 1:end].partition(":")
        if not _NAME.fullmatch(name):
            raise IdPatternError(f"template {template!r}: field {{{template[i + 1:end]}}} needs a "
                                 "name of letters, digits and '_'")
        if "{" in pattern:
            raise IdPatternError(f"template {template!r}: a field's pattern cannot hold braces; "
                                 "use --id-regex")
        if colon and not pattern:
            raise IdPatternError(f"template {template!r}: field {{{name}:}} has an empty pattern")
        if literal:
            parts.append("".join(literal))
            literal = []
        parts.append(_Field(name, pattern or None))
        i = end + 1
    if literal:
        parts.append("".join(literal))
    return parts


def _compile(regex: str, what: str) -> re.Pattern:
    try:
        return re.compile(regex)
    except re.error as exc:
        raise IdPatternError(f"{what}: not a regular expression ({exc})") from None


class IdPattern:
    """Splits stimulus IDs into named fields (see the module docstring).

    Parameters
    ----------
    template : str, optional
        A template such as ``'{object}_{kind}_{level}'``.
    regex : str, optional
        A regular expression with named groups, matched against the whole ID. Exactly one of
        ``template`` and ``regex`` is given.

    Raises
    ------
    IdPatternError
        A malformed template or expression, a field named twice, or no field at all.
    """

    def __init__(self, template: str | None = None, regex: str | None = None):
        if (template is None) == (regex is None):
            raise IdPatternError("give exactly one of a template and a regular expression")
        self.text = template if template is not None else regex
        self.kind = "template" if template is not None else "regex"
        if template is not None:
            parts = _template_parts(template)
            names = [p.name for p in parts if isinstance(p, _Field)]
            self._shortest = _compile(self._regex(parts, lazy=True), f"template {template!r}")
            self._longest = _compile(self._regex(parts, lazy=False), f"template {template!r}")
        else:
            self._shortest = self._longest = _compile(regex, f"regex {regex!r}")
            names = list(self._shortest.groupindex)
        duplicated = sorted({n for n in names if names.count(n) > 1})
        if duplicated:
            raise IdPatternError(f"{self.kind} {self.text!r}: field "
                                 f"{', '.join(duplicated)} named twice")
        if not names:
            raise IdPatternError(f"{self.kind} {self.text!r}: no named field (e.g. {{object}}, "
                                 "{kind}, {level})")
        self.fields: tuple[str, ...] = tuple(names)

    @staticmethod
    def _regex(parts, lazy: bool) -> str:
        out = []
        for part in parts:
            if isinstance(part, str):
                out.append(re.escape(part))
            else:
                body = part.pattern or (".+?" if lazy else ".+")
                out.append(f"(?P<{part.name}>{body})")
        return "".join(out)

    def parse(self, text: str) -> tuple[dict[str, str] | None, str | None]:
        """(fields, None), or (None, why the ID does not parse) for one stimulus ID."""
        shortest = self._shortest.fullmatch(text)
        if shortest is None:
            return None, f"does not match the {self.kind} {self.text!r}"
        fields = {k: v for k, v in shortest.groupdict().items() if v is not None}
        longest = self._longest.fullmatch(text).groupdict()
        if self._longest is not self._shortest and fields != longest:
            splits = "; ".join(", ".join(f"{k}={v!r}" for k, v in split.items())
                               for split in (fields, longest))
            return None, (f"splits more than one way under the template {self.text!r} ({splits}); "
                          "give a field a pattern, e.g. {level:[0-9]+}, or use --id-regex")
        return fields, None

    def record(self) -> dict:
        """The pattern as ``dataset.json`` records it: its kind and text, and its fields."""
        return {self.kind: self.text, "fields": list(self.fields)}
