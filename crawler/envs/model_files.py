"""The files of an MJCF model: the model file and every file it names (includes of includes, meshes, textures),
read by the one reader (`crawler.reading`) and checked before MuJoCo compiles them; the oracle hashes the same
files, so what is simulated and what is cached are one walk over the includes.
"""

from __future__ import annotations

import hashlib
import re
from dataclasses import dataclass
from importlib import resources
from pathlib import Path

from crawler.errors import CrawlerError
from crawler.reading import read_bytes

# A model larger than this (its file and the files it names, together) is not a crawler; compiling a huge one
# would not end.
MAX_MJCF_BYTES = 10 << 20
# Elements that multiply bodies at compile time: a few lines can stand for millions of bodies.
GENERATORS = (b"<replicate", b"<composite", b"<flexcomp")

# A file a model names (an include, a mesh, a texture): file="NAME"; an include's own text is searched too.
_FILE_REFERENCE = re.compile(rb"""\bfile\s*=\s*(?:"([^"]*)"|'([^']*)')""")
_INCLUDE = re.compile(rb"""<include\b[^>]*?\bfile\s*=\s*(?:"([^"]*)"|'([^']*)')""")
_ASSET_DIR = re.compile(rb"""\b(?:meshdir|texturedir|assetdir)\s*=\s*(?:"([^"]*)"|'([^']*)')""")
MAX_MODEL_FILES = 200  # the model file and every file it names, includes of includes too


def _named(pattern: re.Pattern[bytes], text: bytes) -> list[str]:
    return [(double or single).decode(errors="replace") for double, single in pattern.findall(text)]


@dataclass(frozen=True)
class ModelFile:
    """One file of a model: its name as the model writes it ("" for the model file itself) and its bytes."""

    name: str
    data: bytes
    xml: bool  # the model file or an include (MJCF text), not a mesh or texture


def model_files(xml_file: Path) -> list[ModelFile]:
    """The MJCF file and every file it names that exists (includes, read recursively, meshes, textures), each
    read by the one reader (`crawler.reading`: regular files only, so none is a FIFO MuJoCo would block on),
    together at most MAX_MJCF_BYTES. Looked for where MuJoCo looks: beside the model, beside the including
    file, in the compiler's asset folders."""
    xml_file = Path(xml_file)
    files = [ModelFile("", read_bytes(xml_file, "the MJCF file", MAX_MJCF_BYTES), True)]
    seen, pending = {xml_file.resolve()}, [(xml_file, files[0].data)]
    while pending:
        including, text = pending.pop()
        folders = [xml_file.parent, including.parent, *(xml_file.parent / d for d in _named(_ASSET_DIR, text))]
        includes = set(_named(_INCLUDE, text))
        for name in sorted(set(_named(_FILE_REFERENCE, text))):
            for candidate in dict.fromkeys(folder / name for folder in folders):
                if not candidate.exists() or candidate.resolve() in seen:
                    continue
                seen.add(candidate.resolve())
                if len(seen) > MAX_MODEL_FILES:
                    raise CrawlerError(f"MJCF file {xml_file} names more than {MAX_MODEL_FILES} files")
                what = "the MJCF include" if name in includes else "the MJCF asset"
                files.append(ModelFile(name, read_bytes(candidate, what, MAX_MJCF_BYTES), name in includes))
                total = sum(len(file.data) for file in files)
                if total > MAX_MJCF_BYTES:
                    raise CrawlerError(
                        f"MJCF file {xml_file} is too large for a crawler: with the files it names it holds at least "
                        f"{total:,} bytes, more than the {MAX_MJCF_BYTES:,} allowed for all of them together"
                    )
                if name in includes:
                    pending.append((candidate, files[-1].data))
    return files


def default_xml_file() -> Path:
    """The packaged crawler model (installed as package data, so it is found from any working directory)."""
    try:
        return Path(str(resources.files("crawler.models").joinpath("crawler.xml")))
    except ModuleNotFoundError:  # running from a source checkout that is not installed
        return Path(__file__).resolve().parents[2] / "models" / "crawler.xml"


def model_file_digest(xml_file: Path) -> str:
    """SHA-256 of the MJCF file and of the files it names (includes of includes, meshes) that exist: the files
    the simulator compiles. The oracle's cache keys and a run folder's record of its model (resume) use it."""
    files = model_files(xml_file)
    digest = hashlib.sha256(files[0].data)
    for file in sorted(files[1:], key=lambda file: file.name):
        digest.update(file.name.encode())
        digest.update(file.data)
    return digest.hexdigest()


def check_model_files(path: Path, max_bodies: int) -> None:
    """Refuse a model too large to be a crawler (with what it includes) before MuJoCo spends unbounded time
    compiling it, or blocks on a file that is no regular file."""
    xml = [file.data for file in model_files(path) if file.xml]
    bodies = sum(text.count(b"<body") for text in xml)
    generators = [g.decode()[1:] for g in GENERATORS if any(g in text for text in xml)]
    if generators:
        raise CrawlerError(f"MJCF file {path} uses {', '.join(generators)}, which a crawler model does not need")
    if bodies > max_bodies:
        raise CrawlerError(
            f"MJCF file {path} is too large for a crawler ({bodies:,} bodies; the limit is {max_bodies:,})"
        )
