"""Reading a robot description file (URDF, SRDF) as XML, with the stdlib parser."""

from __future__ import annotations

import os
import xml.etree.ElementTree as ET

from pbds.errors import DomainError


def read_xml(path: str | os.PathLike[str], what: str) -> tuple[str, ET.Element]:
    """(the path as a string, the root element) of the XML file at ``path``; DomainError
    naming ``what`` (e.g. "the SRDF file") when it does not exist or is not XML."""
    fspath = os.fspath(path)
    if not os.path.isfile(fspath):
        raise DomainError(f"{what} {fspath!r} does not exist")
    try:
        return fspath, ET.parse(fspath).getroot()
    except ET.ParseError as exc:
        raise DomainError(f"cannot read {what} {fspath!r}: {exc}") from exc
