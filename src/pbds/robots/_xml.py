"""Reading a robot description file (URDF, SRDF) as XML, with the stdlib parser."""

from __future__ import annotations

import os
import xml.etree.ElementTree as ET

from pbds.errors import DomainError


def read_xml(path: str | os.PathLike[str], kind: str, where: str) -> tuple[str, ET.Element]:
    """(the path as a string, the root element) of the ``kind`` file ("URDF", "SRDF") at
    ``path``; DomainError naming ``where`` (the caller) when it does not exist or is not XML."""
    fspath = os.fspath(path)
    if not os.path.isfile(fspath):
        raise DomainError(f"{where}: no {kind} file at {fspath!r}")
    try:
        return fspath, ET.parse(fspath).getroot()
    except ET.ParseError as exc:
        raise DomainError(f"{where}: cannot parse the {kind} file {fspath!r}: {exc}") from exc
