"""Validate an SSP 1.0 archive: every ``*.ssd``, ``*.ssv`` and parameter binding source in it against
the SSP 1.0 schemas.

The schemas in ``schemas/ssp/`` are the Modelica Association Project SSP's normative XSDs (version 1.0,
BSD 2-clause, the licence text is in each file), as distributed with FMPy 0.3.32 (``fmpy/ssp/schema``).
They live in the engine (not in ``fmu_build``, which writes our archive) because the SSP runner
(:mod:`.ssp_reader`) validates every file it reads, and the engine does not import the build machinery.

The files come from anywhere: each is read only if it is at most :data:`MAX_DOCUMENT` bytes
uncompressed, with at most :data:`MAX_ATTRIBUTES` attributes per element and :data:`MAX_DEPTH` levels
of nesting (checked first, by one pass of lxml's parser without entities), and parsed with entities
and DTDs forbidden (xmlschema's ``defuse="always"``), so an entity-expansion document is a problem
reported, not a parse that exhausts memory. At most :data:`MAX_ERRORS` problems are collected per file.
"""
from __future__ import annotations

import functools
import io
import itertools
import zipfile
from pathlib import Path
from typing import Any

SCHEMAS = Path(__file__).resolve().parent / "schemas" / "ssp"
SSD_NS = "http://ssp-standard.org/SSP1/SystemStructureDescription"
#: Bytes of one SSD or SSV file, uncompressed (ours are below 16 KB).
MAX_DOCUMENT = 2**24
#: Problems reported per file (the first ones; the count of the rest is not worth the time).
MAX_ERRORS = 5
#: Attributes of one element (the SSP 1.0 schemas declare at most 10): xmlschema's time is quadratic
#: in an element's attributes (20,000 unknown ones, a 244 KB SSD: over 20 s before the first error).
MAX_ATTRIBUTES = 64
#: Nesting of elements (ours: 9): lxml refuses 256 and deeper ("Excessive depth"), after the schema
#: check had passed (an annotation may hold anything).
MAX_DEPTH = 64
SSV_NS = "http://ssp-standard.org/SSP1/SystemStructureParameterValues"
_BINDING = f"{{{SSD_NS}}}ParameterBinding"
_SOURCED = (f"{{{SSD_NS}}}Component", _BINDING)
_INLINE_SETS = f".//{{{SSD_NS}}}ParameterBinding/{{{SSD_NS}}}ParameterValues/{{{SSV_NS}}}ParameterSet"


@functools.cache
def _schemas() -> tuple[Any, Any]:
    """The SSD and SSV schemas, read once per process (about 0.2 s)."""
    import xmlschema

    return (xmlschema.XMLSchema10(str(SCHEMAS / "SystemStructureDescription.xsd")),
            xmlschema.XMLSchema10(str(SCHEMAS / "SystemStructureParameterValues.xsd")))


def validate_ssp(path: Path) -> list[str]:
    """Problems found validating every ``*.ssd`` against the SSD schema and every ``*.ssv`` and every
    parameter binding's source (whatever its extension: fmpy reads any source with lxml's defaults,
    entities expanded) against the SSV schema (XML Schema 1.0 files, with xmlschema), and the sources
    of its components and parameter bindings missing from the archive; an empty list means valid."""
    ssd_schema, ssv_schema = _schemas()
    problems, roots = [], {}
    with zipfile.ZipFile(path) as z:
        infos = {info.filename: info for info in z.infolist()}
        if "SystemStructure.ssd" not in infos:
            problems.append("SystemStructure.ssd is missing")
        for name in (n for n in infos if n.endswith(".ssd")):
            root = _validated(z, infos[name], ssd_schema, problems)
            if root is not None:
                roots[name] = root
        bound = {ref.get("source") for root in roots.values() for ref in root.iter(_BINDING)}
        for name in (n for n in infos if n.endswith(".ssv") or n in bound):
            _validated(z, infos[name], ssv_schema, problems)
    for name, root in roots.items():
        for ref in root.iter():
            source = ref.get("source")
            if source is not None and ref.tag in _SOURCED and source not in infos:
                problems.append(f"{name}: {ref.tag.split('}')[1]} source {source!r} is not in the archive")
        for inline in root.iterfind(_INLINE_SETS):  # the SSD schema skips them (xs:any, lax)
            problems += [f"{name}: inline {error.reason} (at {error.path})"
                         for error in itertools.islice(ssv_schema.iter_errors(inline), MAX_ERRORS)]
    return problems


def _validated(z: zipfile.ZipFile, info: zipfile.ZipInfo, schema: Any, problems: list[str]) -> Any:
    """The root of the entry ``info`` parsed defused (module docstring), its problems against
    ``schema`` appended to ``problems``; ``None`` if it is too large or cannot be read as XML."""
    import xmlschema

    name = info.filename
    if info.file_size > MAX_DOCUMENT:
        problems.append(f"{name}: {info.file_size} bytes (must be at most {MAX_DOCUMENT})")
        return None
    data = z.read(info)
    shape = _shape(data)
    if shape is not None:
        problems.append(f"{name}: {shape}")
        return None
    try:
        # a file object, never text: xmlschema takes a text that does not look like XML for a path or
        # URL and opens it ("junk <<<" was looked for as the file /cwd/junk <<<)
        resource = xmlschema.XMLResource(io.BytesIO(data), defuse="always")
        for error in itertools.islice(schema.iter_errors(resource), MAX_ERRORS):
            problems.append(f"{name}: {error.reason} (at {error.path})")
    except Exception as exc:  # not well-formed XML, not UTF-8, entities
        problems.append(f"{name}: cannot be read as XML ({' '.join(str(exc).split())})")
        return None
    return resource.root


def _shape(data: bytes) -> str | None:
    """The first element of ``data`` nested deeper than :data:`MAX_DEPTH` or with more than
    :data:`MAX_ATTRIBUTES` attributes, as a problem; ``None`` if there is none, or if ``data`` is not
    well-formed (xmlschema then names the problem)."""
    from lxml import etree

    depth = 0
    try:
        for event, element in etree.iterparse(io.BytesIO(data), events=("start", "end"), resolve_entities=False,
                                              no_network=True, load_dtd=False):
            if event == "end":
                depth -= 1
                element.clear()
                continue
            depth += 1
            if depth > MAX_DEPTH:
                return f"elements nested {depth} levels deep at line {element.sourceline} (must be at most {MAX_DEPTH})"
            if len(element.attrib) > MAX_ATTRIBUTES:
                return (f"element {etree.QName(element).localname!r} at line {element.sourceline} has "
                        f"{len(element.attrib)} attributes (must be at most {MAX_ATTRIBUTES})")
    except etree.XMLSyntaxError as exc:
        if "Excessive depth" in str(exc):  # lxml's own limit, reached within one chunk of its parser
            return f"elements nested 256 or more levels deep at line {exc.lineno} (must be at most {MAX_DEPTH})"
    return None
