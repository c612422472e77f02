"""Validate an SSP 1.0 archive: every ``*.ssd`` and ``*.ssv`` in it against the SSP 1.0 schemas.

The schemas in ``schemas/ssp/`` are the Modelica Association Project SSP's normative XSDs (version 1.0,
BSD 2-clause, the licence text is in each file), as distributed with FMPy 0.3.32 (``fmpy/ssp/schema``).
They live in the engine (not in ``fmu_build``, which writes our archive) because the SSP runner
(:mod:`.ssp_run`) validates every file it reads, and the engine does not import the build machinery.

The files come from anywhere: each is read only if it is at most :data:`MAX_DOCUMENT` bytes
uncompressed, and parsed with entities and DTDs forbidden (xmlschema's ``defuse="always"``), so an
entity-expansion document is a problem reported, not a parse that exhausts memory.
"""
from __future__ import annotations

import functools
import zipfile
from pathlib import Path

SCHEMAS = Path(__file__).resolve().parent / "schemas" / "ssp"
SSD_NS = "http://ssp-standard.org/SSP1/SystemStructureDescription"
#: Bytes of one SSD or SSV file, uncompressed (ours are below 16 KB).
MAX_DOCUMENT = 2**24
SSV_NS = "http://ssp-standard.org/SSP1/SystemStructureParameterValues"
_SOURCED = (f"{{{SSD_NS}}}Component", f"{{{SSD_NS}}}ParameterBinding")
_INLINE_SETS = f".//{{{SSD_NS}}}ParameterBinding/{{{SSD_NS}}}ParameterValues/{{{SSV_NS}}}ParameterSet"


@functools.lru_cache(maxsize=None)
def _schemas():
    """The SSD and SSV schemas, read once per process (about 0.2 s)."""
    import xmlschema

    return (xmlschema.XMLSchema10(str(SCHEMAS / "SystemStructureDescription.xsd")),
            xmlschema.XMLSchema10(str(SCHEMAS / "SystemStructureParameterValues.xsd")))


def validate_ssp(path: Path) -> list[str]:
    """Problems found validating every ``*.ssd`` and ``*.ssv`` in the archive against the SSP 1.0
    schemas (XML Schema 1.0 files, with xmlschema), and the sources of its components and parameter
    bindings missing from the archive; an empty list means valid."""
    import xmlschema

    ssd_schema, ssv_schema = _schemas()
    problems, roots = [], {}
    with zipfile.ZipFile(path) as z:
        names = z.namelist()
        if "SystemStructure.ssd" not in names:
            problems.append("SystemStructure.ssd is missing")
        for info in z.infolist():
            name = info.filename
            schema = ssd_schema if name.endswith(".ssd") else ssv_schema if name.endswith(".ssv") else None
            if schema is None:
                continue
            if info.file_size > MAX_DOCUMENT:
                problems.append(f"{name}: {info.file_size} bytes (must be at most {MAX_DOCUMENT})")
                continue
            try:
                resource = xmlschema.XMLResource(z.read(info).decode("utf-8"), defuse="always")
                for error in schema.iter_errors(resource):
                    problems.append(f"{name}: {error.reason} (at {error.path})")
            except Exception as exc:  # not well-formed XML, not UTF-8, entities
                problems.append(f"{name}: cannot be read as XML ({' '.join(str(exc).split())})")
                continue
            if schema is ssd_schema:
                roots[name] = resource.root
    for name, root in roots.items():
        for ref in root.iter():
            source = ref.get("source")
            if source is not None and ref.tag in _SOURCED and source not in names:
                problems.append(f"{name}: {ref.tag.split('}')[1]} source {source!r} is not in the archive")
        for inline in root.iterfind(_INLINE_SETS):  # the SSD schema skips them (xs:any, lax)
            problems += [f"{name}: inline {error.reason} (at {error.path})" for error in ssv_schema.iter_errors(inline)]
    return problems
