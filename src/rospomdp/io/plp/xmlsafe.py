"""Safe XML reading for PLP, Environment and glue files.

Parsed with defusedxml (DTDs, entity declarations and external references refused, so an
entity-expansion bomb or an external entity fails at once) under a size bound, into a small
tree of ``XNode`` that keeps every element's 1-based line number for error messages.
"""

from __future__ import annotations

import logging
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field
from pathlib import Path
from xml.parsers import expat

import defusedxml
from defusedxml.ElementTree import DefusedXMLParser

from rospomdp.errors import ModelError, SourceRef
from rospomdp.model.limits import Limits, resolve

log = logging.getLogger(__name__)

#: Largest XML file we read (bytes); PLP files are a few kB.
MAX_XML_BYTES = 5 * 1024 * 1024


@dataclass
class XNode:
    """One XML element: local tag name (namespace stripped), attributes, children, line."""

    tag: str
    attrs: dict[str, str]
    line: int
    file: str
    namespace: str = ""
    children: list[XNode] = field(default_factory=list)
    text: str = ""

    def src(self, construct: str | None = None) -> SourceRef:
        return SourceRef(self.file, self.line, construct if construct is not None else self.tag)


def _split(name: str) -> tuple[str, str]:
    if name.startswith("{"):
        ns, _, local = name[1:].partition("}")
        return ns, local
    return "", name


class _Builder:
    """ElementTree parser target that builds ``XNode``s with line numbers."""

    def __init__(self, file: str, max_depth: int) -> None:
        self.file = file
        self.max_depth = max_depth
        self.parser: DefusedXMLParser | None = None
        self.stack: list[XNode] = []
        self.root: XNode | None = None
        self.depth = 0
        self.deepest = 0
        self.too_deep: SourceRef | None = None

    def start(self, tag: str, attrs: dict[str, str]) -> None:
        assert self.parser is not None
        line = self.parser.parser.CurrentLineNumber
        ns, local = _split(tag)
        clean: dict[str, str] = {}
        for k, v in attrs.items():
            ans, alocal = _split(k)
            # keep xsi:* as "xsi:name"; drop nothing else silently
            key = f"xsi:{alocal}" if ans == "http://www.w3.org/2001/XMLSchema-instance" else alocal
            clean[key] = v
        node = XNode(local, clean, line, self.file, ns)
        self.depth += 1
        if self.depth > self.max_depth:
            # keep parsing (the file size is bounded) to tell how deep it goes; build nothing
            self.deepest = max(self.deepest, self.depth)
            if self.too_deep is None:
                self.too_deep = SourceRef(self.file, line, f"<{local}>")
            return
        if self.stack:
            self.stack[-1].children.append(node)
        else:
            self.root = node
        self.stack.append(node)

    def end(self, tag: str) -> None:
        if self.depth <= self.max_depth:
            self.stack.pop()
        self.depth -= 1

    def data(self, text: str) -> None:
        if self.stack:
            self.stack[-1].text += text

    def close(self) -> XNode | None:
        return self.root


def parse_xml_bytes(data: bytes, file: str, max_depth: int | None = None) -> XNode:
    """Parse ``data`` (named ``file`` in errors) safely into an ``XNode`` tree; elements nested
    deeper than ``max_depth`` (default ``Limits.max_depth``) are refused while parsing."""
    if len(data) > MAX_XML_BYTES:
        raise ModelError(
            f"file is {len(data)} bytes, larger than the {MAX_XML_BYTES}-byte limit for XML",
            SourceRef(file),
        )
    builder = _Builder(file, resolve(None).max_depth if max_depth is None else max_depth)
    parser = DefusedXMLParser(
        target=builder, forbid_dtd=True, forbid_entities=True, forbid_external=True
    )
    builder.parser = parser
    try:
        parser.feed(data)
        root = parser.close()
    except defusedxml.DTDForbidden as e:
        line = parser.parser.CurrentLineNumber
        raise ModelError(
            f"a DTD (<!DOCTYPE {e.name}>) is not allowed in PLP files: entity declarations and "
            "external references are refused for safety",
            SourceRef(file, line),
            "remove the <!DOCTYPE ...> block",
        ) from None
    except (defusedxml.EntitiesForbidden, defusedxml.ExternalReferenceForbidden) as e:
        line = parser.parser.CurrentLineNumber
        raise ModelError(
            f"entity or external reference '{getattr(e, 'name', '')}' refused: PLP files may not "
            "declare entities or load external resources",
            SourceRef(file, line),
        ) from None
    except (ET.ParseError, expat.ExpatError) as e:
        line, col = getattr(e, "position", (None, None))
        raise ModelError(
            f"malformed XML: {_expat_message(e)}"
            + (f" (column {col + 1})" if col is not None else ""),
            SourceRef(file, line),
        ) from None
    if builder.too_deep is not None:
        raise Limits(max_depth=builder.max_depth).exceeded(
            "the nesting depth of XML elements", builder.deepest, "max_depth", builder.too_deep
        )
    if root is None:
        raise ModelError("malformed XML: no root element", SourceRef(file))
    return root


def _expat_message(e: Exception) -> str:
    msg = str(e)
    # "mismatched tag: line 3, column 2" -> "mismatched tag"
    return msg.split(": line ")[0]


def parse_xml_file(path: str | Path, max_depth: int | None = None) -> XNode:
    """Read and parse one XML file, refusing oversized files before reading them."""
    p = Path(path)
    try:
        size = p.stat().st_size
    except OSError as e:
        raise ModelError(f"cannot read file: {e.strerror}", SourceRef(str(p))) from None
    if size > MAX_XML_BYTES:
        raise ModelError(
            f"file is {size} bytes, larger than the {MAX_XML_BYTES}-byte limit for XML",
            SourceRef(str(p)),
        )
    try:
        data = p.read_bytes()
    except OSError as e:
        raise ModelError(f"cannot read file: {e.strerror}", SourceRef(str(p))) from None
    return parse_xml_bytes(data, str(p), max_depth)
